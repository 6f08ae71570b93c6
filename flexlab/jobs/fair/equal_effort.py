"""A fair comparison: every controller tuned under the same effort budget and trials, then compared.

``+experiment=fair_comparison``.  For each case (a plant with its comparison experiment, e.g.
``baselines`` and ``baselines_quanser``) and each of its budgets, every variant of that comparison is tuned
by :mod:`flexlab.jobs.tune.search` with the same ``fair.trials`` and ``fair.seed`` (its own declared search space; one
built loop per variant serves all its trials and budgets), and the variants are then compared at their
tuned gains by :func:`flexlab.jobs.compare.comparison.run` — the same metrics, P6–P8 as ``+experiment=baselines``.  The
comparison at the options' gains is run too, so the report judges **P7 at equal effort** beside the P7 of
the options.  A variant with no trial within the budget has no tuned gains: it is left out of that budget's
comparison, and P7 against it is ``inconclusive`` (no gains within the budget were found in the trials).

Configs are composed by the caller (``compose(overrides) -> FlexlabConfig``; nothing here knows Hydra).
Every config is composed and checked before the first trial.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from flexlab.claims.claim import Claim, Verdict
from flexlab.claims.comparison import p7_superiority
from flexlab.config.schema import ComparisonVariant, FairCase, FairConfig, FlexlabConfig, TuneConfig
from flexlab.config.validate import ConfigError, validate
from flexlab.jobs.compare import comparison as compare
from flexlab.jobs.phases import announce
from flexlab.jobs.tune import search as tune

Compose = Callable[[Sequence[str]], FlexlabConfig]
DROPPED = ("+experiment=", "fair.")  # the fair job's own overrides: not passed to a case's configs


@dataclass
class Case:
    """One case, composed: its comparison's settings and each variant's config (at the option's gains)."""

    spec: FairCase
    base: FlexlabConfig
    variants: dict[str, FlexlabConfig]

    @property
    def claimed(self) -> str:
        """The variant the claims speak about (the comparison's first)."""
        return next(iter(self.variants))


@dataclass
class BudgetOutcome:
    """One case at one budget: each variant's search, the comparison at the tuned gains, P7 at equal effort."""

    budget: float
    tunings: dict[str, tune.Tuning]
    comparison: compare.Comparison | None
    equal_effort: list[Claim]

    def gains(self) -> dict[str, dict[str, float]]:
        """Each variant's tuned gains at this budget; a variant that found none within it is left out."""
        return {label: t.best_gains() for label, t in self.tunings.items() if t.best is not None}


@dataclass
class CaseOutcome:
    """One case: its comparison at the options' gains and its outcome at each budget."""
    case: Case
    options: compare.Comparison
    budgets: list[BudgetOutcome]


@dataclass
class FairComparison:
    """Every case of a fair comparison, with the settings they shared."""
    settings: FairConfig
    cases: list[CaseOutcome]
    timings: dict[str, float] = field(default_factory=dict)


def case_overrides(settings: FairConfig, spec: FairCase, overrides: Sequence[str]) -> list[str]:
    """A case's configs: its experiment, the fair job's overrides, the case's own, then the user's."""
    own = [o for o in overrides if not o.lstrip("+~").startswith(DROPPED[1]) and not o.startswith(DROPPED[0])]
    return [f"+experiment={spec.experiment}", *settings.overrides, *spec.overrides, *own]


def plan(settings: FairConfig, compose: Compose, overrides: Sequence[str] = ()) -> list[Case]:
    """Every case and variant composed and checked (parts fit, a search space each) before any work."""
    cases = []
    for spec in settings.cases:
        base_overrides = case_overrides(settings, spec, overrides)
        try:
            base = compose(base_overrides)
        except ConfigError as err:
            raise ConfigError(f"fair case '{spec.label}': {err.key}", err.value, err.allowed) from None
        if base.comparison is None:
            raise ConfigError("fair.cases.experiment", spec.experiment,
                              f"case '{spec.label}': must be a comparison experiment (one with comparison.variants)")
        variants = {}
        for variant in base.comparison.variants:
            where = f"fair case '{spec.label}', variant '{variant.label}'"
            try:
                cfg = compose([*base_overrides, *variant.overrides])
                compare.check_variants({variant.label: cfg})
                tune.search_space(cfg)
                for budget in spec.budgets:
                    tuning_config(cfg, settings, budget)
            except ConfigError as err:
                raise ConfigError(f"{where}: {err.key}", err.value, err.allowed) from None
            variants[variant.label] = cfg
        cases.append(Case(spec, base, variants))
    return cases


def tuning_config(cfg: FlexlabConfig, settings: FairConfig, budget: float,
                  start_from: Sequence[dict[str, float]] = ()) -> FlexlabConfig:
    """A variant's config as a tuning job under ``budget``, with the fair job's trials and seeds, starting from
    ``start_from`` (the smaller budgets' best gains)."""
    return validate(dataclasses.replace(cfg, tune=TuneConfig(
        budget=float(budget), trials=settings.trials, seed=settings.seed, seeds=settings.seeds,
        startup_trials=settings.startup_trials, converged_tol=settings.converged_tol,
        refine_trials=settings.refine_trials, start_from=[dict(g) for g in start_from])))


def budget_label(budget: float) -> str:
    """The folder (and gains file) name of a budget: ``budget_15.5``."""
    return f"budget_{budget:g}"


def run(settings: FairConfig, compose: Compose, folder: Path, overrides: Sequence[str] = (),
        log: Callable[[str], None] = lambda line: None) -> FairComparison:
    """Tune every variant of every case at every budget, compare at the options' and the tuned gains."""
    cases = plan(settings, compose, overrides)
    timings: dict[str, float] = {}
    outcomes = []
    for case in cases:
        start = time.perf_counter()
        options = compare.run(case.base.comparison, case.variants)
        timings[f"{case.spec.label}: comparison at the options' gains"] = time.perf_counter() - start
        log(f"{case.spec.label}: options compared")
        evaluators = {label: tune.Evaluator(cfg) for label, cfg in case.variants.items()}
        budgets = []
        found: dict[str, list[dict[str, float]]] = {label: [] for label in case.variants}  # smaller budgets' best
        for budget in sorted(case.spec.budgets):
            start = time.perf_counter()
            where = Path(folder) / case.spec.label / budget_label(budget)
            tunings = {}
            for label, cfg in case.variants.items():
                announce(f"fair comparison: {case.spec.label} {budget_label(budget)} {label}: tuning "
                         f"({settings.seeds} x {settings.trials} trials)", cfg.run.progress)
                tunings[label] = tune.run(tuning_config(cfg, settings, budget, found[label]),
                                          where / "tuning" / label, evaluators[label])
                if tunings[label].best is not None:
                    found[label].append(tunings[label].best_gains())
                log(f"{case.spec.label} {budget_label(budget)} {label}: {tune.summary_line(tunings[label])}")
            timings[f"{case.spec.label} {budget_label(budget)}: tuning"] = time.perf_counter() - start
            start = time.perf_counter()
            comparison = tuned_comparison(case, tunings)
            timings[f"{case.spec.label} {budget_label(budget)}: comparison at the tuned gains"] = \
                time.perf_counter() - start
            budgets.append(BudgetOutcome(budget, tunings, comparison, equal_effort(case, budget, tunings, comparison)))
        outcomes.append(CaseOutcome(case, options, budgets))
    return FairComparison(settings, outcomes, timings)


def tuned_comparison(case: Case, tunings: dict[str, tune.Tuning]) -> compare.Comparison | None:
    """The comparison of the variants that found gains within the budget (None: fewer than two, or not the
    claimed one)."""
    found = {label: t for label, t in tunings.items() if t.best is not None}
    if case.claimed not in found or len(found) < 2:
        return None
    configs = {label: tune.with_gains(case.variants[label], t.best_gains()) for label, t in found.items()}
    variants = [ComparisonVariant(v.label, [*v.overrides, *tune.gain_overrides(found[v.label].best_gains())])
                for v in case.base.comparison.variants if v.label in found]
    return compare.run(dataclasses.replace(case.base.comparison, variants=variants), configs)


EQUAL_EFFORT_STATEMENT = "the scheme is superior at equal effort (Sec. 5)"


def equal_effort(case: Case, budget: float, tunings: dict[str, tune.Tuning],
                 comparison: compare.Comparison | None) -> list[Claim]:
    """P7 against each baseline with both tuned under max |u| <= budget: the same tracking test as P7, or
    ``inconclusive`` when either side found no gains within the budget."""
    claimed, out = case.claimed, []
    settings = next(iter(tunings.values())).settings
    trials = settings.trials
    for k, label in enumerate(lbl for lbl in case.variants if lbl != claimed):
        claim_id = f"P7{chr(ord('a') + k)}@{budget:g}"
        statement = f"{EQUAL_EFFORT_STATEMENT}: {claimed} vs {label}, each tuned under max |u| ≤ {budget:g}"
        missing = [who for who in (claimed, label) if tunings[who].best is None]
        if missing or comparison is None:
            out.append(Claim(claim_id, statement, "as P7, at the tuned gains", Verdict.INCONCLUSIVE, None,
                             f"{claimed} lower on both final-window max |s1| and RMS s1",
                             f"no gains within max |u| ≤ {budget:g} found for {' and '.join(missing)} in "
                             f"{settings.seeds} x {trials} trials: no comparison at this effort"))
            continue
        metrics = {lbl: comparison.outcomes[lbl].metrics for lbl in (claimed, label)}
        floors = {lbl: comparison.floors()[lbl] for lbl in (claimed, label)}
        judged = p7_superiority(claimed, metrics, floors)[0]
        open_searches = [f"{who} seed {s.seed}" for who in (claimed, label) for s in tunings[who].searches
                         if not s.converged]
        detail = judged.detail + (f"; rests on a search that did not converge ({', '.join(open_searches)}): more "
                                  "trials may change it" if open_searches else "")
        seeds = settings.seeds
        out.append(dataclasses.replace(judged, id=claim_id, statement=statement, detail=detail,
                                       check=f"as P7; both tuned by TPE, {seeds} seeds x {trials} trials, "
                                             f"max |u| ≤ {budget:g}",
                                       value={**(judged.value or {}), "converged": not open_searches}))
    return out


def gains_file(case: CaseOutcome, outcome: BudgetOutcome) -> dict:
    """The tuned gains of one case and budget, by variant label: what ``comparison.tuned_gains`` reads."""
    return {label: {tune.gain_column(k): float(v) for k, v in gains.items()}
            for label, gains in outcome.gains().items()}


def summary(fair: FairComparison) -> dict:
    """The fair comparison's numbers as plain data (``fair.json``): each case's options, tuned gains and claims."""
    return {
        "trials": fair.settings.trials, "seed": fair.settings.seed, "seeds": fair.settings.seeds,
        "cases": [{
            "label": c.case.spec.label, "experiment": c.case.spec.experiment,
            "options": {"metrics": c.options.variant_metrics(), "claims": [x.to_dict() for x in c.options.claims]},
            "budgets": [{
                "budget": b.budget,
                "tuned": {label: {"gains": t.best_gains(), "best": t.best, "floor": t.floor,
                                  "confirmed": t.confirmed, "converged": t.converged, "spread": t.spread(),
                                  "feasible_trials": sum(r["feasible"] for r in t.rows)}
                          for label, t in b.tunings.items()},
                "claims": [x.to_dict() for x in (b.comparison.claims if b.comparison else [])],
                "equal_effort": [x.to_dict() for x in b.equal_effort],
            } for b in c.budgets],
        } for c in fair.cases],
        "timings_s": fair.timings,
    }
