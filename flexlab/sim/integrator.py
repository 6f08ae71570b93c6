"""The one interface of every closed-loop integrator: what Simulator and Batch call, whatever the method.

In diffrax's style an :class:`Integrator` is a small object naming a method and its options
(``BDF()``, ``RK4(substeps=2)``), registered by its ``NAME`` with
:func:`flexlab.registry.register_integrator` (into :data:`flexlab.registry.INTEGRATORS`) in its own
module, which is all a new method needs besides its code (and, compiled, its ``.c`` file).  ``build(loop, sim_cfg, grid)`` prepares it for one closed
loop on one output grid (generated code, a compiled library, CasADi integrators) and returns a
:class:`LoopSolver`, whose ``run`` simulates one sample and whose ``batch`` streams many.  Both give
:class:`Trajectory` values: the states and every logged signal on the grid, up to where the run
stopped, and how it ended.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Iterator, NamedTuple

import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.sim.compile import Compiled
from flexlab.sim.divergence import Crossing, nearest_bound, state_bounds
from flexlab.sim.result import SimResult, Status


class Trajectory(NamedTuple):
    """One run on the output grid, cut where it stopped (n samples)."""

    states: np.ndarray  # (n, nx)
    status: Status
    message: str
    t_stop: float | None  # time of divergence / failure
    signals: np.ndarray  # (n_signals, n): the loop's logged signals, in loop.signal_names order
    wall_time_s: float  # integration and signals
    crossing: Crossing | None = None  # the state that stopped a diverged run beyond its bound (or non-finite)


class LoopSolver(ABC):
    """An integrator prepared for one closed loop on one output grid."""

    compiled: Compiled  # how its code came to be: backend, library, cache hit
    build_time_s: float

    @abstractmethod
    def run(self, p: np.ndarray, x0: np.ndarray) -> Trajectory:
        """One run from ``x0`` with the loop's runtime parameters ``p``."""

    @abstractmethod
    def batch(self, P: np.ndarray, X0: np.ndarray, workers: int, block: int) -> Iterator[Trajectory]:
        """One trajectory per row of ``P`` and ``X0``, in order, on ``workers`` threads, ``block`` at a time."""


class Integrator(ABC):
    """A method and its options; ``NAME`` is its ``sim.integrator`` value.

    ``ERROR_CONTROL``: the method controls its local error (``sim.rtol``, ``sim.atol``); only such a
    method may be named in the config, a fixed-step one is chosen in code (``Batch(engine=...)``).
    ``NEEDS_COMPILER``: it runs only as compiled C, so not with ``sim.compile = never``.  The config's
    validation reads both from the registry, so adding a method edits no list of names.
    """

    NAME: ClassVar[str] = ""
    ERROR_CONTROL: ClassVar[bool] = True
    NEEDS_COMPILER: ClassVar[bool] = False

    @abstractmethod
    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> LoopSolver:
        """Prepare the method for ``loop`` on the output ``grid`` (code generation, compilation, solvers)."""


def sim_result(trajectory: Trajectory, loop, grid: np.ndarray, sim_cfg: SimConfig) -> SimResult:
    """The SimResult of a trajectory of ``loop`` on ``grid``.

    A run that diverged without a state crossing its bound (its right-hand side turned non-finite)
    has the state nearest its bound at its last sample named in its message.
    """
    n = len(trajectory.states)
    message = trajectory.message
    if trajectory.status is Status.DIVERGED and trajectory.crossing is None and n:
        message = f"{message}; {nearest_bound(trajectory.states[-1], state_bounds(loop, sim_cfg))}"
    return SimResult(t=grid[:n], states=trajectory.states, state_names=loop.state_names,
                     signals=dict(zip(loop.signal_names, trajectory.signals)), status=trajectory.status,
                     message=message, t_stop=trajectory.t_stop, wall_time_s=trajectory.wall_time_s,
                     crossing=trajectory.crossing)
