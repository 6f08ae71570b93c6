"""The falsification search: minimise a spec's robustness over the box, on the batch engine, round by round.

For every spec, radius, method and repetition a sampler proposes ``falsify.batch`` points of the box, the
engine (:class:`flexlab.jobs.falsify.engine.Engine`, built once for the job, on ``falsify.backend``)
simulates them, the robustness of the runs is evaluated a few trajectories at a time on
(trajectories, signals, samples) arrays (:class:`Robustness`), and the sampler is told.  Uniform and Sobol
points do not depend on what the sampler is told: they go to the engine as one stream, so its threads
never wait for a round's robustness.  The last ``falsify.refine`` simulations of a budget refine locally
around the least robust point found.  A search ends at its budget, or (``falsify.stop = first``) after the
round in which a point's robustness fell below 0.  With a :class:`~flexlab.jobs.falsify.journal.Journal`
the rounds a killed job completed are not run again.  Plain values in (the config), a :class:`Result`
out: no Hydra, no files but the journal's."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.falsify.engine import CHUNK, Engine
from flexlab.jobs.falsify.journal import Journal
from flexlab.jobs.falsify.robustness import Robustness
from flexlab.jobs.falsify.samplers import refiner, sampler
from flexlab.jobs.falsify.space import Box
from flexlab.sim import build_closed_loop
from flexlab.sim.closed_loop import ClosedLoop

def least_robust(rho: np.ndarray) -> int:
    """Index of the least robustness (NaN, a run with no robustness, never chosen unless every one is)."""
    return int(np.argmin(np.where(np.isnan(rho), np.inf, rho)))


@dataclass
class Search:
    """One search: what it searched (spec, radius, method, repetition, seed) and every simulation's point
    and robustness in the order the sampler proposed them."""

    spec: str
    radius: float | None
    method: str
    repetition: int
    seed: list[int]
    dims: list[str]
    points: np.ndarray  # (simulations, dims)
    rho: np.ndarray  # (simulations,)
    wall_s: float
    overrides: list[str] = field(default_factory=list)  # the least-robust point as a single run's overrides
    loop: str = ""  # the loop searched (falsify.loops' label; the configured loop's controller name)

    @property
    def simulations(self) -> int:
        """Simulations the search ran."""
        return len(self.rho)

    @property
    def best(self) -> int:
        """Index of the least robustness (:func:`least_robust`)."""
        return least_robust(self.rho)

    @property
    def best_rho(self) -> float:
        """The least robustness the search found."""
        return float(self.rho[self.best])

    @property
    def to_falsify(self) -> int | None:
        """Simulations up to and including the first with robustness < 0 (None: not falsified)."""
        hits = np.flatnonzero(self.rho < 0)
        return int(hits[0]) + 1 if hits.size else None

    def best_so_far(self) -> np.ndarray:
        """The least robustness after each simulation (the convergence figure's line)."""
        return np.minimum.accumulate(np.where(np.isnan(self.rho), np.inf, self.rho))


@dataclass
class Result:
    """Every search of a job, the formulas searched, and the time the simulations took."""

    searches: list[Search]
    formulas: dict[str, str]
    at_start: dict[str, float]  # each spec's robustness on the configured run (the boxes' centre)
    engine: str
    build_s: float
    wall_s: float

    @property
    def simulations(self) -> int:
        """Simulations over every search."""
        return sum(s.simulations for s in self.searches)

    @property
    def loops(self) -> list[str]:
        """The loops searched, in the order they ran."""
        return list(dict.fromkeys(s.loop for s in self.searches))

    @classmethod
    def merged(cls, results: dict[str, "Result"]) -> "Result":
        """The results of several loops as one (formulas and starts keyed ``"<spec> (<loop>)"``)."""
        if len(results) == 1:
            return next(iter(results.values()))
        keyed = lambda label, d: {f"{k} ({label})": v for k, v in d.items()}  # noqa: E731 - two uses below
        return cls([s for r in results.values() for s in r.searches],
                   {k: v for label, r in results.items() for k, v in keyed(label, r.formulas).items()},
                   {k: v for label, r in results.items() for k, v in keyed(label, r.at_start).items()},
                   next(iter(results.values())).engine, sum(r.build_s for r in results.values()),
                   sum(r.wall_s for r in results.values()))

    def summary(self) -> str:
        """The job's console line: searches, simulations and their rate, how many falsified, the least robustness."""
        falsified = sum(s.to_falsify is not None for s in self.searches)
        best = min((s.best_rho for s in self.searches), default=math.nan)
        return (f"{len(self.searches)} searches, {self.simulations} simulations ({self.simulations / self.wall_s:.0f}/s), "
                f"{falsified} falsified; least robustness {best:.4g}")


Prepared = tuple[ClosedLoop, dict[str, Robustness], dict[float | None, Box]]


def prepare(cfg: FlexlabConfig) -> Prepared:
    """The loop, every spec's robustness and every radius's box: each refusal (an unknown signal, a range over
    a parameter the loop does not have) a ConfigError before any simulation."""
    loop = build_closed_loop(cfg)
    f = cfg.falsify
    specs = {text: Robustness(cfg, loop, text) for text in f.spec}
    boxes = {r: Box(cfg, loop, r) for r in (f.radii or [None])}
    return loop, specs, boxes


Rounds = list  # [(points, robustness), ...]: a search's rounds in the order they ran


def search(engine: Engine, text: str, box: Box, method: str, seed: list[int], budget: int, round_size: int,
           stop_first: bool, p: np.ndarray | None = None, done: Rounds = (),
           on_round: Callable[[np.ndarray, np.ndarray], None] | None = None, refine: int = 0,
           refine_sigma: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """One search of at most ``budget`` simulations of the spec ``text``: the points and their robustness in
    proposal order (``p``: the runtime parameters outside the box, default the configured ones).

    The method proposes the first ``budget - refine`` points; the last ``refine`` refine locally
    (:func:`~flexlab.jobs.falsify.samplers.refiner` from the least robust point of the first part, step
    ``refine_sigma``), unless the first part ended the search.  ``done``: the rounds a killed run of the same
    search completed (they are not simulated again: the samplers are told them as before, and propose what
    they proposed then); ``on_round(points, rho)`` after every round run here.
    """
    explored = budget - refine
    split = int(np.searchsorted(np.cumsum([len(v) for _, v in done]), explored, side="right"))
    propose = sampler(method, len(box.dims), seed, round_size)
    points, rho = _phase(engine, text, box, propose, explored, round_size, stop_first, p, done[:split], on_round)
    if refine and not (stop_first and (rho < 0).any()):
        centre = box.unit(points[least_robust(rho)])
        local = refiner(len(box.dims), seed, round_size, centre, refine_sigma)
        more, more_rho = _phase(engine, text, box, local, refine, round_size, stop_first, p, done[split:], on_round)
        points, rho = np.concatenate([points, more]), np.concatenate([rho, more_rho])
    return points, rho


def _phase(engine: Engine, text: str, box: Box, propose, budget: int, round_size: int, stop_first: bool,
           p: np.ndarray | None, done: Rounds, on_round) -> tuple[np.ndarray, np.ndarray]:
    """``budget`` simulations proposed by ``propose`` (after the ``done`` rounds, told again).  An adaptive
    sampler is asked a round at a time; the points of the others go to the engine as one stream and are
    judged :data:`flexlab.jobs.falsify.engine.CHUNK` at a time, the phase ending after the round
    (``round_size`` points from its start) of the first robustness < 0 as if asked round by round."""
    points, rho = [], []
    for V, values in done:
        if propose.adaptive:
            U = propose.ask(len(V))
            if not np.array_equal(box.values(U), V):
                raise RuntimeError("a resumed search proposed other points than its record (a changed sampler?)")
            propose.tell(U, values)
        points.append(V)
        rho.append(values)
    count = sum(len(v) for v in rho)
    over = stop_first and any((v < 0).any() for v in rho)
    if not propose.adaptive and count < budget and not over:
        V, first = box.values(propose.ask(budget)[count:]), count
        stream = engine.stream(text, *box.inputs(V, p), round_size * max(1, CHUNK // round_size), box.seeds(V))
        for values in stream:
            hits = np.flatnonzero(values < 0) if stop_first else ()
            if len(hits):  # the end of the round of the first hit, counted from the search's start
                end = -(-(count + hits[0] + 1) // round_size) * round_size
                values = values[:min(end, budget) - count]
            _record(points, rho, V[count - first:count - first + len(values)], values, on_round)
            count += len(values)
            if len(hits):
                stream.close()
                break
    while propose.adaptive and count < budget and not over:
        U = propose.ask(min(round_size, budget - count))
        V = box.values(U)
        values = engine.robustness(text, *box.inputs(V, p), box.seeds(V))
        propose.tell(U, values)
        _record(points, rho, V, values, on_round)
        count += len(V)
        over = stop_first and bool((values < 0).any())
    return np.concatenate(points), np.concatenate(rho)  # a budget >= 1: at least one round


def _record(points: list, rho: list, V: np.ndarray, values: np.ndarray, on_round) -> None:
    points.append(V)
    rho.append(values)
    if on_round is not None:
        on_round(V, values)


def cases(cfg: FlexlabConfig) -> Iterable[tuple[str, float | None, str, int]]:
    """(spec, radius, method, repetition) of every search, in the order the job runs them."""
    f = cfg.falsify
    for text in f.spec:
        for radius in f.radii or [None]:
            for method in f.method:
                for rep in range(f.repetitions):
                    yield text, radius, method, rep


def run(cfg: FlexlabConfig, progress=None, journal: Journal | None = None, label: str = "",
        prepared: Prepared | None = None) -> Result:
    """Every search of the job (``progress(search)`` after each) on its loop (labelled ``label``); with a
    ``journal``, the rounds it holds are not run again and every round run is added to it.  ``prepared``:
    what :func:`prepare` made of ``cfg`` when the caller has checked it already (else made here)."""
    f = cfg.falsify
    start = time.perf_counter()
    loop, specs, boxes = prepare(cfg) if prepared is None else prepared
    engine = Engine.of(cfg, loop)
    try:
        build_s = time.perf_counter() - start
        at_start = {text: float(engine.robustness(text, loop.p0[None], loop.x0[None])[0]) for text in specs}
        searches = []
        for index, (text, radius, method, rep) in enumerate(cases(cfg)):
            seed = [f.seed, rep]
            done = journal.rounds(index) if journal is not None else []
            began = time.perf_counter() - sum(wall for _, _, wall in done)
            mark = [time.perf_counter()]

            def on_round(V, values, index=index, mark=mark):
                if journal is not None:
                    now = time.perf_counter()
                    journal.append(index, V, values, now - mark[0])
                    mark[0] = now

            points, rho = search(engine, text, boxes[radius], method, seed, f.budget, f.batch, f.stop == "first",
                                 done=[(V, values) for V, values, _ in done], on_round=on_round, refine=f.refine,
                                 refine_sigma=f.refine_sigma)
            found = Search(text, radius, method, rep, seed, boxes[radius].names, points, rho,
                           time.perf_counter() - began, loop=label)
            found.overrides = boxes[radius].overrides(points[found.best])
            searches.append(found)
            if progress is not None:
                progress(found)
    finally:
        engine.close()
    return Result(searches, {t: s.formula for t, s in specs.items()}, at_start, engine.engine, build_s,
                  sum(s.wall_s for s in searches))
