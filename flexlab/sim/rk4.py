"""Classical RK4 with a fixed step, as one C call per simulation (``c/rk4.c``).

``substeps`` steps of ``h = sim.dt / substeps`` per output interval, no error control: its agreement
with the adaptive integrators is measured (tests, ``python -m flexlab.bench``), not guaranteed, and
a run an adaptive solver gives up on (too much work on a plant that has lost tracking) may come out
``ok`` here.  So that a step outside RK4's stability region is not silently wrong, every run is
first checked against it: the eigenvalues of the loop linearised at the run's start point, times h,
must lie where |R(z)| <= 1 (the 0.01-s DSC filter of the paper's loop puts one near -100).
``sim.rtol`` and ``sim.atol`` are not used; ``sim.max_num_steps`` bounds the steps per ``sim.chunk_s``.
The config offers only integrators with error control (``ERROR_CONTROL``), so ``rk4`` is chosen in code:
``Batch(loop, cfg, engine="rk4")`` or ``engine=RK4(substeps=4)``.
"""

from __future__ import annotations

from typing import Iterator

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.registry import register_integrator
from flexlab.sim.fastcall import BufferedCall, pad_rows
from flexlab.sim.integrator import Trajectory
from flexlab.sim.native import NativeIntegrator, NativeSolver

CHECK_BLOCK = 64  # at most this many start points linearised per CasADi call


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (stable where <= 1)."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


@register_integrator
class RK4(NativeIntegrator):
    """Compiled classical RK4, ``substeps`` fixed steps per output interval."""

    NAME = "rk4"
    ERROR_CONTROL = False
    C_FILE = "rk4.c"
    ENTRY = "flexlab_rk4"

    def __init__(self, substeps: int = 2):
        if substeps < 1:
            raise ValueError(f"substeps = {substeps} is invalid: must be >= 1")
        self.substeps = substeps

    def defines(self, functions: list[ca.Function]) -> dict[str, str]:
        """The substeps per output interval, a compile-time constant of rk4.c."""
        return {"RK4_SUBSTEPS": str(self.substeps)}

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> RK4Solver:
        """The compiled RK4 for ``loop``, checking each run's step against its stability region."""
        return RK4Solver(self, loop, sim_cfg, grid)


class RK4Solver(NativeSolver):
    """The compiled RK4 of one loop; every run's step is checked against RK4's stability region first."""

    def __init__(self, integrator: RK4, loop, cfg: SimConfig, grid: np.ndarray):
        super().__init__(integrator, loop, cfg, grid)
        self.step_s = cfg.dt / integrator.substeps
        self._jacobian = ca.Function("loop_jacobian", [loop.t, loop.X, loop.p],
                                     [ca.densify(ca.jacobian(loop.rhs, loop.X))])
        self._jacobians: dict[int, BufferedCall] = {}  # by map size

    def run(self, p: np.ndarray, x0: np.ndarray) -> Trajectory:
        """One run, after its step is checked to be stable at the start point."""
        self.check_step(np.atleast_2d(p), np.atleast_2d(x0))
        return super().run(p, x0)

    def batch(self, P: np.ndarray, X0: np.ndarray, workers: int, block: int) -> Iterator[Trajectory]:
        """The runs of every sample, after each sample's step is checked."""
        self.check_step(P, X0)
        yield from super().batch(P, X0, workers, block)

    def check_step(self, P: np.ndarray, X0: np.ndarray) -> None:
        """Raise if the step h is unstable for the loop linearised at some sample's start point."""
        nx, size = self.nx, min(len(P), CHECK_BLOCK)
        if size not in self._jacobians:
            self._jacobians[size] = BufferedCall(self._jacobian.map(size), [0, 1, 2])
        for i in range(0, len(P), size):
            n = len(P[i:i + size])
            jac_t = self._jacobians[size](np.zeros(size), pad_rows(X0[i:i + n], size).T, pad_rows(P[i:i + n], size).T)
            lam = np.linalg.eigvals(jac_t.reshape(size, nx, nx)[:n])  # transposes: same eigenvalues
            amp = np.where(lam.real < 0, rk4_amplification(self.step_s * lam), 0.0)
            if amp.max() > 1.0:
                k, j = np.unravel_index(np.argmax(amp), amp.shape)
                raise ValueError(
                    f"RK4 step h = sim.dt / substeps = {self.step_s:g} s is unstable for sample {i + k}: "
                    f"|R(h lambda)| = {amp[k, j]:.3g} > 1 for the eigenvalue {lam[k, j]:.4g} of the loop "
                    f"linearised at its start point; raise substeps")

