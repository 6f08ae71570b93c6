"""SimResult -> a flat dict of numbers: the measurements every report uses.

The tracking error is s1 = y - yr (true output) for every controller; with
several outputs, ``..._s1...`` is the worst over the outputs and each output
has its own ``..._s1_<j>...`` entries.  "_final" metrics are over the final
window [T - final_window_s, T].  Estimation metrics are those of the
estimator in the loop (its declared error signals; none for state feedback).
A run that stopped before the window has NaN there (written as null), never a
number measured elsewhere.  A run stopped by a state beyond its divergence bound
(or non-finite) also has that crossing: ``crossing_group`` (the state's P3 group:
``states`` for the plant, ``estimates``, ``lumped``, ``filters``, ...),
``crossing_signal``, ``crossing_value``, ``crossing_bound`` and ``crossing_t``;
a run that was not stopped that way has none of these keys.
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.sim.batch import Batch
from flexlab.sim.closed_loop import LoopLayout
from flexlab.sim.result import SimResult


def _max_abs(v: np.ndarray) -> float:
    return float(np.max(np.abs(v))) if v.size else math.nan


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v**2))) if v.size else math.nan


def _energy(u: np.ndarray, t: np.ndarray) -> float:
    finite = np.isfinite(u)
    return float(np.trapezoid(u[finite] ** 2, t[finite])) if finite.sum() > 1 else math.nan


def _worst(values: list[float]) -> float:
    return math.nan if any(math.isnan(v) for v in values) or not values else max(values)


def tracking_errors(result: SimResult, layout: LoopLayout) -> list[np.ndarray]:
    """s1 = y - yr for every output, on the result's grid."""
    return [result.signals[y] - result.signals[r] for y, r in zip(layout.outputs, layout.references)]


def compute_metrics(result: SimResult, cfg: FlexlabConfig, layout: LoopLayout) -> dict[str, float | str | None]:
    """Status, tracking, effort and estimation metrics of one run."""
    window = cfg.metrics.final_window_s
    t_from = cfg.sim.T - window
    reached_window = result.t.size > 0 and result.t[-1] >= cfg.sim.T - 1e-9
    final = result.window(t_from) if reached_window else np.zeros(result.t.shape, bool)
    s1 = tracking_errors(result, layout)
    u = [result.signals[name] for name in layout.inputs]
    metrics: dict[str, float | str | None] = {
        "status": result.status.value,
        "message": result.message,
        "t_stop": result.t_stop,
        "t_end": float(result.t[-1]) if result.t.size else 0.0,
        **(result.crossing.record() if result.crossing is not None else {}),
        "final_window_s": window,
        "max_abs_s1": _worst([_max_abs(s) for s in s1]),
        "max_abs_s1_final": _worst([_max_abs(s[final]) for s in s1]),
        "rms_s1_final": _worst([_rms(s[final]) for s in s1]),
        "max_abs_u": _worst([_max_abs(v) for v in u]),
        "max_abs_u_final": _worst([_max_abs(v[final]) for v in u]),
        "control_energy": float(sum(_energy(v, result.t) for v in u)),
    }
    if len(s1) > 1:
        for y, s in zip(layout.outputs, s1):
            sfx = y[1:]
            metrics[f"max_abs_s1{sfx}_final"] = _max_abs(s[final])
            metrics[f"rms_s1{sfx}_final"] = _rms(s[final])
    for name in layout.estimation_errors:
        metrics[f"max_abs_{name}_final"] = _max_abs(result.signals[name][final])
    metrics["sim_wall_time_s"] = result.wall_time_s
    return metrics


def batch_metrics(batch: Batch, P: np.ndarray, X0: np.ndarray | None = None) -> Iterator[dict]:
    """:func:`compute_metrics` of every run of ``batch`` (rows of P and X0), streamed in order."""
    for result in batch.results(P, X0):
        yield compute_metrics(result, batch.cfg, batch.loop.layout)
