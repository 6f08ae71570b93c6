"""Run a Monte Carlo job: samples -> simulations in worker processes -> one streamed row each.

Each worker process builds the closed loop and its integrator once; every
sample is then one call of :func:`simulate_sample`, which keeps only a row of numbers
(the trajectory is dropped at once), so memory does not grow with N.  Rows
come back in sample order and are streamed into ``samples.parquet``.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from flexlab import lifeline, runfiles
from flexlab.claims.run_claims import within_bounds, worst_signal
from flexlab.config.schema import FlexlabConfig
from flexlab.metrics import compute_metrics
from flexlab.model.observer import per_block
from flexlab.provenance import config_hash
from flexlab.montecarlo import summary
from flexlab.montecarlo.samples import Sample, draw_samples
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator
from flexlab.sim.result import Status
from flexlab.system import resolve

ROW_METRICS = ("max_abs_s1", "max_abs_s1_final", "rms_s1_final", "max_abs_u")


def _sup(values: np.ndarray) -> float:
    finite = np.abs(values[np.isfinite(values)])
    return float(finite.max()) if finite.size else np.nan


def simulate_sample(simulator: Simulator, cfg: FlexlabConfig, sample: Sample) -> dict:
    """One simulation -> one row: the sample, its status, sup-norms and tracking metrics."""
    loop = simulator.loop
    layout = loop.layout
    p = loop.with_params({f"plant.{name}": value for name, value in sample.params.items()})
    result = simulator.run(p=p, x0=loop.start_state(sample.x0, sample.xhat0, p))
    metrics = compute_metrics(result, cfg, layout)
    n_plant = len(layout.plant_states)
    estimates = [i for i, s in enumerate(layout.states) if s.group == "estimates"]
    true = loop.system.plant.true_values()
    row = {"sample": sample.index, "radius": np.nan if sample.radius is None else float(sample.radius),
           **{n: float(sample.params.get(n, v)) for n, v in true.items()},
           **{f"x0_{i + 1}": float(v) for i, v in enumerate(sample.x0)},
           **{f"xhat0_{i + 1}": float(v) for i, v in enumerate(sample.xhat0)},
           "status": result.status.value,
           "t_stop": np.nan if result.t_stop is None else float(result.t_stop),
           "sup_x": _sup(result.states[:, :n_plant]),
           "sup_xhat": _sup(result.states[:, estimates]) if estimates else np.nan,
           "sup_state": _sup(result.states),
           "sup_u": _sup(np.column_stack([result.signals[name] for name in layout.inputs]))}
    row["bounded"] = result.status is Status.OK and within_bounds(result, layout, cfg.claims.signal_bounds)
    row.update(worst_signal(result, layout, cfg.claims.signal_bounds))  # which bound an unbounded run left
    row.update({k: np.nan if metrics[k] is None else float(metrics[k]) for k in ROW_METRICS})
    row["message"] = result.message
    return row


_LOCAL = threading.local()  # per worker (process or thread): the loop built for the job's config


def _simulator(cfg: FlexlabConfig) -> Simulator:
    """This worker's simulator for ``cfg``, built on its first sample."""
    key = config_hash(cfg)
    if getattr(_LOCAL, "key", None) != key:
        _LOCAL.key, _LOCAL.simulator = key, Simulator(build_closed_loop(cfg), cfg.sim)
    return _LOCAL.simulator


def _run_sample(cfg: FlexlabConfig, sample: Sample, job_pid: int) -> dict:
    if os.getpid() != job_pid:  # a worker process: it must not outlive a killed job
        lifeline.die_with(job_pid)
    return simulate_sample(_simulator(cfg), cfg, sample)


def worker_count(cfg: FlexlabConfig, n_samples: int) -> int:
    wanted = cfg.montecarlo.workers or os.cpu_count() or 1
    return max(1, min(wanted, n_samples))


def starts(cfg: FlexlabConfig) -> tuple[np.ndarray, np.ndarray]:
    """The configured plant start and, when the loop has the Luenberger observer, its start (the box centres)."""
    system = resolve(cfg)
    if system.estimator != "luenberger":
        return system.plant.x0(), np.zeros(0)
    form = system.plant.canonical_form(cfg.observer.coupling)
    return system.plant.x0(), per_block(cfg.observer.xhat0, form.blocks, form.block_size, "observer.xhat0").ravel()


def run(cfg: FlexlabConfig, table: Path, progress: bool = True) -> int:
    """Simulate every sample, streaming rows into ``table``; return the number of rows."""
    samples = draw_samples(cfg, *starts(cfg))
    workers = worker_count(cfg, len(samples))
    bar = tqdm(total=len(samples), desc=f"monte carlo ({workers} proc)", unit="sim", file=sys.stderr,
               mininterval=0.5, disable=not progress)
    # joblib's loky processes: rows come back in sample order (a generator), one sample per
    # task since runs take milliseconds to seconds.  Inside a joblib sweep's worker, joblib
    # runs this nested call on threads instead, so the cores are not oversubscribed.
    rows = Parallel(n_jobs=workers, return_as="generator", batch_size=1)(
        delayed(_run_sample)(cfg, s, os.getpid()) for s in samples)
    with runfiles.TableStream(table, cfg.montecarlo.flush_every) as stream:
        _consume(rows, stream, bar)
    bar.close()
    return stream.count


def _consume(rows, stream: runfiles.TableStream, bar) -> None:
    for row in rows:
        stream.append(row)
        bar.update(1)


def run_and_write(cfg: FlexlabConfig, folder: Path, overrides: Sequence[str] = (), progress: bool = True) -> str:
    """Run the job and write its table, per-radius summary, figure, claim, metrics and report."""
    run_folder = runfiles.RunFolder(Path(folder))
    start = time.perf_counter()
    n = run(cfg, run_folder.samples, progress=progress)
    elapsed = time.perf_counter() - start
    return summary.write(cfg, run_folder, n, elapsed, overrides)
