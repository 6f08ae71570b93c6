"""Where a falsification search's simulations run, and the only numbers that come back: their robustness.

``falsify.backend``: ``serial`` runs them in this process, on the batch engine's ``threads`` threads;
``processes`` in local worker processes (joblib's, as the Monte Carlo job's local backend:
:func:`flexlab.jobs.montecarlo.runner.local_map`), ``ray`` as Ray tasks
(:class:`flexlab.jobs.montecarlo.ray_backend.RayCluster`), each worker with a batch engine of its own.
Every backend turns rows of (runtime parameters, start state) into the same robustness, row by row: a
simulation is deterministic and does not depend on its neighbours, so the search is the same on each.

The loop the engine simulates logs only the signals the job's specs read (:func:`reading`): the
driver evaluates no signal that no robustness needs.  :meth:`Engine.stream` keeps the workers busy across
a search's rounds when the points do not depend on the robustness (uniform, Sobol): the rows go to the
engine as one stream, and their robustness comes back a chunk at a time.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from itertools import islice
from typing import Callable, Iterator, Sequence

import casadi as ca
import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.falsify.robustness import Robustness
from flexlab.jobs.falsify.space import with_seed
from flexlab.runs.provenance import config_hash
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.closed_loop import ClosedLoop

CHUNK = 256  # rows per task of a worker, and per yield of a stream
IN_FLIGHT = 4  # simulations per thread in flight (each a whole trajectory held): memory, not speed


def reading(loop: ClosedLoop, signals: Sequence[str]) -> ClosedLoop:
    """``loop`` logging only the ``signals`` (of its logged ones; states are integrated anyway): the same
    ODE and start, so the same trajectories, with fewer numbers computed per output sample.  A sampled-data
    loop is kept whole (its implementation computes its signals itself)."""
    wanted = [n for n in loop.signal_names if n in set(signals) and n not in set(loop.state_names)]
    if loop.sampling is not None or len(wanted) == len(loop.signal_names):
        return loop
    wanted = wanted or loop.signal_names[:1]  # a driver logs at least one signal
    logged = {n: loop.logged[n] for n in wanted}
    signals_fn = ca.Function("signals", [loop.t, loop.X, loop.p], [ca.vertcat(*logged.values())])
    return dataclasses.replace(loop, signal_names=wanted, signals=signals_fn, logged=logged)


class Local:
    """The job's loop, the robustness of its specs ``texts`` and a batch engine on ``threads`` threads, built
    once per process."""

    def __init__(self, cfg: FlexlabConfig, texts: Sequence[str], threads: int, loop: ClosedLoop | None = None):
        loop = build_closed_loop(cfg) if loop is None else loop
        self.specs = {text: Robustness(cfg, loop, text) for text in texts}
        needed = {name for spec in self.specs.values() for name in spec.spec.signals}
        self.batch = Batch(reading(loop, needed), cfg, engine=cfg.sim.integrator, workers=threads,
                           block=IN_FLIGHT * threads)

    def stream(self, text: str, P: np.ndarray, X0: np.ndarray, chunk: int) -> Iterator[np.ndarray]:
        """The robustness of the rows, ``chunk`` at a time, the engine's threads never waiting for a chunk's."""
        results, spec = self.batch.results(P, X0), self.specs[text]
        while (values := spec.of(islice(results, chunk))).size:
            yield values


class Locals:
    """A :class:`Local` per noise seed (None: the configured loop, ``loop`` when given, built at once), each
    built the first time it is asked for: a seed is a loop of its own."""

    def __init__(self, cfg: FlexlabConfig, texts: Sequence[str], threads: int, loop: ClosedLoop | None = None):
        self.cfg, self.texts, self.threads = cfg, tuple(texts), threads
        self._built: dict[int | None, Local] = {} if loop is None else {None: Local(cfg, texts, threads, loop)}

    def __call__(self, seed: int | None) -> Local:
        if seed not in self._built:
            self._built[seed] = Local(self.cfg if seed is None else with_seed(self.cfg, seed), self.texts,
                                      self.threads)
        return self._built[seed]


def by_seed(local: Callable[[int | None], Local], text: str, P: np.ndarray, X0: np.ndarray,
            seeds: np.ndarray | None) -> np.ndarray:
    """The robustness of the rows, each on the loop of its noise seed (``local(seed)``; None: the configured)."""
    if seeds is None:
        return np.concatenate(list(local(None).stream(text, P, X0, len(P))))
    rho = np.empty(len(P))
    for seed in np.unique(seeds):
        rows = np.flatnonzero(seeds == seed)
        rho[rows] = np.concatenate(list(local(int(seed)).stream(text, P[rows], X0[rows], len(rows))))
    return rho


_LOCAL = threading.local()  # per worker process: the Locals of the (config, specs, threads) it was given


def robustness_block(cfg: FlexlabConfig, block: tuple) -> np.ndarray:
    """A worker's task: the robustness of the spec ``text`` on the rows (P, X0) of ``block`` = (the job's spec
    texts, threads, text, P, X0, the rows' noise seeds or None)."""
    texts, threads, text, P, X0, seeds = block
    key = (config_hash(cfg), texts, threads)
    if getattr(_LOCAL, "key", None) != key:
        _LOCAL.key, _LOCAL.locals = key, Locals(cfg, texts, threads)
    return by_seed(_LOCAL.locals, text, P, X0, seeds)


class Engine:
    """The simulations of a job's searches of the specs ``texts`` on ``backend`` (``workers`` processes or Ray
    tasks of ``threads`` threads each, 0: one per ``threads`` cores); :meth:`close` releases Ray."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop, texts: Sequence[str], backend: str = "serial",
                 threads: int = 2, workers: int = 0, ray_address: str | None = None, section: str = "falsify"):
        self.cfg, self.texts, self.threads, self.cluster = cfg, tuple(texts), threads, None
        self.locals = Locals(cfg, texts, threads, loop) if backend == "serial" else None
        if backend == "ray":
            from flexlab.jobs.montecarlo.ray_backend import RayCluster  # Ray: only a job on it

            self.cluster = RayCluster.connect(ray_address, workers or None, section=section)
            self.workers = self.cluster.workers(10**9, threads)
        else:
            self.workers = workers or max(1, (os.cpu_count() or 1) // threads)

    @classmethod
    def of(cls, cfg: FlexlabConfig, loop: ClosedLoop) -> "Engine":
        """The engine ``cfg.falsify`` asks for."""
        f = cfg.falsify
        return cls(cfg, loop, f.spec, f.backend, f.threads, f.workers, f.ray_address)

    @property
    def engine(self) -> str:
        """The integrator that runs the simulations."""
        return self.locals(None).batch.engine if self.locals is not None else self.cfg.sim.integrator

    def robustness(self, text: str, P: np.ndarray, X0: np.ndarray, seeds: np.ndarray | None = None) -> np.ndarray:
        """The robustness of one round's rows (``seeds``: each row's noise seed, None: the configured one)."""
        return np.concatenate(list(self.stream(text, P, X0, len(P), seeds)))

    def stream(self, text: str, P: np.ndarray, X0: np.ndarray, chunk: int,
               seeds: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """The robustness of the rows, ``chunk`` rows at a time, in order (closing it stops the rest)."""
        if self.locals is not None and seeds is None:
            yield from self.locals(None).stream(text, P, X0, chunk)
            return
        if self.locals is not None:  # a chunk's rows grouped by seed, each group on its seed's loop
            for i in range(0, len(P), chunk):
                yield by_seed(self.locals, text, P[i:i + chunk], X0[i:i + chunk], seeds[i:i + chunk])
            return
        size = max(1, min(CHUNK, math.ceil(len(P) / self.workers)))
        blocks = [(self.texts, self.threads, text, P[i:i + size], X0[i:i + size],
                   None if seeds is None else seeds[i:i + size]) for i in range(0, len(P), size)]
        if self.cluster is not None:
            parts = self.cluster.map(robustness_block, self.cfg, blocks, self.threads)
        else:
            from flexlab.jobs.montecarlo.runner import local_map  # joblib: only the processes backend

            parts = local_map(robustness_block, self.cfg, blocks, self.workers)
        pending = np.zeros(0)
        for part in parts:
            pending = np.concatenate([pending, part])
            while len(pending) >= chunk:
                yield pending[:chunk]
                pending = pending[chunk:]
        if len(pending):
            yield pending

    def close(self) -> None:
        """Disconnect from Ray (the local processes stay in joblib's pool for the next job of this process)."""
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
