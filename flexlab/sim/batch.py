"""Many simulations of one closed loop: sampled plants (and start states) in, metrics out.

Three engines, one interface (:meth:`Batch.metrics`, an iterator of metric
dicts in sample order, so a Monte Carlo run streams instead of holding
trajectories):

``cvodes`` (default)
    ``Simulator.run``'s results: the simulator's whole-horizon integrator is
    mapped over a block of samples on ``workers`` threads (inside CasADi), each
    sample's states are judged and completed exactly as ``Simulator.run``
    does; if the solver stops on any sample of a block, that block is redone
    one ``Simulator.run`` at a time (chunks, the time and the message).
``rk4``
    The whole simulation — classical RK4 with the fixed step ``sim.dt /
    substeps``, the output grid of ``sim.dt``, and the few signals the metrics
    need — is one CasADi function, compiled to C (:mod:`flexlab.sim.compile`)
    and mapped over a block of samples on ``workers`` threads: no Python per
    step, nor per sample inside a block.  Before any work the step is checked
    against RK4's stability region at every sample's start point (the 0.01-s
    DSC filter puts an eigenvalue near -100).  It has no error control: its
    agreement with ``cvodes`` is measured (tests, ``python -m flexlab.bench``),
    not guaranteed, and a run the adaptive solver gives up on (too much work
    on a plant that has lost tracking) may come out ``ok`` here.

``dopri5``, ``adams``, ``bdf``
    ``Simulator.run``'s results with that ``sim.integrator``: each sample is
    one C call of the compiled adaptive integrator (:mod:`flexlab.sim.native`;
    ``sim.rtol``, ``sim.atol``), samples of a block run on ``workers`` threads
    (the call releases the GIL), then each gets its full SimResult (every
    signal, from the states) as in ``Simulator``.  Needs a C compiler.

Divergence is decided as in ``Simulator``: the first output sample that is
non-finite or beyond ``sim.divergence_bound`` stops the run there.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterator

import casadi as ca
import numpy as np

from flexlab.config.schema import COMPILED_INTEGRATORS, SUNDIALS_INTEGRATORS, FlexlabConfig
from flexlab.metrics import compute_metrics
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.compile import Compiled, compile_functions
from flexlab.sim.fastcall import BufferedCall
from flexlab.sim.integrate import Simulator, output_grid
from flexlab.sim.result import SimResult, Status, beyond_bound_message, first_divergence

ENGINES = ("cvodes", "rk4", *COMPILED_INTEGRATORS)
Measure = Callable[[SimResult], dict]


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (stable where <= 1)."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


class Batch:
    """A closed loop prepared for many runs; ``metrics(P, X0)`` streams one dict per sample.

    ``measure(result) -> dict`` turns each run into its record (default:
    :func:`flexlab.metrics.compute_metrics` with ``cfg``).  With ``rk4`` the
    result carries no states and only the signals ``y, yr, u, e1..e4`` — what
    ``compute_metrics`` reads.  ``cvodes`` uses ``sim.integrator`` if it is a
    SUNDIALS one (cvodes or idas), else cvodes.  ``block`` samples are simulated per call
    (the memory held at once: ``block`` x grid x 9 numbers).
    """

    def __init__(self, loop: ClosedLoop, cfg: FlexlabConfig, engine: str = "cvodes", substeps: int = 2,
                 workers: int = 2, block: int = 64, measure: Measure | None = None):
        if engine not in ENGINES:
            raise ValueError(f"engine = {engine!r} is invalid: must be one of {list(ENGINES)}")
        if substeps < 1 or workers < 1 or block < 1:
            raise ValueError(f"substeps, workers and block must be >= 1 (got {substeps}, {workers}, {block})")
        start = time.perf_counter()
        self.loop, self.cfg, self.engine = loop, cfg, engine
        self.substeps, self.workers, self.block = substeps, workers, block
        self.measure = measure or (lambda result: compute_metrics(result, cfg, loop.layout))
        self.grid = output_grid(cfg.sim)
        self.h = cfg.sim.dt / substeps
        if engine == "rk4":
            self.compiled = self._build_rk4()
            self._blocks = BufferedCall(self.compiled.functions[0].map(block, "thread", workers), [0, 1])
            jacobian = ca.Function("loop_jacobian", [loop.t, loop.X, loop.p],
                                   [ca.densify(ca.jacobian(loop.rhs, loop.X))])
            self._jacobians = BufferedCall(jacobian.map(block), [0, 1, 2])
        elif engine in COMPILED_INTEGRATORS:
            self.simulator = Simulator(loop, dataclasses.replace(cfg.sim, integrator=engine))
            self.compiled = self.simulator.compiled
        else:
            sundials = cfg.sim.integrator if cfg.sim.integrator in SUNDIALS_INTEGRATORS else "cvodes"
            self.simulator = Simulator(loop, dataclasses.replace(cfg.sim, integrator=sundials))
            self.compiled = self.simulator.compiled
            self._blocks = BufferedCall(self.simulator.horizon_integrator().map(block, "thread", workers), [0, 2])
        self.build_time_s = time.perf_counter() - start

    # -- the rk4 engine -------------------------------------------------------------------------------

    def _build_rk4(self) -> Compiled:
        """sim(x0, p) -> per output sample: [y, yr, u, e1..e4, max|X|, sum X] (9 x n_out)."""
        loop, h = self.loop, self.h
        t, X, p = loop.t, loop.X, loop.p
        f = ca.Function("f", [t, X, p], [loop.rhs])
        k1 = f(t, X, p)
        k2 = f(t + h / 2, X + h / 2 * k1, p)
        k3 = f(t + h / 2, X + h / 2 * k2, p)
        k4 = f(t + h, X + h * k3, p)
        step = ca.Function("rk4_step", [t, X, p], [t + h, X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        t_next, X_next = t, X
        for _ in range(self.substeps):
            t_next, X_next = step(t_next, X_next, p)
        t_out = (ca.floor(t / self.cfg.sim.dt + 0.5) + 1) * self.cfg.sim.dt  # no drift in t
        interval = ca.Function("interval", [X, t, p], [X_next, t_out, self._sample(t_out, X_next, p)])
        acc = interval.mapaccum("horizon", len(self.grid) - 1, [0, 1], [0, 1])
        x0, pp = ca.MX.sym("x0", X.numel()), ca.MX.sym("p", p.numel())
        _, _, samples = acc(x0, 0.0, pp)
        sim = ca.Function("flexlab_rk4", [x0, pp], [ca.horzcat(self._sample(0.0, x0, pp), samples)],
                          ["x0", "p"], ["samples"])
        return compile_functions([sim], mode=self.cfg.sim.compile)

    def _sample(self, t, X, p):
        """What the metrics need at one output time, plus the two numbers that decide divergence."""
        sig = dict(zip(self.loop.signal_names, ca.vertsplit(self.loop.signals(t, X, p))))
        return ca.vertcat(*(sig[name] for name in self.loop.metric_signals), ca.mmax(ca.fabs(X)), ca.sum1(X))

    def check_step(self, P: np.ndarray, X0: np.ndarray) -> None:
        """Raise if the RK4 step h is unstable for the linearised loop at some sample's start point."""
        for i in range(0, len(P), self.block):
            n = len(P[i:i + self.block])
            nx = self.loop.X.numel()
            jac_t = self._jacobians(np.zeros(self.block), _pad(X0[i:i + n], self.block).T, _pad(P[i:i + n], self.block).T)
            lam = np.linalg.eigvals(jac_t.reshape(self.block, nx, nx)[:n])  # transposes: same eigenvalues
            amp = np.where(lam.real < 0, rk4_amplification(self.h * lam), 0.0)
            if amp.max() > 1.0:
                k, j = np.unravel_index(np.argmax(amp), amp.shape)
                raise ValueError(
                    f"RK4 step h = sim.dt / substeps = {self.h:g} s is unstable for sample {i + k}: "
                    f"|R(h lambda)| = {amp[k, j]:.3g} > 1 for the eigenvalue {lam[k, j]:.4g} of the loop "
                    f"linearised at its start point; raise substeps")

    def _rk4_block(self, P: np.ndarray, X0: np.ndarray) -> Iterator[dict]:
        n = len(P)
        start = time.perf_counter()
        out = self._blocks(_pad(X0, self.block).T, _pad(P, self.block).T)  # (block * n_grid) x 9
        wall = (time.perf_counter() - start) / n
        samples = out.reshape(self.block, len(self.grid), -1).transpose(0, 2, 1)
        for k in range(n):
            yield self.measure(self._rk4_result(samples[k], wall))

    def _rk4_result(self, s: np.ndarray, wall: float) -> SimResult:
        """A SimResult with the metrics' signals, cut at the first sample beyond the bound."""
        status, message, t_stop, n = Status.OK, "", None, s.shape[1]
        k = len(self.loop.metric_signals)
        diverged = first_divergence(s[k], np.isfinite(s[k + 1]), self.cfg.sim.divergence_bound)
        if diverged is not None:
            bad, n = diverged
            t_stop, status = float(self.grid[bad]), Status.DIVERGED
            message = beyond_bound_message(self.cfg.sim.divergence_bound, t_stop)
        signals = {name: s[i, :n] for i, name in enumerate(self.loop.metric_signals)}
        return SimResult(t=self.grid[:n], states=np.empty((n, 0)), state_names=[], signals=signals,
                         status=status, message=message, t_stop=t_stop, wall_time_s=wall)

    # -- the cvodes engine ----------------------------------------------------------------------------

    def _cvodes_block(self, P: np.ndarray, X0: np.ndarray) -> Iterator[dict]:
        n, sim = len(P), self.simulator
        start = time.perf_counter()
        try:
            out = self._blocks(_pad(X0, self.block).T, np.column_stack([_pad(P, self.block), np.zeros(self.block)]).T)
        except RuntimeError:
            yield from (self.measure(sim.run(p, x0)) for p, x0 in zip(P, X0))
            return
        share = (time.perf_counter() - start) / n
        states = out.reshape(self.block, len(self.grid) - 1, -1)
        for k in range(n):
            begin = time.perf_counter() - share
            judged = sim.judge(np.vstack([X0[k][None, :], states[k]]))
            yield self.measure(sim.result(*judged, P[k], begin))

    # -- the compiled C engines ------------------------------------------------------------------------

    def _native_runs(self, P: np.ndarray, X0: np.ndarray) -> Iterator[dict]:
        """Up to ``block`` samples in flight on the threads while finished ones are measured, in order.

        The C calls release the GIL, so the threads integrate while this thread builds the
        finished samples' results (signals from the states, then ``measure``).
        """
        sim, shape = self.simulator, (len(self.grid), self.loop.X.numel())

        def one(k: int, out: np.ndarray) -> tuple:
            start = time.perf_counter()
            code, n_out, t_end, _ = sim.native.integrate(P[k], X0[k], out)
            return code, n_out, t_end, time.perf_counter() - start

        with ThreadPoolExecutor(self.workers) as pool:
            pending: deque = deque()
            for k in range(len(P)):
                out = np.empty(shape)
                pending.append((P[k], out, pool.submit(one, k, out)))
                if len(pending) == self.block:
                    yield self._native_result(*pending.popleft())
            while pending:
                yield self._native_result(*pending.popleft())

    def _native_result(self, p: np.ndarray, out: np.ndarray, run) -> dict:
        code, n_out, t_end, wall = run.result()
        sim = self.simulator
        return self.measure(sim.result(*sim.native.judge(out, code, n_out, t_end), p,
                                       time.perf_counter() - wall))

    # -- the interface ----------------------------------------------------------------------------------

    def metrics(self, P: np.ndarray, X0: np.ndarray | None = None) -> Iterator[dict]:
        """One metrics dict per row of P (true plant [I, J, K, MgL]) and X0 (start states), in order."""
        P = np.atleast_2d(np.asarray(P, float))
        if P.shape[1] != self.loop.p.numel():
            raise ValueError(f"P must have {self.loop.p.numel()} columns (the loop's runtime parameters), "
                             f"got shape {P.shape}")
        X0 = np.tile(self.loop.x0, (len(P), 1)) if X0 is None else np.atleast_2d(np.asarray(X0, float))
        if X0.shape != (len(P), self.loop.X.numel()):
            raise ValueError(f"X0 must have shape ({len(P)}, {self.loop.X.numel()}), got {X0.shape}")
        if self.engine == "rk4":
            self.check_step(P, X0)
            for i in range(0, len(P), self.block):
                yield from self._rk4_block(P[i:i + self.block], X0[i:i + self.block])
        elif self.engine in COMPILED_INTEGRATORS:
            yield from self._native_runs(P, X0)
        else:
            for i in range(0, len(P), self.block):
                yield from self._cvodes_block(P[i:i + self.block], X0[i:i + self.block])


def _pad(rows: np.ndarray, n: int) -> np.ndarray:
    """``rows`` extended to ``n`` rows by repeating the last one (a map has a fixed size)."""
    return np.vstack([rows, np.repeat(rows[-1:], n - len(rows), axis=0)])
