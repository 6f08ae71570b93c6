"""A sweep says how far it is after each job: k/N done, counted from the sweep folder, with the time left."""

from __future__ import annotations

import os

from flexlab.jobs.sweep.plan import BASIC_SWEEPER
from flexlab.jobs.sweep.progress import duration, progress_line
from flexlab.runs import runfiles


def make_sweep(root, finished_before: int, finished_now: int, started: int, start: float) -> None:
    """A 4-job sweep (multirun.yaml written at ``start``): some jobs finished by an earlier run of it,
    some by this one, some only started."""
    root.mkdir()
    (root / runfiles.MULTIRUN).write_text(
        f"hydra:\n  sweeper:\n    _target_: {BASIC_SWEEPER}\n    params: null\n"
        "  overrides:\n    task:\n    - controller.c1=1,2,3,4\n")
    os.utime(root / runfiles.MULTIRUN, (start, start))
    for num in range(finished_before + finished_now + started):
        job = runfiles.RunFolder(root / str(num))
        job.root.mkdir()
        if num < finished_before + finished_now:
            runfiles.write_json(job.provenance, {"complete": True})
            stamp = start - 100 if num < finished_before else start + 5
            os.utime(job.provenance, (stamp, stamp))


def test_progress_counts_finished_job_folders_and_estimates_from_this_runs_jobs(tmp_path):
    make_sweep(tmp_path / "s", finished_before=1, finished_now=2, started=1, start=1000.0)
    # 3 of 4 have provenance.json; 2 of them since the sweep (re)started 10 s ago: 5 s per job, 1 job left.
    assert progress_line(tmp_path / "s", now=1010.0) == \
        "flexlab: sweep progress: 3/4 done (2 this run in 10 s; about 5 s left)"


def test_progress_without_any_job_done_this_run_gives_no_estimate(tmp_path):
    make_sweep(tmp_path / "s", finished_before=2, finished_now=0, started=0, start=1000.0)
    assert progress_line(tmp_path / "s", now=1003.0) == "flexlab: sweep progress: 2/4 done (0 this run in 3 s)"


def test_durations_read_as_a_person_says_them():
    assert [duration(s) for s in (4.4, 65, 3599, 7800)] == ["4 s", "1 min 05 s", "59 min 59 s", "2 h 10 min"]
