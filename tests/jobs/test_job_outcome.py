"""``flexlab.run`` runs whatever job the config asks for: a comparison and a Monte Carlo study, as the
command line would, into a folder it then reads back."""

from __future__ import annotations

import pandas as pd
import pytest

import flexlab
from flexlab.runs import runfiles
from tests.support.results import SMALL_COMPARISON

pytestmark = pytest.mark.slow  # whole jobs: seconds each


def test_a_comparison_config_runs_the_comparison_and_reads_its_variants(tmp_path):
    job = flexlab.run(SMALL_COMPARISON, folder=tmp_path / "cmp")
    assert isinstance(job, flexlab.JobOutcome) and job.kind == "compare" and job.status == "ok"
    record = runfiles.read_json(runfiles.RunFolder(tmp_path / "cmp").provenance)
    assert record["complete"] is True and record["overrides"] == SMALL_COMPARISON
    summary = runfiles.read_json(tmp_path / "cmp" / runfiles.COMPARISON)
    assert list(job.runs) == list(summary["metrics"])
    assert job.runs["eso"].metrics["max_abs_s1_final"] == summary["metrics"]["eso"]["max_abs_s1_final"]
    assert [c["id"] for c in job.claims] == [c["id"] for c in summary["claims"]]
    assert job.report.startswith("# flexlab comparison: baselines")
    assert "| P8 |" in job._repr_markdown_() and len(repr(job)) < 400


def test_a_monte_carlo_config_runs_the_study_and_gives_its_table(tmp_path):
    job = flexlab.run(["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1", "montecarlo.samples=3",
                       "montecarlo.radii=[0.01]", "montecarlo.workers=1"], folder=tmp_path / "mc")
    assert job.kind == "montecarlo"
    samples = job.samples
    assert len(samples) == 3
    pd.testing.assert_frame_equal(samples, pd.read_parquet(tmp_path / "mc" / runfiles.SAMPLES))
    assert runfiles.RunFolder(tmp_path / "mc").complete_hash() is not None
