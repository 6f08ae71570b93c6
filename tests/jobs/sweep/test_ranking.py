"""A sweep ranks as a comparison does: never a value below its accuracy floor, never a job outside the
budget, and without a budget it only orders the jobs beside their effort, calling none best."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from flexlab.jobs.rerender import main as rerender_main, recorded_budget
from flexlab.jobs.sweep.aggregate import FLOOR_PREFIX, SweepTable, job_floors
from flexlab.jobs.sweep.report import ranked, sweep_report
from flexlab.runs import runfiles

PRIMARY = "max_abs_s1_final"
FLOOR = 1e-6
# job: (status, max_abs_s1_final, max_abs_u); job 1 is below its floor, job 2 far over the budget of 20,
# job 4 stopped (a plant state crossed its bound).
JOBS = {0: ("ok", 0.05, 15.0), 1: ("ok", 3e-8, 18.0), 2: ("ok", 0.002, 642.5), 3: ("ok", 0.09, 12.0),
        4: ("diverged", math.nan, math.nan)}
STOPPED = "plant state x2 exceeded 1e4 at t = 5.6 s (x2 = -1.048e+04; sim.divergence_bounds.states)"


def table() -> SweepTable:
    rows = [{"job": n, "controller": f"c{n}", "status": s, PRIMARY: v, "max_abs_u": u,
             f"{FLOOR_PREFIX}{PRIMARY}": FLOOR, "message": STOPPED if s != "ok" else None}
            for n, (s, v, u) in JOBS.items()]
    return SweepTable(frame=pd.DataFrame(rows), swept=["controller"], fixed={}, metrics=[PRIMARY, "max_abs_u"],
                      claims=[], planned=len(rows))


def section(text: str, head: str) -> list[list[str]]:
    part = text.split(head)[1].split("\n## ")[0]
    return [[c.strip() for c in line.split("|")[1:-1]] for line in part.splitlines()
            if line.startswith("| ") and not line.startswith("| job")]


def first_table(text: str, head: str) -> list[list[str]]:
    part = text.split(head)[1].split("\n## ")[0].split("Not ranked")[0]
    return [[c.strip() for c in line.split("|")[1:-1]] for line in part.splitlines()
            if line.startswith("| ") and not line.startswith("| job")]


def test_within_a_budget_neither_a_value_below_its_floor_nor_a_job_over_the_budget_ranks():
    t = table()
    assert list(ranked(t, PRIMARY, budget=20.0)["job"]) == [0, 3]
    assert list(ranked(t, PRIMARY)["job"]) == [2, 0, 3]  # no budget: only the floor and the status apply
    text = sweep_report(t, PRIMARY, [], "t", budget=20.0)
    ranking = first_table(text, "## Ranking at equal effort")
    assert [r[0] for r in ranking] == ["0", "3"] and "best first" in text
    not_ranked = {r[0]: r for r in section(text, "Not ranked")}
    assert set(not_ranked) == {"1", "2"}
    assert not_ranked["1"][3] == "< 1e-06" and "3e-08" not in text.split("## Every job")[0]
    assert not_ranked["2"][4] == "642.5 (32.1× budget)"
    assert "**" not in ranking[0][0]


def test_without_a_budget_the_jobs_are_ordered_beside_their_effort_and_none_is_best():
    text = sweep_report(table(), PRIMARY, [], "t")
    head = f"## Ordered by `{PRIMARY}`"
    order = first_table(text, head)
    assert [r[0] for r in order] == ["2", "0", "3"] and [r[4] for r in order] == ["642.5", "15", "12"]
    ranking = text.split(head)[1].split("\n## ")[0]
    assert "at unequal effort" in ranking and "best" not in ranking.replace("called best", "")
    assert [r[0] for r in section(text, "Not ranked")] == ["1"]
    every = {r[0]: r for r in section(text, "## Every job")}
    assert every["1"][3] == "< 1e-06" and every["0"][3] == "0.05"


def test_a_stopped_job_is_not_ranked_and_says_what_crossed_its_bound():
    text = sweep_report(table(), PRIMARY, [], "t", budget=20.0)
    stopped = {r[0]: r for r in section(text, "## Jobs without a complete, bounded run")}
    assert set(stopped) == {"4"} and stopped["4"][-1] == STOPPED.replace("|", "\\|")
    assert "4" not in [r[0] for r in first_table(text, "## Ranking at equal effort")]


def test_a_rerendered_sweep_keeps_the_budget_it_was_reported_with_and_refuses_a_bad_one(tmp_path, capsys):
    (tmp_path / "multirun.yaml").write_text("hydra:\n  callbacks:\n    sweep_report:\n      budget: 15.5\n")
    assert recorded_budget(tmp_path) == 15.5
    (tmp_path / "multirun.yaml").write_text("hydra:\n  callbacks:\n    sweep_report:\n      budget: null\n")
    assert recorded_budget(tmp_path) is None
    assert rerender_main([str(tmp_path), "--budget", "0"]) == 2
    assert "--budget must be > 0" in capsys.readouterr().err


def test_a_jobs_floors_come_from_its_cross_check_else_from_its_tolerances(tmp_path):
    run = runfiles.RunFolder(tmp_path)
    runfiles.write_text(run.config, "sim:\n  rtol: 1.0e-7\n  atol: 1.0e-9\n")
    tolerance = job_floors(run, None)
    assert tolerance[PRIMARY] == pytest.approx(10 * (1e-7 + 1e-9))
    checked = {"integrator": "cvodes", "rtol": 1e-9, "atol": 1e-11, "reference": "bdf rtol 1e-07", "status": "ok",
               "threshold": 1e-3, "floor": 1e-9, "claims": [],
               "metrics": [{"metric": PRIMARY, "value": 0.0123, "crosscheck": 0.0120, "rel_diff": 0.02, "agree": False}]}
    floors = job_floors(run, checked)
    assert floors[PRIMARY] == pytest.approx(10 * 3e-4)  # ten times the two runs' difference
    assert floors["rms_s1_final"] == pytest.approx(tolerance["rms_s1_final"])  # not cross-checked: the tolerances
    assert job_floors(runfiles.RunFolder(tmp_path / "none"), None) == {}


def test_jobs_that_record_no_effort_are_ordered_and_say_so():
    t = table()
    t.frame = t.frame.drop(columns="max_abs_u")
    text = sweep_report(t, PRIMARY, [], "t")
    assert "record no max |u|" in text and [r[4] for r in first_table(text, f"## Ordered by `{PRIMARY}`")] == ["—"] * 3
    assert list(ranked(t, PRIMARY, budget=20.0)["job"]) == []  # within a budget: an unknown effort is not within it
