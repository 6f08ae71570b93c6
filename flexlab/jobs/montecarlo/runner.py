"""Run a Monte Carlo job: samples -> blocks on the batch engine in workers -> one streamed row each.

The samples are cut into blocks of at most ``montecarlo.block``; a block is one task of a worker
(``montecarlo.backend``: a joblib process on this machine, or a Ray task on a local Ray instance or a
cluster, :mod:`flexlab.jobs.montecarlo.ray_backend`).  A worker builds the closed loop and the batch engine
of ``sim.integrator`` once (:class:`flexlab.sim.batch.Batch`: one C call per sample for the compiled
drivers, the mapped CVODES integrator otherwise) and runs each block through it on
``montecarlo.threads`` threads.  Every sample becomes one row of numbers at once (:func:`sample_row`;
the trajectory is dropped), so memory does not grow with N.  Blocks come back in sample order and
their rows are streamed into ``samples.parquet``; a row does not depend on the backend, the block or
the number of workers.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from flexlab.claims.run_claims import sups_over_bounds, within_bounds, worst_signal
from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.montecarlo import summary
from flexlab.jobs.montecarlo.ray_backend import RayCluster
from flexlab.jobs.montecarlo.samples import Sample, draw_samples
from flexlab.metrics import compute_metrics
from flexlab.model.observer import per_block
from flexlab.runs import lifeline, runfiles
from flexlab.runs.provenance import config_hash
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.result import SimResult, Status
from flexlab.system import resolve

ROW_METRICS = ("max_abs_s1", "max_abs_s1_final", "rms_s1_final", "max_abs_u")


def block_inputs(loop: ClosedLoop, samples: Sequence[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's runtime parameters (its true plant parameters, the rest as configured) and start
    state, as rows of P and X0: the start states in one mapped call of the loop's start function (a
    call per sample cost as much as a sample's row)."""
    P = np.tile(loop.p0, (len(samples), 1))
    for name in samples[0].params:  # every sample of a job draws the same parameters
        P[:, loop.param(f"plant.{name}")] = np.array([s.params[name] for s in samples])[:, None]
    x0 = np.array([s.x0 for s in samples], float).reshape(len(samples), -1)
    xhat0 = np.array([s.xhat0 for s in samples], float).reshape(len(samples), -1)
    X0 = np.asarray(loop.start.map(len(samples))(x0.T, xhat0.T, P.T)).reshape(-1, len(samples)).T
    return P, np.ascontiguousarray(X0)


def sample_row(loop: ClosedLoop, cfg: FlexlabConfig, sample: Sample, result: SimResult) -> dict:
    """One simulation -> one row: the sample, its status, sup-norms and tracking metrics.

    The four ``sup_*`` columns come from P3's measurement of every state and input
    (:func:`~flexlab.claims.run_claims.sups_over_bounds`): the largest finite sup of their members.
    """
    layout = loop.layout
    metrics = compute_metrics(result, cfg, layout)
    bounds = cfg.claims.signal_bounds
    measured = sups_over_bounds(result, layout, bounds)  # P3's one measurement, for every use below
    sups = measured[1]
    estimates = [s.name for s in layout.states if s.group == "estimates"]
    row = {"sample": sample.index, "radius": np.nan if sample.radius is None else float(sample.radius),
           **{n: float(sample.params.get(n, v)) for n, v in loop.system.plant.true_values().items()},
           **{f"x0_{i + 1}": float(v) for i, v in enumerate(sample.x0)},
           **{f"xhat0_{i + 1}": float(v) for i, v in enumerate(sample.xhat0)},
           "status": result.status.value,
           "t_stop": np.nan if result.t_stop is None else float(result.t_stop),
           "sup_x": _largest(sups, (s.name for s in layout.plant_states)),
           "sup_xhat": _largest(sups, estimates) if estimates else np.nan,
           "sup_state": _largest(sups, (s.name for s in layout.states)),
           "sup_u": _largest(sups, layout.inputs)}
    row["bounded"] = result.status is Status.OK and within_bounds(result, layout, bounds, measured)
    row.update(worst_signal(result, layout, bounds, measured))  # which bound an unbounded run left
    row.update({k: np.nan if metrics[k] is None else float(metrics[k]) for k in ROW_METRICS})
    row["message"] = result.message
    return row


def _largest(sups: dict[str, float], names) -> float:
    """The largest of the members' sups that is a number (NaN if none is): the finite sup over them all."""
    values = [sups[n] for n in names if not math.isnan(sups[n])]
    return max(values) if values else math.nan


_LOCAL = threading.local()  # per worker (process or thread): the batch engine built for the job's config
IN_FLIGHT = 4  # trajectories per thread held at once (each a whole time series): memory, not speed


def _batch(cfg: FlexlabConfig) -> Batch:
    """This worker's batch engine for ``cfg``, built on its first block."""
    key = config_hash(cfg)
    if getattr(_LOCAL, "key", None) != key:
        threads = cfg.montecarlo.threads
        _LOCAL.key = key
        _LOCAL.batch = Batch(build_closed_loop(cfg), cfg, engine=cfg.sim.integrator, workers=threads,
                             block=IN_FLIGHT * threads)
    return _LOCAL.batch


def simulate_block(cfg: FlexlabConfig, samples: Sequence[Sample]) -> list[dict]:
    """The rows of a block of samples, in order, from one batch of the worker's engine."""
    batch = _batch(cfg)
    loop = batch.loop
    P, X0 = block_inputs(loop, samples)
    return [sample_row(loop, cfg, s, result) for s, result in zip(samples, batch.results(P, X0))]


def _in_worker(fn: Callable, cfg: FlexlabConfig, block, job_pid: int):
    if os.getpid() != job_pid:  # a worker process: it must not outlive a killed job
        lifeline.die_with(job_pid)
    return fn(cfg, block)


def local_map(fn: Callable, cfg: FlexlabConfig, work: Sequence, workers: int) -> Iterator:
    """``fn(cfg, block)`` for every block in ``workers`` of joblib's loky processes, the results back in block
    order (a generator; closing it cancels the blocks not started).  Inside a joblib sweep's worker, joblib
    runs this nested call on threads instead, so the cores are not oversubscribed.  The falsification job's
    processes backend runs its blocks here too."""
    return Parallel(n_jobs=workers, return_as="generator", batch_size=1)(
        delayed(_in_worker)(fn, cfg, block, os.getpid()) for block in work)


def worker_count(cfg: FlexlabConfig, n_samples: int) -> int:
    """``montecarlo.workers`` processes, or (0) one per ``montecarlo.threads`` cores; at most one per sample.

    One worker is this process itself (joblib runs a single job in place): no process to start.
    """
    mc = cfg.montecarlo
    wanted = mc.workers or max(1, (os.cpu_count() or 1) // mc.threads)
    return max(1, min(wanted, n_samples))


def blocks(samples: Sequence[Sample], size: int, workers: int) -> list[Sequence[Sample]]:
    """Consecutive blocks of at most ``size`` samples, and at least one per worker when there are enough."""
    size = max(1, min(size, math.ceil(len(samples) / workers)))
    return [samples[i:i + size] for i in range(0, len(samples), size)]


def starts(cfg: FlexlabConfig) -> tuple[np.ndarray, np.ndarray]:
    """The configured plant start and, when the loop has the Luenberger observer, its start (the box centres)."""
    system = resolve(cfg)
    if system.estimator != "luenberger":
        return system.plant.x0(), np.zeros(0)
    form = system.plant.canonical_form(cfg.observer.coupling)
    return system.plant.x0(), per_block(cfg.observer.xhat0, form.blocks, form.block_size, "observer.xhat0").ravel()


def run(cfg: FlexlabConfig, table: Path, progress: bool = True) -> int:
    """Simulate every sample, streaming rows into ``table``; return the number of rows.

    With ``montecarlo.backend = ray`` the Ray cluster is reached first: a missing Ray or an
    unreachable address is a :class:`~flexlab.config.validate.ConfigError` before any simulation.
    """
    mc = cfg.montecarlo
    cluster = None
    if mc.backend == "ray":
        cluster = RayCluster.connect(mc.ray_address, mc.workers or None)
    try:
        samples = draw_samples(cfg, *starts(cfg))
        workers = cluster.workers(len(samples), mc.threads) if cluster else worker_count(cfg, len(samples))
        work = blocks(samples, mc.block, workers)
        where = f"{workers} Ray CPUs" if cluster else f"{workers} proc"
        bar = tqdm(total=len(samples), desc=f"monte carlo ({where})", unit="sim", file=sys.stderr,
                   mininterval=0.5, disable=not progress)
        rows = cluster.map(simulate_block, cfg, work, mc.threads) if cluster else \
            local_map(simulate_block, cfg, work, workers)
        with runfiles.TableStream(table, mc.flush_every) as stream:
            _consume(rows, stream, bar)
        bar.close()
    finally:
        if cluster is not None:
            cluster.close()
    return stream.count


def _consume(blocks_of_rows, stream: runfiles.TableStream, bar) -> None:
    for rows in blocks_of_rows:
        for row in rows:
            stream.append(row)
        bar.update(len(rows))


def run_and_write(cfg: FlexlabConfig, folder: Path, overrides: Sequence[str] = (), progress: bool = True) -> str:
    """Run the job and write its table, per-radius summary, figure, claim, metrics and report."""
    run_folder = runfiles.RunFolder(Path(folder))
    start = time.perf_counter()
    n = run(cfg, run_folder.samples, progress=progress)
    elapsed = time.perf_counter() - start
    return summary.write(cfg, run_folder, n, elapsed, overrides)
