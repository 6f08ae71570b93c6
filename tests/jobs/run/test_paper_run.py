"""The paper run reproduces an independent implementation of spec §4."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from flexlab.jobs.run import simulate
from flexlab.report import figures as figs
from flexlab.runs import runfiles

# Independent implementation of the spec (LSODA, rtol 1e-9), t in [15, 20] s.
REFERENCE_MAX_ABS_S1 = 0.1076
REFERENCE_RMS_S1 = 0.0492


def test_tracking_metrics_match_independent_implementation(paper_outcome):
    m = paper_outcome.metrics
    assert m["status"] == "ok"
    assert m["final_window_s"] == 5.0
    assert m["max_abs_s1_final"] == pytest.approx(REFERENCE_MAX_ABS_S1, rel=0.02)
    assert m["rms_s1_final"] == pytest.approx(REFERENCE_RMS_S1, rel=0.02)
    assert m["max_abs_u"] == pytest.approx(15.1, rel=0.02)


def test_observer_errors_vanish_in_final_window(paper_outcome):
    for i in range(1, 5):
        assert paper_outcome.metrics[f"max_abs_e{i}_final"] < 1e-5


def test_metrics_agree_with_timeseries(paper_outcome):
    """The metrics are recomputable from the logged table (no second bookkeeping)."""
    frame = paper_outcome.result.frame()
    final = frame[frame.t >= 15.0 - 1e-12]
    assert np.max(np.abs(final.y - final.yr)) == pytest.approx(paper_outcome.metrics["max_abs_s1_final"], rel=1e-12)
    # s1 logged by the controller is the same tracking error
    np.testing.assert_allclose(frame.s1, frame.y - frame.yr, atol=1e-14)


def test_filters_start_on_their_inputs(paper_outcome):
    """z2(0) = alpha1(0), z3(0) = alpha2(0), z4(0) = alpha3(0) (spec §3, filter start)."""
    frame = paper_outcome.result.frame()
    first = frame.iloc[0]
    assert first.z2 == pytest.approx(first.alpha1, abs=1e-12)
    assert first.z3 == pytest.approx(first.alpha2, abs=1e-12)
    assert first.z4 == pytest.approx(first.alpha3, abs=1e-12)


@pytest.mark.slow
def test_run_folder_has_table_metrics_figures_report(paper_outcome, tmp_path):
    run = simulate.write(paper_outcome, tmp_path / "run", overrides=["+experiment=paper"])
    frame = pd.read_parquet(run.timeseries)
    required = ["t", "x1", "x2", "x3", "x4", "xhat1", "xhat2", "xhat3", "xhat4", "yr", "u",
                "s1", "s2", "s3", "s4", "z2", "z3", "z4", "W_hat_norm", "theta_hat_norm", "eps2_hat", "eps4_hat"]
    assert set(required) <= set(frame.columns)
    assert len(frame) == 2001 and frame.t.iloc[-1] == pytest.approx(20.0)
    metrics = runfiles.read_json(run.metrics)
    for key in ["status", "final_window_s", "max_abs_s1_final", "rms_s1_final", "max_abs_u", "max_abs_u_final",
                "max_abs_e1_final", "max_abs_e2_final", "max_abs_e3_final", "max_abs_e4_final"]:
        assert key in metrics
    pngs = sorted(p.name for p in run.figures.glob("*.png"))
    assert {"fig2_x1.png", "fig3_x2.png", "fig4_x3.png", "fig5_x4.png", "fig6_tracking.png",
            "fig7_tracking_error.png"} <= set(pngs)
    report = run.report.read_text()
    assert "0.1076" in report  # the measured value, in the metrics table
    assert "tau2: 0.01" in report and "K: 40.0" in report  # values, not just the experiment's name
    assert "simulation" in report  # timing
    for name in pngs:
        assert f"figures/{name}" in report
    assert (run.figures / "fig7_tracking_error.png").stat().st_size > 10_000
    assert not list(tmp_path.rglob("*.tmp")), "atomic writes leave no temporary files"


@pytest.mark.slow
def test_figures_are_written_whole_even_when_the_forked_half_fails(tmp_path, paper_outcome):
    """write_figures draws half the figures in a forked child; anything the child did not write is redone."""

    cfg, result = paper_outcome.cfg, paper_outcome.result
    parent = os.getpid()
    builders = figs.run_figures(result, paper_outcome.loop.layout, cfg.metrics.final_window_s, cfg.sim.T, cfg.claims.tracking_tol)

    def fails_in_the_child(build):
        def wrapped():
            if os.getpid() != parent:
                raise RuntimeError("child failure")
            return build()
        return wrapped

    broken = {name: fails_in_the_child(build) for name, build in builders.items()}
    names = figs.write_figures(broken, tmp_path, fork=True)
    assert names == list(builders) and len(names) == 7
    for name in names:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind
