"""The fair comparison: the same budget and trials for every controller, tuned gains that reproduce, P7 at equal effort.

One case (the paper plant), two budgets, 3 trials per search, 2-s runs, a two-point robustness grid.
"""

from __future__ import annotations

import pytest
import yaml

from flexlab import config
from flexlab.claims.claim import Verdict
from flexlab.claims.comparison import p7_superiority
from flexlab.config import ConfigError
from flexlab.jobs.fair import equal_effort as fair, report as fair_report

SMALL = ["fair.cases=[{label: paper, experiment: baselines, budgets: [15.5, 155.0], "
         "overrides: ['comparison.mismatch=[0.2]']}]", "fair.trials=3", "fair.seeds=2", "fair.startup_trials=2", "sim.T=2",
         "metrics.final_window_s=1"]


def compose(overrides):
    return config.to_typed(config.compose(list(overrides)))


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fair")
    overrides = ["+experiment=fair_comparison", *SMALL]
    typed = compose(overrides)
    result = fair.run(typed.fair, compose, folder, overrides)
    fair_report.write(result, folder, overrides)
    return result, folder


@pytest.mark.slow
def test_every_variant_gets_the_same_budget_trials_and_seed(small):
    result, _ = small
    (case,) = result.cases
    assert [b.budget for b in case.budgets] == [15.5, 155.0]
    for outcome in case.budgets:
        assert list(outcome.tunings) == ["nn_dsc", "backstepping_state", "eso", "backstepping_observer"]
        for tuning in outcome.tunings.values():
            assert (tuning.settings.budget, tuning.settings.trials, tuning.settings.seed) == (outcome.budget, 3, 0)
            assert len(tuning.rows) == 6 and [s.seed for s in tuning.searches] == [0, 1]
            assert tuning.cfg.sim.integrator == "bdf" and tuning.cfg.sim.rtol == 1e-7  # the fair job's overrides
            if tuning.best is not None:
                assert tuning.best["max_abs_u"] <= outcome.budget and tuning.best["status"] == "ok"


@pytest.mark.slow
def test_the_comparison_at_the_tuned_gains_reproduces_each_search_s_best_trial(small):
    result, _ = small
    for outcome in result.cases[0].budgets:
        if outcome.comparison is None:
            continue
        for label, run in outcome.comparison.outcomes.items():
            best = outcome.tunings[label].best
            assert run.metrics["max_abs_s1_final"] == best["max_abs_s1_final"], label
            assert run.metrics["max_abs_u"] == best["max_abs_u"], label
        variants = {v.label: v.overrides for v in outcome.comparison.settings.variants}
        gains = outcome.tunings["nn_dsc"].best_gains()
        assert f"controller.c1={gains['c1']!r}" in variants["nn_dsc"]


@pytest.mark.slow
def test_p7_at_equal_effort_is_p7_on_the_tuned_runs_or_inconclusive_without_gains(small):
    result, _ = small
    case = result.cases[0]
    for outcome in case.budgets:
        assert [c.id for c in outcome.equal_effort] == [f"P7{x}@{outcome.budget:g}" for x in "abc"]
        for claim, label in zip(outcome.equal_effort, ["backstepping_state", "eso", "backstepping_observer"]):
            assert claim.statement.endswith(f"nn_dsc vs {label}, each tuned under max |u| ≤ {outcome.budget:g}")
            sides = [outcome.tunings[x].best for x in ("nn_dsc", label)]
            if any(s is None for s in sides):
                assert claim.verdict is Verdict.INCONCLUSIVE and "no gains within" in claim.detail
                continue
            metrics = {x: outcome.comparison.outcomes[x].metrics for x in ("nn_dsc", label)}
            floors = {x: outcome.comparison.floors()[x] for x in ("nn_dsc", label)}
            assert claim.verdict is p7_superiority("nn_dsc", metrics, floors)[0].verdict
    # backstepping on the Luenberger estimate peaks at ~700 N m whatever its gains (the observer's start)
    assert outcome.tunings["backstepping_observer"].best is None


@pytest.mark.slow
def test_a_larger_budget_starts_from_the_smaller_ones_best_and_is_never_worse(small):
    result, _ = small
    small_budget, large_budget = result.cases[0].budgets
    for label, tuning in small_budget.tunings.items():
        if tuning.best is None:
            continue
        larger = large_budget.tunings[label]
        assert larger.settings.start_from == [tuning.best_gains()]
        for search in larger.searches:  # trial 0 or (after the option's own gains, when they differ) trial 1
            starts = [{k: r[f"controller.{k}"] for k in tuning.search} for r in search.rows if r["trial"] < 2]
            assert tuning.best_gains() in starts
        assert max(larger.best["objective"], larger.floor) <= max(tuning.best["objective"], tuning.floor), label


@pytest.mark.slow
def test_the_report_and_the_gains_files(small):
    result, folder = small
    report = (folder / "report.md").read_text()
    for text in ("same effort budget", "3 trials of Optuna's TPE for each of 2 seeds", "### Search spaces",
                 "c1 ∈ [1, 20] log", "best over the seeds (spread), convergence", "% of the budget)",
                 "### Tuned gains", "P7 at equal effort, max \\|u\\| ≤ 15.5", "P7, options' gains"):
        assert text in report, text
    assert (folder / "figures" / "tradeoff_paper.png").exists() and (folder / "figures" / "convergence_paper.png").exists()
    converged = [t.converged for b in result.cases[0].budgets for t in b.tunings.values() if t.best is not None]
    assert ("not converged" in report) == (not all(converged))
    assert (folder / "paper" / "options" / "report.md").exists()
    saved = yaml.safe_load((folder / "gains" / "paper_budget_155.yaml").read_text())
    outcome = result.cases[0].budgets[1]
    assert set(saved) == set(outcome.gains())
    for label, gains in outcome.gains().items():
        assert saved[label] == {f"controller.{k}": v for k, v in gains.items()}


@pytest.mark.parametrize("override, key", [
    ("fair.cases=[{label: paper, experiment: baselines, budgets: [0.0]}]", "fair.cases[0].budgets"),
    ("fair.trials=0", "fair.trials"),
    ("fair.refine_trials=-1", "fair.refine_trials"),
])
def test_bad_fair_settings_name_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        compose(["+experiment=fair_comparison", override])
    assert err.value.key == key


def test_every_search_gets_the_fair_jobs_refinement():
    typed = compose(["+experiment=fair_comparison", "fair.refine_trials=7"])
    tuning = fair.tuning_config(typed, typed.fair, 15.5)
    assert (tuning.tune.refine_trials, tuning.tune.trials, tuning.tune.budget) == (7, typed.fair.trials, 15.5)


def test_a_case_that_is_not_a_comparison_is_refused_before_any_trial(tmp_path):
    overrides = ["+experiment=fair_comparison", "fair.cases=[{label: p, experiment: paper, budgets: [10.0]}]"]
    with pytest.raises(ConfigError, match="must be a comparison experiment"):
        fair.run(compose(overrides).fair, compose, tmp_path, overrides)
    assert not any(tmp_path.iterdir())
