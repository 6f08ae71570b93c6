"""Integrate a closed loop on its output grid with a CasADi SUNDIALS integrator.

Fast path: one integrator call over the whole horizon, then the state bound is
checked on every output sample.  If the solver stops (a runaway that reaches
non-finite values, too much work), the run is redone in chunks of
``sim.chunk_s``: one integrator (built once, time-shifted by a parameter)
integrates each chunk on the output grid and the bound is checked between
chunks, so a runaway stops within one chunk, with its data so far, and a
failed chunk is retried one output step at a time to find where it stopped.
``sim.max_num_steps`` therefore bounds one chunk, as it always did: a horizon
that needs more steps than that in one call is simply finished by the chunks.
The Newton iterations use ``sim.linear_solver`` (dense LU by default: faster
here than the sparse default of CasADi, and it does not produce the spurious
non-finite right-hand sides the sparse solver hit on runaway plants).

The loop's right-hand side (with its Jacobian) and its logged signals are
compiled to C when a compiler is present (:mod:`flexlab.sim.compile`,
``sim.compile``); otherwise CasADi's evaluator runs them, with the same numbers.

``sim.integrator = dopri5`` (the explicit Dormand–Prince 5(4) of
:mod:`flexlab.sim.dopri5`), ``adams`` or ``bdf`` (CVODE's multistep methods,
:mod:`flexlab.sim.multistep`) replaces SUNDIALS by a compiled C integrator
(:mod:`flexlab.sim.native`: one C call per run, no chunks: it checks the bound
at every output sample itself); it needs a C compiler.  The result is the same
SimResult, signals computed from the states.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.compile import compile_functions
from flexlab.sim.dopri5 import Dopri5
from flexlab.sim.multistep import BDF, Adams
from flexlab.sim.fastcall import BufferedCall
from flexlab.sim.native import NativeIntegrator
from flexlab.sim.result import SimResult, Status, beyond_bound_message, rows_divergence

NATIVE: dict[str, type[NativeIntegrator]] = {cls.NAME: cls for cls in (Dopri5, Adams, BDF)}


def output_grid(cfg: SimConfig) -> np.ndarray:
    """0, dt, 2 dt, ..., T (T included when it is a whole number of steps)."""
    n = int(round(cfg.T / cfg.dt))
    return np.arange(n + 1) * cfg.dt


class Simulator:
    """A closed loop bound to its integrators; ``run`` may be called many times."""

    def __init__(self, loop: ClosedLoop, cfg: SimConfig):
        start = time.perf_counter()
        self.loop, self.cfg = loop, cfg
        self.grid = output_grid(cfg)
        self.steps_per_chunk = max(1, int(round(cfg.chunk_s / cfg.dt)))
        tau, t0 = ca.SX.sym("tau"), ca.SX.sym("t0")
        empty = ca.SX(0, 1)
        dae = ca.Function("flexlab_dae", [tau, loop.X, empty, ca.vertcat(loop.p, t0), empty],
                          [ca.substitute(loop.rhs, loop.t, tau + t0), empty, empty, empty],
                          ca.dyn_in(), ca.dyn_out())
        signals = ca.Function("flexlab_signals", [loop.t, loop.X, loop.p],
                              [ca.densify(loop.signals(loop.t, loop.X, loop.p))])
        on_grid = signals.map("flexlab_signals_grid", "serial", len(self.grid), [2], [])
        native = NATIVE.get(cfg.integrator)
        self.native = native(loop, cfg, self.grid) if native else None
        functions = [signals, on_grid] if self.native else [dae, signals, on_grid]
        self.compiled = compile_functions(functions, with_jacobian=[f is dae for f in functions], mode=cfg.compile)
        self._signal_fn, on_grid = self.compiled.functions[-2:]
        self._integrators: dict[int, BufferedCall] = {}
        self._integrator_functions: dict[int, ca.Function] = {}
        self._signal_maps: dict[int, BufferedCall] = {len(self.grid): BufferedCall(on_grid, [0, 1, 2])}
        if self.native is None:
            self._dae = self.compiled.functions[0]
            self._integrator(len(self.grid) - 1)
        self.build_time_s = time.perf_counter() - start

    @property
    def backend(self) -> str:
        """``compiled`` (generated C) or ``casadi`` (CasADi's evaluator)."""
        return self.compiled.backend

    def _integrator(self, steps: int) -> BufferedCall:
        """Integrator over [0, steps*dt] returning every output sample (cached by length)."""
        if steps not in self._integrators:
            opts = {"abstol": self.cfg.atol, "reltol": self.cfg.rtol, "max_num_steps": self.cfg.max_num_steps,
                    "linear_solver": self.cfg.linear_solver,
                    "disable_internal_warnings": True, "show_eval_warnings": False}
            tout = self.cfg.dt * np.arange(1, steps + 1)
            integrator = ca.integrator(f"chunk{steps}", self.cfg.integrator, self._dae, 0.0, tout, opts)
            self._integrator_functions[steps] = integrator
            self._integrators[steps] = BufferedCall(integrator, [0, 2])  # x0, p -> xf
        return self._integrators[steps]

    def run(self, p: np.ndarray | None = None, x0: np.ndarray | None = None) -> SimResult:
        """Simulate from x0 (default: the config's start) for true parameters p."""
        start = time.perf_counter()
        p = self.loop.p0 if p is None else np.asarray(p, float)
        state = self.loop.x0 if x0 is None else np.asarray(x0, float)
        if self.native is not None:
            return self.result(*self.native.run(p, state), p, start)
        try:
            rows = np.vstack([state[None, :], self._integrate(len(self.grid) - 1, state, p, 0.0)])
        except RuntimeError:  # the solver stopped: the chunks find where, and why
            return self.result(*self._chunked(state, p), p, start)
        return self.result(*self.judge(rows), p, start)

    def horizon_integrator(self) -> ca.Function:
        """The integrator of the whole horizon: (x0, p = [plant params, 0]) -> states at grid[1:]."""
        if self.native is not None:
            raise ValueError(f"sim.integrator = {self.cfg.integrator} has no CasADi horizon integrator "
                             "(use Simulator.native)")
        return self._integrator_functions[len(self.grid) - 1]

    def judge(self, rows: np.ndarray) -> tuple[np.ndarray, Status, str, float | None]:
        """Whole-horizon states (grid[0] first) cut at the first sample beyond the bound, if any."""
        diverged = rows_divergence(rows, self.cfg.divergence_bound)
        if diverged is None:
            return rows, Status.OK, "", None
        bad, keep = diverged
        t_stop = float(self.grid[bad])
        return rows[:keep], Status.DIVERGED, beyond_bound_message(self.cfg.divergence_bound, t_stop), t_stop

    def result(self, states: np.ndarray, status: Status, message: str, t_stop: float | None,
               p: np.ndarray, start: float) -> SimResult:
        """The SimResult of states on the grid, with every logged signal; wall time since ``start``."""
        t = self.grid[: len(states)]
        return SimResult(t=t, states=states, state_names=self.loop.state_names,
                         signals=self._signals(t, states, p), status=status, message=message,
                         t_stop=t_stop, wall_time_s=time.perf_counter() - start)

    def _chunked(self, state: np.ndarray, p: np.ndarray):
        """Chunk by chunk with the bound checked in between: the exact place a run stopped."""
        grid, n_steps = self.grid, len(self.grid) - 1
        rows = [state[None, :]]
        status, message, t_stop = Status.OK, "", None
        k = 0
        while k < n_steps:
            steps = min(self.steps_per_chunk, n_steps - k)
            try:
                chunk = self._integrate(steps, state, p, grid[k])
            except RuntimeError as err:
                chunk, message = self._integrate_until_failure(steps, state, p, grid[k]), _solver_message(err)
                status = Status.DIVERGED if _nonfinite_rhs(message) else Status.FAILED
            diverged = rows_divergence(chunk, self.cfg.divergence_bound) if len(chunk) else None
            if diverged is not None:
                bad, keep = diverged
                rows.append(chunk[:keep])
                status, t_stop = Status.DIVERGED, float(grid[k + bad + 1])
                message = beyond_bound_message(self.cfg.divergence_bound, t_stop)
                break
            rows.append(chunk)
            if status is not Status.OK:
                t_stop = float(grid[k + len(chunk)])
                if status is Status.DIVERGED:
                    message = (f"closed-loop state became non-finite between t = {t_stop:.4g} s and "
                               f"t = {t_stop + self.cfg.dt:.4g} s (solver: {message})")
                break
            state = chunk[-1]
            k += steps
        return np.vstack(rows), status, message, t_stop

    def _integrate(self, steps: int, state: np.ndarray, p: np.ndarray, t0: float) -> np.ndarray:
        return self._integrator(steps)(state, np.concatenate([p, [t0]]))

    def _integrate_until_failure(self, steps, state, p, t0) -> np.ndarray:
        """Redo a failed chunk one output step at a time; return the rows reached."""
        rows = []
        for j in range(steps):
            try:
                state = self._integrate(1, state, p, t0 + j * self.cfg.dt)[0]
            except RuntimeError:
                break
            rows.append(state)
            if rows_divergence(state[None, :], self.cfg.divergence_bound) is not None:
                break
        return np.array(rows).reshape(-1, len(self.loop.x0))

    def _signals(self, t: np.ndarray, states: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        n = len(t)
        if n not in self._signal_maps:
            self._signal_maps[n] = BufferedCall(self._signal_fn.map("signals", "serial", n, [2], []), [0, 1, 2])
        values = np.ascontiguousarray(self._signal_maps[n](t, states.T, p).T)
        return {name: values[i] for i, name in enumerate(self.loop.signal_names)}


def _solver_message(err: RuntimeError) -> str:
    text = str(err).strip().splitlines()
    return next((line.strip() for line in reversed(text) if line.strip()), "integrator failed")


def _nonfinite_rhs(message: str) -> bool:
    """Did the solver stop because the right-hand side returned NaN/inf?"""
    return any(code in message for code in ("RHSFUNC", "RES_ERR", "RES_FAIL"))


def simulate(loop: ClosedLoop, cfg: SimConfig, p: np.ndarray | None = None) -> SimResult:
    """Build the integrators and run once: the one-call entry point."""
    return Simulator(loop, cfg).run(p)
