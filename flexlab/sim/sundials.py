"""CasADi's SUNDIALS integrators (``cvodes``, ``idas``): the reference route, with or without a compiler.

Fast path: one integrator call over the whole horizon, then every state's bound
(:mod:`flexlab.sim.divergence`) is checked on every output sample.  If the solver stops (a runaway that reaches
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
The signals are evaluated on the states afterwards, in one mapped call.

A batch maps the whole-horizon integrator over a block of samples on ``workers``
threads (inside CasADi); if the solver stops on any sample of a block, that
block is redone one run at a time (chunks, the time and the message).
"""

from __future__ import annotations

import time
from typing import Iterator

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.registry import register_integrator
from flexlab.sim.compile import compile_functions
from flexlab.sim.divergence import Crossing, crossing, first_divergence, state_bounds
from flexlab.sim.fastcall import BufferedCall, pad_rows
from flexlab.sim.integrator import Integrator, LoopSolver, Trajectory
from flexlab.sim.result import Status

Judged = tuple[np.ndarray, Status, str, "float | None", "Crossing | None"]  # states, status, message, t_stop, crossing


class Sundials(Integrator):
    """A SUNDIALS integrator of CasADi (``NAME`` is its plugin name)."""

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> SundialsSolver:
        """CasADi's integrator of this plugin for ``loop`` (its functions compiled when a compiler is found)."""
        return SundialsSolver(self.NAME, loop, sim_cfg, grid)


@register_integrator
class CVODES(Sundials):
    """CVODES: BDF with Newton iterations (the default and the reference of every report)."""

    NAME = "cvodes"


@register_integrator
class IDAS(Sundials):
    """IDAS: the DAE solver, here on the ODE."""

    NAME = "idas"


class SundialsSolver(LoopSolver):
    """A closed loop bound to CasADi integrators of ``plugin`` on the output grid ``grid``."""

    def __init__(self, plugin: str, loop, cfg: SimConfig, grid: np.ndarray):
        start = time.perf_counter()
        self.plugin, self.loop, self.cfg, self.grid = plugin, loop, cfg, grid
        self.bounds = state_bounds(loop, cfg)
        self.steps_per_chunk = max(1, int(round(cfg.chunk_s / cfg.dt)))
        tau, t0 = ca.SX.sym("tau"), ca.SX.sym("t0")
        empty = ca.SX(0, 1)
        dae = ca.Function("flexlab_dae", [tau, loop.X, empty, ca.vertcat(loop.p, t0), empty],
                          [ca.substitute(loop.rhs, loop.t, tau + t0), empty, empty, empty],
                          ca.dyn_in(), ca.dyn_out())
        signals = ca.Function("flexlab_signals", [loop.t, loop.X, loop.p],
                              [ca.densify(loop.signals(loop.t, loop.X, loop.p))])
        on_grid = signals.map("flexlab_signals_grid", "serial", len(grid), [2], [])
        self.compiled = compile_functions([dae, signals, on_grid], with_jacobian=[True, False, False],
                                          mode=cfg.compile)
        self._dae, self._signal_fn, on_grid = self.compiled.functions
        self._integrators: dict[int, BufferedCall] = {}
        self._integrator_functions: dict[int, ca.Function] = {}
        self._signal_maps: dict[int, BufferedCall] = {len(grid): BufferedCall(on_grid, [0, 1, 2])}
        self._blocks: dict[tuple[int, int], BufferedCall] = {}
        self._integrator(len(grid) - 1)
        self.build_time_s = time.perf_counter() - start

    def run(self, p: np.ndarray, x0: np.ndarray) -> Trajectory:
        """The whole horizon in one call; if the solver stops, again in chunks to find where and why."""
        start = time.perf_counter()
        try:
            rows = np.vstack([x0[None, :], self._integrate(len(self.grid) - 1, x0, p, 0.0)])
        except RuntimeError:  # the solver stopped: the chunks find where, and why
            return self._trajectory(*self.chunked(x0, p), p, start)
        return self._trajectory(*self.judge(rows), p, start)

    def batch(self, P: np.ndarray, X0: np.ndarray, workers: int, block: int) -> Iterator[Trajectory]:
        """The horizon integrator mapped over blocks of samples; a block the solver stops on, one run at a time."""
        if (block, workers) not in self._blocks:
            horizon = self._integrator_functions[len(self.grid) - 1]
            self._blocks[block, workers] = BufferedCall(horizon.map(block, "thread", workers), [0, 2])
        mapped = self._blocks[block, workers]
        for i in range(0, len(P), block):
            p_block, x_block = P[i:i + block], X0[i:i + block]
            n = len(p_block)
            start = time.perf_counter()
            try:
                out = mapped(pad_rows(x_block, block).T, np.column_stack([pad_rows(p_block, block), np.zeros(block)]).T)
            except RuntimeError:
                yield from (self.run(p, x0) for p, x0 in zip(p_block, x_block))
                continue
            share = (time.perf_counter() - start) / n
            states = out.reshape(block, len(self.grid) - 1, -1)
            for k in range(n):
                begin = time.perf_counter() - share
                judged = self.judge(np.vstack([x_block[k][None, :], states[k]]))
                yield self._trajectory(*judged, p_block[k], begin)

    def judge(self, rows: np.ndarray) -> Judged:
        """Whole-horizon states (grid[0] first) cut at the first sample beyond its bounds, if any."""
        diverged = first_divergence(rows, self.bounds.values)
        if diverged is None:
            return rows, Status.OK, "", None, None
        bad, keep = diverged
        crossed = crossing(rows[bad], float(self.grid[bad]), self.bounds)
        return rows[:keep], Status.DIVERGED, crossed.message(), crossed.t, crossed

    def chunked(self, state: np.ndarray, p: np.ndarray) -> Judged:
        """Chunk by chunk with the bounds checked in between: the exact place a run stopped."""
        grid, n_steps = self.grid, len(self.grid) - 1
        rows = [state[None, :]]
        status, message, t_stop, crossed = Status.OK, "", None, None
        k = 0
        while k < n_steps:
            steps = min(self.steps_per_chunk, n_steps - k)
            try:
                chunk = self._integrate(steps, state, p, grid[k])
            except RuntimeError as err:
                chunk, message = self._integrate_until_failure(steps, state, p, grid[k]), _solver_message(err)
                status = Status.DIVERGED if _nonfinite_rhs(message) else Status.FAILED
            diverged = first_divergence(chunk, self.bounds.values) if len(chunk) else None
            if diverged is not None:
                bad, keep = diverged
                rows.append(chunk[:keep])
                crossed = crossing(chunk[bad], float(grid[k + bad + 1]), self.bounds)
                status, t_stop, message = Status.DIVERGED, crossed.t, crossed.message()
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
        return np.vstack(rows), status, message, t_stop, crossed

    def _integrator(self, steps: int) -> BufferedCall:
        """Integrator over [0, steps*dt] returning every output sample (cached by length)."""
        if steps not in self._integrators:
            opts = {"abstol": self.cfg.atol, "reltol": self.cfg.rtol, "max_num_steps": self.cfg.max_num_steps,
                    "linear_solver": self.cfg.linear_solver,
                    "disable_internal_warnings": True, "show_eval_warnings": False}
            tout = self.cfg.dt * np.arange(1, steps + 1)
            integrator = ca.integrator(f"chunk{steps}", self.plugin, self._dae, 0.0, tout, opts)
            self._integrator_functions[steps] = integrator
            self._integrators[steps] = BufferedCall(integrator, [0, 2])  # x0, p -> xf
        return self._integrators[steps]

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
            if first_divergence(state[None, :], self.bounds.values) is not None:
                break
        return np.array(rows).reshape(-1, self.loop.X.numel())

    def _trajectory(self, states: np.ndarray, status: Status, message: str, t_stop: float | None,
                    crossed: Crossing | None, p: np.ndarray, start: float) -> Trajectory:
        """The trajectory with every logged signal, evaluated on the states; wall time since ``start``."""
        n = len(states)
        if n not in self._signal_maps:
            self._signal_maps[n] = BufferedCall(self._signal_fn.map("signals", "serial", n, [2], []), [0, 1, 2])
        signals = np.ascontiguousarray(self._signal_maps[n](self.grid[:n], states.T, p).T)
        return Trajectory(states, status, message, t_stop, signals, time.perf_counter() - start, crossed)


def _solver_message(err: RuntimeError) -> str:
    text = str(err).strip().splitlines()
    return next((line.strip() for line in reversed(text) if line.strip()), "integrator failed")


def _nonfinite_rhs(message: str) -> bool:
    """Did the solver stop because the right-hand side returned NaN/inf?"""
    return any(code in message for code in ("RHSFUNC", "RES_ERR", "RES_FAIL"))

