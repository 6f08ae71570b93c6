"""A result folder counts only if its marker matches it: stale folders, concurrent resumes, a failed report.

Each kill happens at a named stage (flexlab.runs.testhook), never after a guessed delay.
"""

from __future__ import annotations

import pytest
import subprocess
import sys

import pandas as pd

from flexlab.jobs.rerender import main as report_main
from flexlab.runs import provenance, runfiles
from tests.support.processes import kill_group, start_paused, wait_paused
from tests.support.sweep import TINY, flexlab

pytestmark = pytest.mark.slow  # every test here runs flexlab in subprocesses or sweeps

ONE_AT_A_TIME = ["hydra.launcher.n_jobs=1"]  # jobs in order, in the sweep's own process


def test_a_different_grid_cut_short_is_stale_and_recomputed(tmp_path):
    """The fault tester's sequence: grid c1=4,5; then c1=20,21 into the same folder, killed once job 0's
    metrics are rewritten; the report must not count that as complete, and the first grid run again must
    recompute job 0 instead of reporting c1=20's numbers as c1=4's."""
    sweep = tmp_path / "sweep"
    grid_a = ["-m", *TINY, "controller.c1=4,5", f"hydra.sweep.dir={sweep}", *ONE_AT_A_TIME]
    flexlab(*grid_a, cwd=tmp_path)
    grid_b = ["-m", *TINY, "controller.c1=20,21", f"hydra.sweep.dir={sweep}", *ONE_AT_A_TIME]
    proc = start_paused(grid_b, tmp_path, "wrote:metrics.json", tmp_path / "paused")
    try:
        wait_paused(proc, tmp_path / "paused")
    finally:
        kill_group(proc)
    job0 = runfiles.RunFolder(sweep / "0")
    assert runfiles.read_json(job0.metrics)["max_abs_s1_final"] > 5  # c1=20's numbers in job 0's folder ...
    assert not job0.provenance.exists()  # ... and c1=4's completion marker is gone

    assert report_main([str(sweep)]) == 0
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV).set_index("job")
    assert list(table["status"]) == ["incomplete", "stale"]  # grid B's view: neither job is its result
    assert (table.loc[1, "controller.c1"]) == 21  # the job the sweep defines, not the folder's c1=5
    assert "max_abs_s1_final" not in table.columns  # no job shows numbers: none are this grid's
    assert "holds the result of another configuration" in table.loc[1, "message"]
    assert "2 jobs of the 2 the sweep defines: 1 incomplete, 1 stale." in (sweep / runfiles.REPORT).read_text()

    out = flexlab(*grid_a, cwd=tmp_path)
    assert out.stdout.count("already in") == 1  # job 1 (c1=5) is still grid A's result; job 0 is recomputed
    fresh = tmp_path / "fresh"
    flexlab(*TINY, "controller.c1=4", f"hydra.run.dir={fresh}", cwd=tmp_path)
    expected = runfiles.read_json(fresh / runfiles.METRICS)
    assert provenance.comparable(runfiles.read_json(job0.metrics)) == provenance.comparable(expected)
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV).set_index("job")
    assert list(table["status"]) == ["ok", "ok"] and list(table["controller.c1"]) == [4, 5]
    assert table.loc[0, "max_abs_s1_final"] == expected["max_abs_s1_final"] < 5


def test_a_second_resume_skips_the_job_another_process_is_writing(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["-m", *TINY, "controller.c1=4,5", f"hydra.sweep.dir={sweep}", *ONE_AT_A_TIME]
    first = start_paused(args, tmp_path, "wrote:metrics.json", tmp_path / "paused")
    try:
        holder = wait_paused(first, tmp_path / "paused")  # job 0 held, half written
        second = flexlab(*args, cwd=tmp_path)
        assert f"{sweep / '0'} is being written by another process (pid {holder}); skipped" in second.stderr
        assert second.stdout.count("flexlab: paper -> ") == 1 and f"-> {sweep / '1'}" in second.stdout  # job 1 only
        table = pd.read_csv(sweep / runfiles.SUMMARY_CSV).set_index("job")
        assert table.loc[0, "status"] == "incomplete"
        assert table.loc[0, "message"] == f"being written by another process (pid {holder})"
        assert table.loc[1, "status"] == "ok"
        job1 = runfiles.RunFolder(sweep / "1").provenance.read_bytes()
    finally:
        kill_group(first)
    third = flexlab(*args, cwd=tmp_path)  # job 0 is free again: it runs; job 1 is not redone
    assert third.stdout.count("already in") == 1 and f"-> {sweep / '0'}" in third.stdout
    assert runfiles.RunFolder(sweep / "1").provenance.read_bytes() == job1
    assert (pd.read_csv(sweep / runfiles.SUMMARY_CSV)["status"] == "ok").all()


def test_a_sweep_whose_report_fails_exits_nonzero_and_says_why(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / runfiles.SUMMARY_CSV).mkdir(parents=True)  # the report cannot be renamed into place
    cmd = [sys.executable, "-m", "flexlab", "-m", *TINY, "controller.c1=4", f"hydra.sweep.dir={sweep}"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert out.returncode == 1
    assert "flexlab: the sweep report failed (IsADirectoryError" in out.stderr
    assert f"Regenerate it with `python -m flexlab.rerender {sweep}`" in out.stderr
    assert runfiles.RunFolder(sweep / "0").complete_hash()  # the job's result is kept
