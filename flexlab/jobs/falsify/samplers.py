"""The falsification job's samplers: each proposes points of the unit cube and is told their robustness.

``uniform`` draws independent uniform points (the Monte Carlo job's sampler), ``sobol`` a scrambled Sobol
sequence (scipy.stats.qmc: fills the cube more evenly than random points), ``cmaes`` is CMA-ES (the
``cmaes`` package Optuna's CMA-ES sampler runs, called directly: Optuna reads every trial back from its
storage for each point it proposes, which cost more than a simulation) and ``tpe`` Optuna's
tree-structured Parzen estimator; both move towards the points of low robustness they have been told
about.  The box maps the cube to the search space (:class:`flexlab.jobs.falsify.space.Box`), so every
sampler sees the same problem.  :func:`refiner` is the local refinement a search may end with: CMA-ES
again, started at the least robust point found, with a small step.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

# What an optimiser is told for a robustness of -inf (a run whose state became non-finite): the ranking
# is what counts, and a finite number keeps CMA-ES's mean and step size finite.
FLOOR = -1e12
KINDS = ("cmaes", "tpe", "refine")  # the adaptive samplers and the refinement (each its own stream of seeds)


class Uniform:
    """Independent uniform points, from ``default_rng(seed)``: the n-th point is the same however the points
    are asked for (``adaptive`` False: a search may ask for them all at once)."""

    adaptive = False

    def __init__(self, dim: int, seed, batch: int):
        self.dim, self.rng = dim, np.random.default_rng(seed)

    def ask(self, n: int) -> np.ndarray:
        """``n`` points of the unit cube, one a row."""
        return self.rng.random((n, self.dim))

    def tell(self, U: np.ndarray, rho: np.ndarray) -> None:
        """Random search learns nothing."""


class Sobol(Uniform):
    """A scrambled Sobol sequence, continued from one round to the next (the n-th point is the same however
    the points are asked for)."""

    def __init__(self, dim: int, seed, batch: int):
        from scipy.stats import qmc  # only a Sobol search pays for the import

        self.dim, self.engine = dim, qmc.Sobol(dim, scramble=True, seed=np.random.default_rng(seed))

    def ask(self, n: int) -> np.ndarray:
        """The sequence's next ``n`` points."""
        with warnings.catch_warnings():  # a round that is not a power of 2 loses balance, not validity
            warnings.simplefilter("ignore", UserWarning)
            return self.engine.random(n)


class CmaEs:
    """CMA-ES (the ``cmaes`` package, as Optuna's CMA-ES sampler runs it, without Optuna's per-trial storage):
    a Gaussian search distribution started at the cube's centre with step 1/6 of its side (or at ``mean``
    with step ``sigma``), moved by every ``population`` points told (``falsify.batch``, at least 2; a run
    without robustness told as the worst)."""

    adaptive = True

    def __init__(self, dim: int, seed, batch: int, mean: np.ndarray | None = None, sigma: float = 1 / 6,
                 kind: str = "cmaes"):
        from cmaes import CMA  # only a CMA-ES search pays for the import

        seed = int(np.random.default_rng([*np.atleast_1d(seed).tolist(), KINDS.index(kind)]).integers(2**31))
        self.population = max(batch, 2)
        mean = np.full(dim, 0.5) if mean is None else np.clip(np.asarray(mean, float), 0.0, 1.0)
        self.cma = CMA(mean=mean, sigma=sigma, bounds=np.tile([0.0, 1.0], (dim, 1)), seed=seed,
                       population_size=self.population)
        self.told: list[tuple[np.ndarray, float]] = []

    def ask(self, n: int) -> np.ndarray:
        """``n`` points of the current distribution, one a row."""
        return np.array([self.cma.ask() for _ in range(n)])

    def tell(self, U: np.ndarray, rho: np.ndarray) -> None:
        """The points' robustness; every ``population`` told move the distribution."""
        self.told += [(u, -FLOOR if math.isnan(v) else float(min(max(v, FLOOR), -FLOOR))) for u, v in zip(U, rho)]
        while len(self.told) >= self.population:
            self.cma.tell(self.told[:self.population])
            self.told = self.told[self.population:]


class Tpe:
    """Optuna's TPE in ask-and-tell form over the unit cube (coordinates u0, u1, ...): a round's points
    depend on the robustness told of the rounds before (``adaptive``)."""

    adaptive = True

    def __init__(self, dim: int, seed, batch: int):
        import optuna  # slow to import: only a TPE search pays for it

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        # Each method's own stream (the first round of TPE is random, and must not be CMA-ES's points).
        seed = int(np.random.default_rng([*np.atleast_1d(seed).tolist(), KINDS.index("tpe")]).integers(2**31))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            # a round's points are asked before any is told: the liar keeps them apart
            sampler = optuna.samplers.TPESampler(seed=seed, constant_liar=True, n_startup_trials=min(10, max(batch, 2)))
        self.optuna, self.dim = optuna, dim
        self.study = optuna.create_study(sampler=sampler, direction="minimize")
        self.space = {f"u{i}": optuna.distributions.FloatDistribution(0.0, 1.0) for i in range(dim)}
        self.pending: list = []

    def ask(self, n: int) -> np.ndarray:
        """``n`` new trials of the study, their points as rows (kept until :meth:`tell`)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", self.optuna.exceptions.ExperimentalWarning)
            self.pending = [self.study.ask(self.space) for _ in range(n)]
        return np.array([[t.params[f"u{i}"] for i in range(self.dim)] for t in self.pending])

    def tell(self, U: np.ndarray, rho: np.ndarray) -> None:
        """The asked trials' robustness (NaN: the trial failed; -inf told as FLOOR)."""
        for trial, value in zip(self.pending, rho):
            if math.isnan(value):
                self.study.tell(trial, state=self.optuna.trial.TrialState.FAIL)
            else:
                self.study.tell(trial, float(min(max(value, FLOOR), -FLOOR)))
        self.pending = []


def sampler(method: str, dim: int, seed, batch: int):
    """The sampler ``method`` (one of flexlab.config.validate.FALSIFY_METHODS) over a cube of ``dim`` dimensions."""
    if method == "uniform":
        return Uniform(dim, seed, batch)
    if method == "sobol":
        return Sobol(dim, seed, batch)
    if method == "cmaes":
        return CmaEs(dim, seed, batch)
    return Tpe(dim, seed, batch)


def refiner(dim: int, seed, batch: int, centre: np.ndarray, sigma: float) -> CmaEs:
    """The local refinement of a search seeded ``seed``: CMA-ES from ``centre`` (a point of the unit cube, the
    least robust found) with step ``sigma``, on a stream of seeds of its own."""
    return CmaEs(dim, seed, batch, mean=centre, sigma=sigma, kind="refine")
