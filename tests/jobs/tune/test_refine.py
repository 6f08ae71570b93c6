"""The CMA-ES refinement after a search (``tune.refine_trials``): local around each seed's best admissible
trial, marked in the rows and the report, resumed exactly, and a trial over the budget worse than any within.

An evaluator with a known bowl stands in for the simulations (the search machinery is what is tested); the
searches themselves (Optuna's SQLite study, a few hundred ms a trial) are the slow tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexlab import config
from flexlab.config.schema import SearchRange
from flexlab.jobs.tune import refine, report, search as tune

BUDGET = 40.0
AIM = {"omega0": 300.0, "omegac": 5.0}  # the bowl's bottom, within the budget (effort omega0 / 10)


class Bowl:
    """The tuning evaluator's interface on a bowl in log-gains: objective 1e-3 + squared log-distance to
    ``AIM``, effort omega0 / 10 (over the budget above omega0 = 400); counts its calls."""

    build_time_s = 0.0

    def __init__(self, cfg):
        self.search = tune.search_space(cfg)
        self.calls = []

    def __call__(self, gains):
        self.calls.append(dict(gains))
        d = sum(math.log(gains[k] / AIM[k]) ** 2 for k in AIM)
        return {"status": "ok", "message": "", "max_abs_s1_final": 1e-3 + d, "max_abs_u": gains["omega0"] / 10}


def typed(*overrides):
    return config.to_typed(config.compose(["+experiment=tune", "controller=eso", "tune.startup_trials=2",
                                           f"tune.budget={BUDGET}", "tune.seeds=1", *overrides]))


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    folder = tmp_path_factory.mktemp("refine")
    cfg = typed("tune.trials=4", "tune.refine_trials=6")
    return cfg, folder, tune.run(cfg, folder, Bowl(cfg))


@pytest.mark.slow
def test_the_refinement_follows_the_search_from_its_best_trial_and_is_marked(refined):
    cfg, _, tuning = refined
    rows = tuning.rows
    assert [r["trial"] for r in rows] == list(range(10)) and [r["refined"] for r in rows] == [False] * 4 + [True] * 6
    start = tune.choose(rows[:4])
    space = tuning.search
    steps = [np.abs(refine.to_unit({k: r[f"controller.{k}"] for k in space}, space)
                    - refine.to_unit({k: start[f"controller.{k}"] for k in space}, space)).max() for r in rows[4:9]]
    assert max(steps) < 4 * refine.SIGMA0  # the first generation: a small step around the start
    assert tuning.best["objective"] < start["objective"]  # on a bowl, a local search gains
    text = report.markdown(tuning)
    assert "CMA-ES refinement" in text and f"| {tuning.best['trial']} (**CMA-ES refinement**) |" in text


@pytest.mark.slow
def test_a_refinement_resumes_exactly_and_goes_on_when_asked_for_more(refined):
    cfg, folder, first = refined
    again = Bowl(cfg)
    same = tune.run(cfg, folder, again)
    assert again.calls == [] and same.rows == first.rows
    more_cfg = typed("tune.trials=4", "tune.refine_trials=8")
    more = Bowl(more_cfg)
    longer = tune.run(more_cfg, folder, more)
    assert len(more.calls) == 2 and longer.rows[:10] == first.rows
    assert tune.study_name(more_cfg) == tune.study_name(cfg)  # more refinement continues the same study


@pytest.mark.slow
def test_no_refinement_without_an_admissible_trial(tmp_path):
    cfg = typed("tune.trials=3", "tune.refine_trials=4", "tune.budget=0.001")  # every trial over the budget
    tuning = tune.run(cfg, tmp_path, Bowl(cfg))
    assert len(tuning.rows) == 3 and tuning.best is None and not any(r["refined"] for r in tuning.rows)


def test_the_refinement_is_told_a_trial_over_the_budget_is_worse_than_any_within():
    within = {"feasible": True, "objective": 50.0, "budget_violation": -1.0}
    near = {"feasible": False, "objective": 1e-4, "budget_violation": 0.5}
    far = {"feasible": False, "objective": 1e-4, "budget_violation": 500.0}
    lost = {"feasible": False, "objective": math.nan, "budget_violation": math.nan}
    values = [refine.penalised(r) for r in (within, near, far, lost)]
    assert values == sorted(values) and len(set(values)) == 4


def test_gains_and_the_unit_box_map_back_and_forth():
    space = {"a": SearchRange(low=1.0, high=100.0, log=True), "b": SearchRange(low=-2.0, high=2.0, log=False)}
    gains = {"a": 10.0, "b": 1.0}
    unit = refine.to_unit(gains, space)
    assert unit == pytest.approx([0.5, 0.75])
    assert refine.from_unit(unit, space) == pytest.approx(gains)
    assert refine.from_unit(np.array([1.3, -0.2]), space) == {"a": 100.0, "b": -2.0}  # kept inside the ranges


def test_the_same_seed_start_and_results_give_the_same_proposals():
    """What resuming rests on: a refiner made again and told the recorded rows asks what the first asked."""
    space = {"omega0": SearchRange(low=10.0, high=1000.0, log=True), "omegac": SearchRange(low=1.0, high=50.0, log=True)}
    start = {"omega0": 100.0, "omegac": 5.0}

    def proposals(seed, n):
        r, out = refine.Refiner(start, space, seed), []
        for k in range(n):
            gains = r.ask()
            out.append(gains)
            r.tell({"feasible": True, "objective": sum(math.log(gains[g] / 30) ** 2 for g in gains)})
        return out

    first = proposals(7, 2 * refine.POPSIZE + 1)
    assert proposals(7, 2 * refine.POPSIZE + 1) == first  # past a generation's update: the same again
    assert proposals(8, 2) != first[:2]
    mean = refine.to_unit(start, space)
    assert max(np.abs(refine.to_unit(g, space) - mean).max() for g in first[:refine.POPSIZE]) < 4 * refine.SIGMA0
