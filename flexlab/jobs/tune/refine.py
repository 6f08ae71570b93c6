"""A local refinement after a tuning search: CMA-ES started at the best admissible trial.

TPE spreads its trials over the whole search space; near its best trial a local search can still gain.
``tune.refine_trials`` more trials are proposed by CMA-ES (the ``cmaes`` package, ask/tell) with its
mean at that trial's gains and a small step (``SIGMA0`` of each range, in the unit box where a log range is
uniform in its logarithm).  CMA-ES has no constraints, so a trial over the budget is told a penalised value
(worse than every trial within it, less bad the nearer the budget), one that did not finish a worse one.

The proposals depend only on the seed, the start and the values told, so a refinement killed half-way is
resumed exactly: the finished trials' proposals are asked again and told their recorded values.
"""

from __future__ import annotations

import math

import numpy as np

from flexlab.config.schema import SearchRange

SIGMA0 = 0.03  # CMA-ES's initial step, as a fraction of each (log-)range
POPSIZE = 5  # proposals per generation: a few generations within a small refinement
OVER_BUDGET = 1e6  # + the violation: what a finished trial over the budget is worth to CMA-ES
UNFINISHED = 1e9  # what a trial that did not finish is worth


def to_unit(gains: dict[str, float], space: dict[str, SearchRange]) -> np.ndarray:
    """Gains -> the unit box (log ranges by their logarithm)."""
    return np.array([_fraction(gains[k], r) for k, r in space.items()])


def from_unit(x: np.ndarray, space: dict[str, SearchRange]) -> dict[str, float]:
    """A point of the unit box -> gains, inside their ranges."""
    out = {}
    for v, (k, r) in zip(np.clip(x, 0.0, 1.0), space.items()):
        out[k] = float(math.exp(math.log(r.low) + v * (math.log(r.high) - math.log(r.low))) if r.log
                       else r.low + v * (r.high - r.low))
        out[k] = min(max(out[k], r.low), r.high)
    return out


def _fraction(value: float, r: SearchRange) -> float:
    if r.log:
        return (math.log(value) - math.log(r.low)) / (math.log(r.high) - math.log(r.low))
    return (value - r.low) / (r.high - r.low)


def penalised(row: dict) -> float:
    """What CMA-ES is told for a trial's row: its objective within the budget, else a penalty."""
    if row["feasible"]:
        return float(row["objective"])
    violation = row.get("budget_violation")
    if violation is None or not math.isfinite(violation):
        return UNFINISHED
    return OVER_BUDGET + float(violation)


class Refiner:
    """CMA-ES around ``start`` in the unit box of ``space``, seeded by ``seed``: :meth:`ask` the next gains,
    :meth:`tell` their row."""

    def __init__(self, start: dict[str, float], space: dict[str, SearchRange], seed: int):
        from cmaes import CMA  # only a refining tuning job pays for it

        self.space = space
        d = len(space)
        self._cma = CMA(mean=np.clip(to_unit(start, space), 0.0, 1.0), sigma=SIGMA0,
                        bounds=np.tile([0.0, 1.0], (d, 1)), seed=seed, population_size=max(2, POPSIZE))
        self._x: np.ndarray | None = None
        self._told: list[tuple[np.ndarray, float]] = []

    def ask(self) -> dict[str, float]:
        """The next proposal's gains."""
        self._x = self._cma.ask()
        return from_unit(self._x, self.space)

    def tell(self, row: dict) -> None:
        """The last proposal's result; a full generation updates the distribution."""
        self._told.append((self._x, penalised(row)))
        if len(self._told) == self._cma.population_size:
            self._cma.tell(self._told)
            self._told = []


__all__ = ["Refiner", "from_unit", "penalised", "to_unit"]
