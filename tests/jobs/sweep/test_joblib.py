"""A tiny multirun through the default joblib launcher, and the comparison report it leaves."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pandas as pd
import pytest

from flexlab import config
from flexlab.jobs.rerender import main as report_main
from flexlab.jobs.sweep import aggregate, plan as sweep_plan
from flexlab.jobs.sweep.report import ranked, write_sweep_report
from flexlab.runs import provenance, runfiles
from tests.support.sweep import TINY, flexlab

# c1=20 with tau3=0.01 diverges before t = 2 s (at 1.16 s; c1=4 does not); tau3=-1 is rejected by validation
# (here job by job: the up-front check of every job is switched off).
SWEEP = ["controller.c1=4,20", "controller.tau3=-1,0.01,3"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("joblib")
    out = flexlab("-m", *TINY, *SWEEP, f"hydra.sweep.dir={root / 'sweep'}",
                  "hydra.callbacks.sweep_report.validate_first=false", cwd=root)
    return root / "sweep", out


@pytest.mark.slow
def test_every_job_is_a_row_with_its_status(sweep):
    folder, out = sweep
    assert "Joblib.Parallel" in out.stdout + out.stderr
    table = pd.read_csv(folder / runfiles.SUMMARY_CSV)
    assert len(table) == 6 and sorted(table["job"]) == list(range(6))
    assert list(table.columns[:4]) == ["job", "controller.c1", "controller.tau3", "status"]
    status = {(r["controller.c1"], r["controller.tau3"]): r["status"] for _, r in table.iterrows()}
    assert status[(20, 0.01)] == "diverged"
    assert status[(4, 3.0)] == status[(20, 3.0)] == "ok"
    assert status[(4, -1.0)] == status[(20, -1.0)] == "invalid"
    invalid = table[table["status"] == "invalid"]
    assert invalid["message"].str.contains("controller.tau3 = -1 is invalid: must be a number > 0").all()
    parquet = pd.read_parquet(folder / runfiles.SUMMARY_PARQUET)
    assert list(parquet["status"]) == list(table["status"])


@pytest.mark.slow
def test_table_holds_each_jobs_own_metrics(sweep):
    folder, _ = sweep
    table = pd.read_parquet(folder / runfiles.SUMMARY_PARQUET).set_index("job")
    for num, run in runfiles.SweepFolder(folder).jobs().items():
        metrics = runfiles.read_json(run.metrics)
        for key, value in metrics.items():
            cell = table.loc[num, key]
            if value is None:
                assert pd.isna(cell), (num, key)
            else:
                assert cell == value, (num, key)


@pytest.mark.slow
def test_report_ranks_and_lists_failures(sweep):
    folder, _ = sweep
    text = (folder / runfiles.REPORT).read_text()
    assert "6 jobs of the 6 the sweep defines: 1 diverged, 2 invalid, 3 ok." in text
    ranking = text.split("## Ordered by `max_abs_s1_final`")[1].split("##")[0]
    rows = [line for line in ranking.splitlines() if line.startswith("| ") and "job" not in line]
    values = [float(r.split("|")[-3]) for r in rows]
    assert len(values) == 3 and values == sorted(values)  # the completed jobs, smallest first
    efforts = {int(r.split("|")[1]): float(r.split("|")[-2]) for r in rows}
    assert "at unequal effort" in ranking and "best first" not in ranking and len(set(efforts.values())) == 3
    table = aggregate.sweep_table(folder)
    smallest, largest = ranked(table, "max_abs_s1_final"), ranked(table, "max_abs_s1_final", maximize=True)
    assert list(largest["job"]) == list(smallest["job"])[::-1] and (smallest["status"] == "ok").all()
    assert "## Jobs without a complete, bounded run" in text
    for name in ("metrics_vs_controller_c1.png", "metrics_vs_controller_tau3.png", "heatmap_max_abs_s1_final.png"):
        assert (folder / runfiles.FIGURES / name).stat().st_size > 1000
        assert f"({runfiles.FIGURES}/{name})" in text


@pytest.mark.slow
def test_a_report_within_a_budget_ranks_only_the_jobs_within_it(sweep, tmp_path):
    folder, _ = sweep
    copy = tmp_path / "budget"
    shutil.copytree(folder, copy)
    table = aggregate.sweep_table(copy)
    done = table.frame[table.frame["status"] == "ok"].sort_values("max_abs_u")
    budget = float(done["max_abs_u"].iloc[1])  # the two lowest efforts within it, the third beyond
    write_sweep_report(copy, budget=budget)
    text = (copy / runfiles.REPORT).read_text()
    ranking = text.split("## Ranking at equal effort")[1].split("Not ranked")[0]
    ranked_jobs = {int(line.split("|")[1]) for line in ranking.splitlines() if line.startswith("| ") and "job" not in line}
    outside = int(done["job"].iloc[2])
    assert ranked_jobs == set(done["job"].iloc[:2]) == set(ranked(table, "max_abs_s1_final", budget=budget)["job"])
    assert f"| {outside} |" in text.split("Not ranked")[1].split("\n## ")[0] and "× budget)" in text
    floors = pd.read_csv(copy / runfiles.SUMMARY_CSV).set_index("job")["floor:max_abs_s1_final"]
    assert floors[outside] > 0 and pd.isna(floors[0])  # from each job's tolerances; an invalid job has none


@pytest.mark.slow
def test_provenance_of_a_job(sweep):
    folder, _ = sweep
    jobs = runfiles.SweepFolder(folder).jobs()
    record = runfiles.read_json(jobs[5].provenance)  # c1=20, tau3=3
    overrides = runfiles.read_yaml(jobs[5].hydra_overrides)
    cfg = config.to_typed(config.compose(overrides))
    assert record["config_hash"] == provenance.config_hash(cfg) == jobs[5].complete_hash()
    assert record["complete"] is True and record["status"] == "ok" and record["wall_time_s"] > 0
    assert record["packages"]["casadi"] and record["packages"]["python"]
    assert set(record["git"]) == {"commit", "dirty", "changed", "untracked"} and record["plugins"] == []
    invalid = runfiles.read_json(jobs[0].provenance)
    assert invalid["complete"] is False and jobs[0].complete_hash() is None


@pytest.mark.slow
def test_report_on_demand_counts_killed_and_missing_jobs(sweep, tmp_path):
    folder, _ = sweep
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "4" / runfiles.PROVENANCE).unlink()  # killed before it finished
    shutil.rmtree(copy / "5")  # never started
    assert report_main([str(copy)]) == 0
    table = pd.read_csv(copy / runfiles.SUMMARY_CSV).set_index("job")
    assert len(table) == 6
    assert table.loc[4, "status"] == "incomplete" and pd.isna(table.loc[4, "max_abs_s1_final"])
    assert table.loc[5, "status"] == "missing"
    assert (table.loc[5, "controller.c1"], table.loc[5, "controller.tau3"]) == (20, 3.0)


@pytest.mark.slow
def test_a_copied_sweep_rerendered_in_a_fresh_process_keeps_its_jobs(sweep, tmp_path):
    # A new process has registered no kind yet: the plan that tells stale jobs must register them itself.
    folder, _ = sweep
    copy = tmp_path / "moved"
    shutil.copytree(folder, copy)
    before = pd.read_csv(folder / runfiles.SUMMARY_CSV).set_index("job")["status"]
    out = subprocess.run([sys.executable, "-m", "flexlab.rerender", str(copy)], capture_output=True, text=True,
                         timeout=180, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    after = pd.read_csv(copy / runfiles.SUMMARY_CSV).set_index("job")["status"]
    assert "stale" not in set(after) and after.to_dict() == before.to_dict() and (after == "ok").sum() >= 2


@pytest.mark.slow
def test_claim_verdicts_are_columns_and_counted(sweep, tmp_path):
    folder, _ = sweep
    copy = tmp_path / "claims"
    shutil.copytree(folder, copy)
    jobs = runfiles.SweepFolder(copy).jobs()
    # Every simulated job wrote its own claims.json; invalid jobs (0 and 3) wrote none.
    own = {n: {c["id"]: c["verdict"] for c in runfiles.read_json(run.claims)}
           for n, run in jobs.items() if run.claims.exists()}
    assert sorted(own) == [1, 2, 4, 5]
    # Both accepted shapes of the file: a list, and {"claims": [...]}.
    runfiles.write_json(jobs[2].claims, [{"id": "P4", "verdict": "fails"}])
    runfiles.write_json(jobs[5].claims, {"claims": [{"id": "P4", "verdict": "holds"}]})
    write_sweep_report(copy)
    table = pd.read_csv(copy / runfiles.SUMMARY_CSV).set_index("job")
    assert table.loc[2, "claim:P4"] == "fails" and table.loc[5, "claim:P4"] == "holds"
    assert table.loc[1, "claim:P4"] == own[1]["P4"] and table.loc[4, "claim:P4"] == own[4]["P4"]
    assert pd.isna(table.loc[0, "claim:P4"]) and pd.isna(table.loc[3, "claim:P4"])
    p4 = [own[1]["P4"], "fails", own[4]["P4"], "holds"]
    counts = [p4.count(v) for v in ("holds", "fails", "inconclusive")]
    assert f"| P4 | {counts[0]} | {counts[1]} | {counts[2]} | 0 | 2 |" in (copy / runfiles.REPORT).read_text()


@pytest.mark.slow
def test_planned_jobs_follow_hydras_order(sweep):
    folder, _ = sweep
    plan = sweep_plan.planned_overrides(folder / runfiles.MULTIRUN)
    assert len(plan) == 6
    for num, run in runfiles.SweepFolder(folder).jobs().items():
        assert plan[num] == runfiles.read_yaml(run.hydra_overrides)


def test_report_of_a_folder_that_is_no_sweep(tmp_path, capsys):
    assert report_main([str(tmp_path / "nothing")]) == 2
    assert f"no such folder: {tmp_path / 'nothing'}" in capsys.readouterr().err


@pytest.mark.slow
def test_an_invalid_value_anywhere_stops_the_sweep_before_any_job(tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "flexlab", "-m", *TINY, *SWEEP, f"hydra.sweep.dir={sweep}"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "invalid configuration in 2 job(s) of the sweep; no job was started" in out.stderr
    assert "job 0 (" in out.stderr and "controller.tau3 = -1 is invalid: must be a number > 0" in out.stderr
    assert not sweep.exists()


@pytest.mark.slow
def test_every_job_prints_the_sweeps_progress(sweep):
    _, out = sweep
    lines = [line for line in out.stdout.splitlines() if line.startswith("flexlab: sweep progress: ")]
    done = [int(line.split(": ")[2].split("/")[0]) for line in lines]
    assert len(lines) == 6 and all(line.split("/")[1].startswith("6 done (") for line in lines)
    assert max(done) == 6 and min(done) >= 1  # the last job to end sees every job folder finished
