"""A digital implementation of the loop: a continuous plant, and an estimator + controller run at a sample rate.

``scenario=sampled`` (:class:`~flexlab.model.sampling.SampledScenario`).  At each sample instant
t_k = k h (h = 1/rate_hz):

1. the encoder reads y_k = Q(y(t_k)), Q rounding to the nearest multiple of 2π/counts_per_rev
   (mid-tread, |error| ≤ half a count; no rounding when counts_per_rev is null); a state-feedback law
   samples the whole plant state x(t_k) (exact);
2. the law computes u_cmd,k = κ(t_k, x_k, ξ_k, y_k) and the actuator u_k = sat(u_cmd,k);
3. the input held over [t_k, t_k+1) (zero-order hold) is u_k, or u_(k-1) with ``delay`` (one-sample
   computation delay; 0 before the first sample has been computed);
4. the estimator and controller states advance by one forward-Euler step of their continuous dynamics,
   ξ_(k+1) = ξ_k + h g(t_k, x_k, ξ_k, y_k, u_held), told the input that is actually applied;
5. the plant x' = f(t, x, u_held) is integrated over [t_k, t_k+1] by ``scenario.segment_integrator``
   (any registered :class:`~flexlab.sim.integrator.Integrator`; null: ``sim.integrator``), with
   ``sim.rtol`` / ``sim.atol``.  dopri5 by default: a one-step method has its full order from the first
   step of every segment, while a multistep method restarts at order 1 at every sample and its error
   accumulates over rate_hz · T restarts (state-feedback backstepping on the paper plant at 5 kHz:
   final-window max |s1| 4.1e-5 rad with bdf at rtol 1e-7, 3.8e-7 with dopri5, the same with dopri5
   at 1e-10).

Why forward Euler: it is what a controller's firmware executes (one evaluation of the law per sample,
explicit, causal: ξ_(k+1) uses nothing after t_k), its error is first order in h, so the digital loop
converges to the continuous one as h → 0 at a rate a test can check, and its stability requirement is
plain: every fast mode λ of the estimator and controller needs |1 + h λ| < 1 (the paper's τ2 = 0.01 s
filter: rate > 50 Hz; an ESO at ω0 = 40: rate > 20 Hz).  Integrating the controller's ODE exactly over
the interval would describe no implementation.

The output grid is either on sample instants (rate_hz · dt whole) or a whole number of output steps per
sample; logged states at an output time are x(t) and the ξ of the last sample, the logged input the one
held then.  Divergence is decided as everywhere (:func:`flexlab.sim.divergence.first_divergence` on the
output rows, each state against its group's bound); a plant segment that fails or diverges ends the run there.  One sample runs in Python,
so a run costs about rate_hz · T segment calls: fine at 1 kHz over 20 s, meant for short horizons at 20 kHz.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Iterator

import casadi as ca
import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.model.sampling import SampledScenario
from flexlab.registry.rules import ConfigError
from flexlab.sim.divergence import Crossing, crossing, first_divergence, state_bounds
from flexlab.sim.fastcall import BufferedCall
from flexlab.sim.integrator import Integrator, LoopSolver, Trajectory
from flexlab.sim.result import Status


@dataclass
class PlantSegment:
    """The plant alone over one sample interval, shaped as a loop an integrator can build:
    state x, parameters [p, u_held, t_k], time τ from the sample instant; its states are the plant's
    (names and groups, for their divergence bounds)."""

    t: ca.SX
    X: ca.SX
    p: ca.SX
    rhs: ca.SX
    signals: ca.Function
    state_names: list[str]
    state_groups: tuple[str, ...]


def quantise(y: np.ndarray, counts_per_rev: int | None) -> np.ndarray:
    """The encoder's reading: y rounded to the nearest multiple of 2π / counts_per_rev (None: y itself)."""
    if counts_per_rev is None:
        return y
    step = 2 * math.pi / counts_per_rev
    return np.floor(y / step + 0.5) * step


class Sampled(Integrator):
    """The digital-implementation driver around ``inner``, the method that integrates the plant between samples."""

    NAME = "sampled"

    def __init__(self, inner: Integrator, scenario: SampledScenario):
        self.inner, self.scenario = inner, scenario

    def build(self, loop, sim_cfg: SimConfig, grid: np.ndarray) -> "SampledSolver":
        """The digital loop of ``loop`` on ``grid``: the controller's sample step and the plant's segment solver."""
        return SampledSolver(self, loop, sim_cfg, grid)


def _segment_solver(inner: Integrator, scenario: SampledScenario, segment: PlantSegment, cfg: SimConfig,
                    grid: np.ndarray) -> LoopSolver:
    """The plant's solver between samples; a method the machine cannot run is refused under the key that
    chose it (``scenario.segment_integrator``, unless it is null and ``sim.integrator`` chose)."""
    try:
        return inner.build(segment, cfg, grid)
    except ConfigError as err:
        if scenario.segment_integrator is None or err.key != "sim.integrator":
            raise
        raise ConfigError("scenario.segment_integrator", err.value,
                          err.allowed.replace("use sim.integrator =", "use scenario.segment_integrator =")) from None


class SampledSolver(LoopSolver):
    """The loop's parts bound to a sample rate, a quantiser, a hold and the inner method's plant solver."""

    def __init__(self, method: Sampled, loop, cfg: SimConfig, grid: np.ndarray):
        start = time.perf_counter()
        scenario, parts = method.scenario, loop.parts
        self.loop, self.cfg, self.grid, self.scenario = loop, cfg, grid, scenario
        self.bounds = state_bounds(loop, cfg)
        self.h = 1.0 / scenario.rate_hz
        per_output = scenario.rate_hz * cfg.dt
        if abs(per_output - round(per_output)) <= 1e-9 * max(1.0, per_output) and round(per_output) >= 1:
            self.samples_per_output, substeps = int(round(per_output)), 1  # outputs on sample instants
        else:
            self.samples_per_output, substeps = 0, int(round(1 / per_output))  # outputs inside an interval
        self.substeps = substeps
        self.n_samples = int(round(cfg.T * scenario.rate_hz))
        self.nx, self.nxi = parts.x.numel(), parts.xi.numel()
        self.n_in = parts.u_in.numel()

        tau, t0, u_held = ca.SX.sym("tau"), ca.SX.sym("t_k"), ca.SX.sym("u_held", self.n_in)
        p_segment = ca.vertcat(parts.p, u_held, t0)
        rhs = ca.substitute(ca.substitute(parts.plant_rhs, parts.u_in, u_held), parts.t, tau + t0)
        plant_states = loop.layout.plant_states
        segment = PlantSegment(tau, parts.x, p_segment, rhs,
                               ca.Function("segment_signals", [tau, parts.x, p_segment], [parts.x]),
                               [s.name for s in plant_states], tuple(s.group for s in plant_states))
        step = self.h / substeps
        inner_cfg = dataclasses.replace(cfg, T=self.h, dt=step, chunk_s=self.h)
        self.segment = _segment_solver(method.inner, scenario, segment, inner_cfg, np.arange(substeps + 1) * step)
        self.compiled = self.segment.compiled

        # One sample of the estimator and controller: (t_k, x_k, ξ_k, y_k, u_(k-1)) -> [u_k, u_held, ξ_(k+1)]
        u_prev = ca.SX.sym("u_prev", self.n_in)
        held = u_prev if scenario.delay else parts.u_applied
        xi_next = parts.xi + self.h * ca.substitute(parts.controller_rhs, parts.u_in, held)
        step_fn = ca.Function("controller_sample", [parts.t, parts.x, parts.xi, parts.y_meas, u_prev, parts.p],
                              [ca.densify(ca.vertcat(parts.u_applied, held, xi_next))])
        self._step = BufferedCall(step_fn, range(6))
        self._output = BufferedCall(ca.Function("encoder", [parts.x], [ca.densify(parts.output)]), [0])
        self._signals = ca.Function("sampled_signals",
                                    [parts.t, parts.x, parts.xi, parts.y_meas, parts.u_in, parts.p],
                                    [ca.densify(ca.vertcat(*parts.logged.values()))])
        self.build_time_s = time.perf_counter() - start

    def run(self, p: np.ndarray, x0: np.ndarray) -> Trajectory:
        """One run, sample by sample: read, compute, hold, advance the controller, integrate the plant."""
        start = time.perf_counter()
        p = np.asarray(p, float)
        x, xi = np.array(x0[:self.nx], float), np.array(x0[self.nx:], float)
        u_prev = np.zeros(self.n_in)
        rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # t, x, ξ, y_k, u_held
        status, message, t_stop, crossed = Status.OK, "", None, None
        n_in = self.n_in
        for k in range(self.n_samples + 1):
            t_k = k * self.h
            y_k = quantise(self._output(x).ravel(), self.scenario.counts_per_rev)
            out = self._step(t_k, x, xi, y_k, u_prev, p).ravel()
            u_k, u_held, xi_next = out[:n_in], out[n_in:2 * n_in], out[2 * n_in:]
            if self.samples_per_output == 0 or k % self.samples_per_output == 0:
                rows.append((t_k, x, xi, y_k, u_held))
                stop = self._diverged(rows)
                if stop is not None:
                    status, message, t_stop, crossed = stop
                    break
            if k == self.n_samples:
                break
            segment = self.segment.run(np.concatenate([p, u_held, [t_k]]), x)
            if segment.status is not Status.OK:
                inside = segment.states[1:-1] if self.samples_per_output == 0 else segment.states[:0]
                rows += [(t_k + (j + 1) * self.h / self.substeps, s, xi, y_k, u_held) for j, s in enumerate(inside)]
                t_stop = t_k + (segment.t_stop or 0.0)
                status, message = segment.status, f"plant between samples at t = {t_k:.6g} s: {segment.message}"
                if segment.crossing is not None:  # its time from the sample instant, as the loop's time
                    crossed = dataclasses.replace(segment.crossing, t=t_stop)
                    message = f"{crossed.message()} (the plant between samples)"
                break
            if self.samples_per_output == 0:  # output times inside the interval
                for j, s in enumerate(segment.states[1:-1]):
                    rows.append((t_k + (j + 1) * self.h / self.substeps, s, xi, y_k, u_held))
            x, xi, u_prev = segment.states[-1].copy(), xi_next, u_k
        return self._trajectory(rows, p, status, message, t_stop, crossed, start)

    def _diverged(self, rows) -> tuple[Status, str, float, Crossing] | None:
        """The last recorded row with a state beyond its bound or non-finite (the rule of every engine), else None;
        a non-finite row is dropped (as every engine keeps only finite rows)."""
        t, x, xi = rows[-1][:3]
        state = np.concatenate([x, xi])
        if first_divergence(state[None, :], self.bounds.values) is None:
            return None
        crossed = crossing(state, t, self.bounds)
        if not np.isfinite(state).all():
            rows.pop()
        return Status.DIVERGED, crossed.message(), t, crossed

    def _trajectory(self, rows, p, status, message, t_stop, crossed, start) -> Trajectory:
        n = len(rows)
        states = np.array([np.concatenate([r[1], r[2]]) for r in rows]).reshape(n, self.nx + self.nxi)
        if n:
            mapped = self._signals.map(n)
            columns = [np.array([r[0] for r in rows])[None, :], states[:, :self.nx].T, states[:, self.nx:].T,
                       np.array([r[3] for r in rows]).T, np.array([r[4] for r in rows]).T]
            signals = np.asarray(mapped(*columns, p))
        else:
            signals = np.zeros((self._signals.nnz_out(0), 0))
        return Trajectory(states, status, message, t_stop, signals, time.perf_counter() - start, crossed)

    def batch(self, P: np.ndarray, X0: np.ndarray, workers: int, block: int) -> Iterator[Trajectory]:
        """One run after another: each sample step runs in Python, so threads would only take turns."""
        for p, x0 in zip(P, X0):
            yield self.run(p, x0)
