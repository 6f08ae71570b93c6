"""The falsification search: minimise a spec's robustness over the box, on the batch engine, round by round.

For every spec, radius, method and repetition a sampler proposes ``falsify.batch`` points of the box, the
batch engine (:class:`flexlab.sim.batch.Batch`, built once for the job) simulates them on
``falsify.threads`` threads, the robustness of the whole round is evaluated at once on a
(trajectories, signals, samples) array (:class:`Robustness`), and the sampler is told.  A search ends at
its budget, or (``falsify.stop = first``) after the round in which a point's robustness fell below 0.
Plain values in (the config), a :class:`Result` out: no Hydra, no files.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from flexlab.claims.formulas import ClaimSpec, stop_margin
from flexlab.claims.run_claims import claim_specs
from flexlab.config.schema import FlexlabConfig
from flexlab.config.validate import CLAIM_SPECS
from flexlab.jobs.falsify.samplers import sampler
from flexlab.jobs.falsify.space import Box
from flexlab.registry.rules import ConfigError
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.result import SimResult
from flexlab.specs import Spec, SpecSyntaxError, compile_spec

USER_SPEC = "falsify"  # the name a formula's replay gives it (claim "spec:falsify")


class Robustness:
    """The robustness of one spec on runs of ``loop``: a claim's (capped by a divergence crossing, as in
    claims.json) or a formula's (on the samples the run has, as a ``specs`` entry is judged)."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop, text: str):
        names = [*loop.state_names, *(n for n in loop.signal_names if n not in loop.state_names)]
        self.text = text
        self.claim: ClaimSpec | None = None
        if text in CLAIM_SPECS:
            self.claim = claim_specs(cfg, loop.layout, names).get(text)
            if self.claim is None:
                raise ConfigError("falsify.spec", text, "does not apply to this loop (P5 needs an estimator)")
            self.spec: Spec = self.claim.spec
        else:
            try:
                self.spec = compile_spec(text, names, cfg.sim.dt)
            except SpecSyntaxError as err:
                raise ConfigError("falsify.spec", text, str(err)) from None

    @property
    def formula(self) -> str:
        """The formula searched, as compiled (a claim's in full)."""
        return self.spec.text

    def of(self, results: list[SimResult]) -> np.ndarray:
        """One robustness per run, the runs' signals evaluated as one (trajectories, signals, samples) array."""
        sizes = np.array([r.t.size for r in results])
        rho = np.full(len(results), math.nan)
        ran = np.flatnonzero(sizes > 0)
        if ran.size:
            X = np.zeros((ran.size, len(self.spec.signals), sizes.max()))
            for row, i in enumerate(ran):
                X[row, :, :sizes[i]] = self.spec.rows_of(results[i])
            rho[ran] = self.spec.robustness(X, sizes[ran])
        if self.claim is not None:
            caps = np.array([self.claim.scale * stop_margin(r) for r in results])
            rho = np.where(np.isnan(rho), rho, np.minimum(rho, caps))
        return rho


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

    @property
    def simulations(self) -> int:
        """Simulations the search ran."""
        return len(self.rho)

    @property
    def best(self) -> int:
        """Index of the least robustness (NaN, a run with no robustness, never chosen)."""
        finite = np.where(np.isnan(self.rho), np.inf, self.rho)
        return int(np.argmin(finite))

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

    def summary(self) -> str:
        """The job's console line: searches, simulations and their rate, how many falsified, the least robustness."""
        falsified = sum(s.to_falsify is not None for s in self.searches)
        best = min((s.best_rho for s in self.searches), default=math.nan)
        return (f"{len(self.searches)} searches, {self.simulations} simulations ({self.simulations / self.wall_s:.0f}/s), "
                f"{falsified} falsified; least robustness {best:.4g}")


def prepare(cfg: FlexlabConfig) -> tuple[ClosedLoop, dict[str, Robustness], dict[float | None, Box]]:
    """The loop, every spec's robustness and every radius's box: each refusal (an unknown signal, a range over
    a parameter the loop does not have) a ConfigError before any simulation."""
    loop = build_closed_loop(cfg)
    f = cfg.falsify
    specs = {text: Robustness(cfg, loop, text) for text in f.spec}
    boxes = {r: Box(cfg, loop, r) for r in (f.radii or [None])}
    return loop, specs, boxes


def search(batch: Batch, box: Box, robustness: Robustness, method: str, seed: list[int], budget: int,
           round_size: int, stop_first: bool, p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One search of at most ``budget`` simulations: the points and their robustness in proposal order
    (``p``: the runtime parameters outside the box, default the configured ones)."""
    propose = sampler(method, len(box.dims), seed, round_size)
    points, rho = [], []
    done = 0
    while done < budget:
        U = propose.ask(min(round_size, budget - done))
        V = box.values(U)
        values = robustness.of(list(batch.results(*box.inputs(V, p))))
        propose.tell(U, values)
        points.append(V)
        rho.append(values)
        done += len(V)
        if stop_first and (values < 0).any():
            break
    return np.concatenate(points), np.concatenate(rho)


def cases(cfg: FlexlabConfig) -> Iterable[tuple[str, float | None, str, int]]:
    """(spec, radius, method, repetition) of every search, in the order the job runs them."""
    f = cfg.falsify
    for text in f.spec:
        for radius in f.radii or [None]:
            for method in f.method:
                for rep in range(f.repetitions):
                    yield text, radius, method, rep


def run(cfg: FlexlabConfig, progress=None) -> Result:
    """Every search of the job (``progress(search)`` after each)."""
    f = cfg.falsify
    start = time.perf_counter()
    loop, specs, boxes = prepare(cfg)
    batch = Batch(loop, cfg, engine=cfg.sim.integrator, workers=f.threads, block=max(f.batch, f.threads))
    build_s = time.perf_counter() - start
    configured = list(batch.results(loop.p0[None], loop.x0[None]))
    at_start = {text: float(spec.of(configured)[0]) for text, spec in specs.items()}
    searches = []
    for text, radius, method, rep in cases(cfg):
        seed = [f.seed, rep]
        began = time.perf_counter()
        points, rho = search(batch, boxes[radius], specs[text], method, seed, f.budget, f.batch, f.stop == "first")
        found = Search(text, radius, method, rep, seed, boxes[radius].names, points, rho,
                       time.perf_counter() - began)
        found.overrides = boxes[radius].overrides(points[found.best])
        searches.append(found)
        if progress is not None:
            progress(found)
    return Result(searches, {t: s.formula for t, s in specs.items()}, at_start, batch.engine, build_s,
                  sum(s.wall_s for s in searches))
