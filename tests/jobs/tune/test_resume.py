"""A tuning study killed mid-trial resumes exactly; a study.db that is not this config's is one line, exit 2."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys

import pandas as pd
import pytest

from tests.support import ROOT
from tests.support.processes import kill_group, start_paused, wait_paused

TUNE = ["+experiment=tune", "controller=eso", "sim.T=2", "metrics.final_window_s=1", "tune.trials=5",
        "tune.startup_trials=2", "tune.seeds=1", "tune.budget=40"]


def flexlab(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "flexlab", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_a_study_killed_mid_trial_resumes_to_the_same_trials_and_best(tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    done = flexlab(*TUNE, f"hydra.run.dir={whole}")
    assert done.returncode == 0, done.stderr
    announce = tmp_path / "paused"
    proc = start_paused([*TUNE, f"hydra.run.dir={killed}"], ROOT, "trial:3", announce)
    wait_paused(proc, announce)
    kill_group(proc)  # SIGKILL inside trial 3: Optuna's record of it stays RUNNING
    with sqlite3.connect(killed / "study.db") as db:
        assert db.execute("SELECT count(*) FROM trials WHERE state = 'RUNNING'").fetchone()[0] == 1
    done = flexlab(*TUNE, f"hydra.run.dir={killed}")
    assert done.returncode == 0, done.stderr
    a, b = pd.read_parquet(whole / "trials.parquet"), pd.read_parquet(killed / "trials.parquet")
    columns = ["trial", "controller.omega0", "controller.omegac", "objective", "max_abs_u", "feasible"]
    pd.testing.assert_frame_equal(a[columns], b[columns])
    assert (whole / "conf/controller/tuned_eso.yaml").read_text() == (killed / "conf/controller/tuned_eso.yaml").read_text()
    report = (killed / "report.md").read_text()
    assert "| 0 | " in report and "1 (1 trials re-run)" in report, report
    assert "0 (0 trials re-run)" in (whole / "report.md").read_text()


def _another_experiments_db(path):
    other = path.parent.parent / "other"
    done = flexlab(*TUNE, "tune.budget=30", "tune.trials=1", f"hydra.run.dir={other}")
    assert done.returncode == 0, done.stderr
    shutil.copyfile(other / "study.db", path)


@pytest.mark.slow
@pytest.mark.parametrize("damage, text", [
    ("random", "is not an SQLite database"),
    ("truncated", "is damaged"),
    ("folder", "is not a file"),
    ("foreign", "holds another experiment's study"),
])
def test_a_study_db_that_is_not_this_configs_is_one_line_exit_2(tmp_path, damage, text):
    job = tmp_path / "job"
    job.mkdir()
    db = job / "study.db"
    if damage == "random":
        db.write_bytes(bytes(range(256)) * 64)
    elif damage == "folder":
        db.mkdir()
    else:
        _another_experiments_db(db)
        if damage == "truncated":
            data = db.read_bytes()
            db.write_bytes(data[: len(data) // 2])
    done = flexlab(*TUNE, f"hydra.run.dir={job}")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0] and "study.db" in lines[0], done.stderr
    assert not (job / "trials.parquet").exists()
