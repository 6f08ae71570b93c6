"""Faults: a job that raises is recorded and the sweep goes on; resume after SIGKILL; bit-identical reruns."""

from __future__ import annotations

import pytest
import json
import sys
import time
from collections import Counter
from datetime import datetime, timezone

import pandas as pd

from flexlab import config
from flexlab.jobs.run import simulate
from flexlab.runs import provenance, runfiles
from tests.support import ROOT
from tests.support.processes import kill_group, start_paused, wait_paused
from tests.support.sweep import TINY, flexlab


@pytest.mark.slow
def test_a_job_that_raises_is_a_row_and_the_sweep_goes_on(tmp_path, monkeypatch):
    """In-process (basic launcher) so the failure can be injected into one job."""
    import flexlab.__main__ as entry

    real = simulate.execute

    def execute(cfg, **options):
        if cfg.controller.c1 == 5.0:
            raise RuntimeError("injected failure")
        return real(cfg, **options)

    monkeypatch.setattr(simulate, "execute", execute)  # the module the simulation kind calls
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["flexlab", "-m", *TINY, "controller.c1=4,5,6", "hydra/launcher=basic",
                                      f"hydra.sweep.dir={tmp_path / 'sweep'}", f"--config-path={ROOT / 'conf'}"])
    entry.main()
    table = pd.read_csv(tmp_path / "sweep" / runfiles.SUMMARY_CSV).set_index("job")
    assert list(table["status"]) == ["ok", "error", "ok"]
    assert table.loc[1, "message"].startswith("RuntimeError: injected failure")
    assert runfiles.RunFolder(tmp_path / "sweep" / "1").complete_hash() is None  # retried on resume


def _complete(folder):
    return {n: r for n, r in runfiles.SweepFolder(folder).jobs().items() if r.complete_hash()}


@pytest.mark.slow
def test_sigkill_then_resume(tmp_path):
    """Killed (the sweep and its workers) once exactly two jobs are complete; the resume runs each of the
    other four exactly once and leaves the two untouched."""
    sweep = tmp_path / "sweep"
    args = [*TINY, "run.figures=true", "controller.c1=3,4,5", "controller.c4=8,9"]  # 6 jobs
    cmd = ["-m", *args, f"hydra.sweep.dir={sweep}", "hydra.launcher.n_jobs=2"]
    # Each of the two workers stops right after its first job's completion marker: exactly 2 complete.
    proc = start_paused(cmd, tmp_path, f"wrote:{runfiles.PROVENANCE}", tmp_path / "paused")
    try:
        wait_paused(proc, tmp_path / "paused")
        deadline = time.monotonic() + 120
        while len(_complete(sweep)) < 2:
            assert time.monotonic() < deadline, "the second worker never finished its first job"
            time.sleep(0.05)
    finally:
        kill_group(proc)  # the sweep and its joblib workers
    done_before = _complete(sweep)
    assert len(done_before) == 2
    assert not (sweep / runfiles.SUMMARY_CSV).exists()  # killed before its report
    snapshot = {n: r.provenance.read_bytes() for n, r in done_before.items()}

    resumed_at = datetime.now(timezone.utc)
    out = flexlab(*cmd, cwd=tmp_path)
    assert out.stdout.count("already in") == 2
    ran = Counter(line.rsplit("/", 1)[1] for line in out.stdout.splitlines() if line.startswith("flexlab: paper -> "))
    assert ran == {str(n): 1 for n in range(6) if n not in done_before}  # every other job exactly once
    jobs = runfiles.SweepFolder(sweep).jobs()
    assert sorted(jobs) == list(range(6))
    for num, run in jobs.items():
        cfg = config.to_typed(config.compose(runfiles.read_yaml(run.hydra_overrides)))
        assert run.complete_hash() == provenance.config_hash(cfg), num
        finished = datetime.fromisoformat(runfiles.read_json(run.provenance)["finished_at"])
        assert (finished < resumed_at) == (num in done_before), num  # the resume's jobs finished after it began
    for num, data in snapshot.items():  # finished jobs were not recomputed
        assert jobs[num].provenance.read_bytes() == data
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV)
    assert len(table) == 6 and (table["status"] == "ok").all()
    assert "6 jobs of the 6 the sweep defines: 6 ok." in (sweep / runfiles.REPORT).read_text()


@pytest.mark.slow
def test_rerun_gives_bit_identical_metrics(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    for folder in (first, second):
        flexlab(*TINY, f"hydra.run.dir={folder}", "run.publish_dir=null", cwd=tmp_path)
    m1, m2 = (runfiles.read_json(f / runfiles.METRICS) for f in (first, second))
    assert provenance.comparable(m1) == provenance.comparable(m2)
    assert (json.dumps(provenance.comparable(m1), sort_keys=True)
            == json.dumps(provenance.comparable(m2), sort_keys=True))
    assert m1["status"] == "ok" and set(m1) - set(provenance.comparable(m1)) == {"sim_wall_time_s"}
    p1, p2 = (runfiles.read_json(f / runfiles.PROVENANCE) for f in (first, second))
    assert p1["config_hash"] == p2["config_hash"]
    assert pd.read_parquet(first / runfiles.TIMESERIES).equals(pd.read_parquet(second / runfiles.TIMESERIES))


def test_config_hash_ignores_run_section_only():
    base = config.to_typed(config.compose(["+experiment=paper"]))
    renamed = config.to_typed(config.compose(["+experiment=paper", "run.name=other", "run.figures=false",
                                              "run.publish_dir=null"]))
    changed = config.to_typed(config.compose(["+experiment=paper", "controller.tau4=2.0000001"]))
    assert provenance.config_hash(base) == provenance.config_hash(renamed)
    assert provenance.config_hash(base) != provenance.config_hash(changed)
