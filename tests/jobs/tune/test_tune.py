"""The tuning job: declared search spaces, refusals in one line, a choice that is feasible and reproduces.

Small searches on short horizons: a handful of trials of 2-s runs.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pandas as pd
import pytest
import yaml

from flexlab import config
from flexlab.config import ConfigError
from flexlab.config.errors import one_line
from flexlab.jobs.run import simulate
from flexlab.jobs.tune import search as tune
from flexlab.system import resolve
from tests.support import ROOT

SHORT = ["sim.T=2", "metrics.final_window_s=1"]


BAD_OPTIONS = {  # search spaces naming keys the controller does not have, or a key that is not a number
    "bs_k9.yaml": "defaults:\n  - backstepping\n  - _self_\nsearch:\n  k9: {low: 1.0, high: 2.0}\n",
    "eso_b0.yaml": "defaults:\n  - eso\n  - _self_\nsearch:\n  b0: {low: 1.0, high: 2.0}\n",
}


def typed(*overrides):
    return config.to_typed(config.compose(["+experiment=tune", *SHORT, *overrides]))


@pytest.fixture(scope="module")
def bad_conf(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad_search")
    (folder / "controller").mkdir()
    for name, text in BAD_OPTIONS.items():
        (folder / "controller" / name).write_text(text)
    return folder


@pytest.mark.parametrize("overrides, key, text", [
    (["controller.search.c1.low=30"], "controller.search.c1.high", "must be > its low"),
    (["controller=eso", "controller.search.omega0.low=0"], "controller.search.omega0.low", "log-scale"),
    (["controller=bs_k9"], "controller.search.k9", "must be a key of the controller"),
    (["controller=eso_b0"], "controller.search.b0", "holding a number"),
    (["tune.budget=0"], "tune.budget", "must be > 0"),
    (["tune.trials=0"], "tune.trials", "must be >= 1"),
])
def test_bad_search_and_tune_settings_name_the_key(bad_conf, overrides, key, text):
    with pytest.raises(ConfigError) as err:
        typed(f"hydra.searchpath=[file://{bad_conf}]", *overrides)
    assert err.value.key == key and text in str(err.value)


def test_a_gain_the_loop_does_not_read_is_refused_before_any_trial(tmp_path):
    cfg = typed("controller=eso", "controller.k=[1296,864,216,24]", "controller.beta=[200,16000,640000,1.28e7,1.024e8]")
    with pytest.raises(ConfigError, match=r"controller\.search\.omega0 = 'omega0' is invalid: controller\.omega0 is not"):
        tune.run(cfg, tmp_path)
    assert not (tmp_path / tune.STUDY_FILE).exists()


@pytest.mark.slow
@pytest.mark.parametrize("bad", ["tune.budget=-1", "tune.trials=0", "controller.search.c2.high=0.5"])
def test_cli_refuses_bad_tuning_input_in_one_line_before_any_work(tmp_path, bad):
    run = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=tune", bad, f"hydra.run.dir={run}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and bad.split("=")[0].rsplit(".", 1)[0] in lines[0], done.stderr
    assert not (run / tune.STUDY_FILE).exists()


def test_rows_choice_and_pareto_front_follow_their_definitions():
    ok = {"status": "ok", "max_abs_s1_final": 0.1, "max_abs_u": 5.0}
    rows = [tune.trial_row(0, {"c1": 1.0}, {**ok, "max_abs_s1_final": 0.01, "max_abs_u": 20.0}, 10.0),  # over budget
            tune.trial_row(1, {"c1": 2.0}, {"status": "diverged", "max_abs_s1_final": None, "max_abs_u": 3.0}, 10.0),
            tune.trial_row(2, {"c1": 3.0}, ok, 10.0),
            tune.trial_row(3, {"c1": 4.0}, {**ok, "max_abs_s1_final": 0.2, "max_abs_u": 1.0}, 10.0),
            tune.trial_row(4, {"c1": 5.0}, {**ok, "max_abs_s1_final": 0.3, "max_abs_u": 6.0}, 10.0)]
    assert [r["feasible"] for r in rows] == [False, False, True, True, True]
    assert rows[0]["budget_violation"] == 10.0 and math.isnan(rows[1]["objective"])
    assert tune.choose(rows)["trial"] == 2  # the best tracking within budget, not the better one over it
    assert [r["trial"] for r in tune.pareto_front(rows)] == [3, 2, 0]  # trial 4 is beaten by 2; 1 never finished
    assert tune.choose([rows[0], rows[1]]) is None
    # below the accuracy floor two objectives are equals: the one with less effort is chosen
    assert tune.choose(rows, floor=0.25)["trial"] == 3


def test_best_so_far_and_the_convergence_mark_follow_their_definitions():
    ok = {"status": "ok", "max_abs_u": 1.0}
    values = [0.5, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.3]  # the best improved by 25 % in the last quarter
    rows = [tune.trial_row(k, {"c1": 1.0}, {**ok, "max_abs_s1_final": v}, 10.0) for k, v in enumerate(values)]
    rows.insert(0, tune.trial_row(0, {"c1": 1.0}, {**ok, "max_abs_s1_final": 0.1, "max_abs_u": 50.0}, 10.0))
    curve = tune.best_so_far(rows)
    assert math.isnan(curve[0]) and curve[1:] == [0.5, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.3]
    improvement, converged = tune.convergence(curve, 0.05, floor=1e-6)
    assert improvement == pytest.approx(0.25) and not converged
    assert tune.convergence(curve, 0.3, floor=1e-6)[1]
    assert tune.convergence(curve, 0.05, floor=0.5)[1]  # the change was below what the integrator resolves
    assert tune.convergence([math.nan, math.nan], 0.05, 1e-6) == (None, False)


@pytest.mark.slow
def test_diverged_and_over_budget_trials_are_recorded_and_never_chosen(tmp_path):
    """A wide NN-DSC box where most gains diverge within a second, and a budget the paper's gains exceed."""
    wide = [f"controller.search.{k}.low=1.0" for k in ("c1", "c2", "c3", "c4")] + \
        [f"controller.search.{k}.high=50" for k in ("c1", "c2", "c3", "c4")] + \
        ["controller.search.tau3.low=0.005", "controller.search.tau4.low=0.005"]
    cfg = typed(*wide, "tune.trials=6", "tune.startup_trials=6", "tune.budget=12", "tune.seed=3", "tune.seeds=1")
    tuning = tune.run(cfg, tmp_path)
    frame = tuning.frame
    assert len(frame) == 6 and frame["trial"].tolist() == list(range(6))
    assert frame.loc[0, "controller.c1"] == 4.5 and frame.loc[0, "status"] == "ok"  # trial 0: the option's gains
    assert frame.loc[0, "max_abs_u"] > 12 and not frame.loc[0, "feasible"]  # 15.06 N m: over this budget
    lost = frame[frame["status"] != "ok"]
    assert len(lost) >= 1 and not lost["feasible"].any() and lost["objective"].isna().all()
    assert lost["message"].str.len().gt(0).all()  # the run's own account of why it stopped
    best = tuning.best
    assert best is None or (best["status"] == "ok" and best["max_abs_u"] <= 12
                            and best["objective"] == frame.loc[frame["feasible"], "objective"].min())


class Counting(tune.Evaluator):
    """An evaluator that remembers the gains it ran."""

    calls: list = []

    def __call__(self, gains):
        self.calls.append(gains)
        return super().__call__(gains)


@pytest.mark.slow
def test_a_search_asked_for_more_trials_resumes_with_the_missing_ones_only(tmp_path):
    cfg = typed("controller=eso", "tune.trials=3", "tune.startup_trials=2", "tune.budget=40", "tune.seeds=1")
    first = tune.run(cfg, tmp_path)
    more = typed("controller=eso", "tune.trials=5", "tune.startup_trials=2", "tune.budget=40", "tune.seeds=1")
    evaluator = Counting(more)
    second = tune.run(more, tmp_path, evaluator)
    assert len(evaluator.calls) == 2 and len(second.rows) == 5
    assert [r["controller.omega0"] for r in second.rows[:3]] == [r["controller.omega0"] for r in first.rows]
    other = typed("controller=eso", "tune.trials=3", "tune.startup_trials=2", "tune.budget=30")
    assert tune.study_name(other) != tune.study_name(cfg)  # another budget is another question


@pytest.mark.slow
def test_the_tuned_option_runs_as_an_ordinary_run_with_the_same_numbers(tmp_path):
    job = tmp_path / "job"
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=tune", "controller=eso", *SHORT,
                           "tune.trials=4", "tune.startup_trials=2", "tune.budget=25", "tune.seeds=2",
                           f"hydra.run.dir={job}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    trials = pd.read_parquet(job / "trials.parquet")
    assert len(trials) == 8 and (pd.read_csv(job / "trials.csv")["trial"] == trials["trial"]).all()
    assert sorted(set(trials["seed"])) == [0, 1]
    best = trials[trials["feasible"]].sort_values(["objective", "max_abs_u"]).iloc[0]
    option = job / "conf" / "controller" / "tuned_eso.yaml"
    saved = yaml.safe_load(option.read_text())
    assert saved["omega0"] == best["controller.omega0"] and saved["tuned_for"] == "paper"
    report = (job / "report.md").read_text()
    assert "## Search space" in report and "`controller.omega0`" in report and (job / "figures" / "tradeoff.png").exists()
    assert "## Searches" in report and "Spread of the best over the seeds" in report
    assert (job / "figures" / "convergence.png").exists() and "uses " in report
    assert "`optuna-dashboard sqlite:///study.db` in this folder" in report and (job / "study.db").is_file()
    cfg = config.to_typed(config.compose([f"hydra.searchpath=[file://{job}/conf]", "+experiment=tune", *SHORT,
                                          "controller=tuned_eso", "~tune"]))
    assert cfg.tune is None and cfg.controller.omegac == best["controller.omegac"]
    metrics = simulate.execute(cfg).metrics
    assert metrics["max_abs_s1_final"] == best["max_abs_s1_final"]
    assert metrics["max_abs_u"] == best["max_abs_u"] and metrics["control_energy"] == best["control_energy"]
    with pytest.raises(Exception) as err:  # tuned for the paper plant: refused on another one
        resolve(config.to_typed(config.compose([f"hydra.searchpath=[file://{job}/conf]", "controller=tuned_eso",
                                                "plant=quanser_rotflex"])))
    assert "tuned for plant 'paper'" in (one_line(err.value) or str(err.value))
