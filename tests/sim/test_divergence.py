"""Divergence and solver failure are results with their own status, not crashes."""

from __future__ import annotations

import pytest
import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from flexlab.jobs.run import simulate as pipeline
from flexlab.runs import runfiles
from flexlab.runs.runfiles import RunFolder

from tests.support.cli import run_flexlab
from tests.support.configs import paper_config

ALL_TAU_FAST = ("controller.tau2=0.01", "controller.tau3=0.01", "controller.tau4=0.01")


@pytest.mark.slow
def test_all_fast_filters_diverge_and_everything_is_still_written(tmp_path):
    proc = run_flexlab("+experiment=paper", *ALL_TAU_FAST, "run.publish_dir=null", run_dir=tmp_path)
    assert proc.returncode == 0, proc.stderr
    run = RunFolder(tmp_path)
    metrics = runfiles.read_json(run.metrics)
    assert metrics["status"] == "diverged"
    assert 0 < metrics["t_stop"] < 1.0  # the spec: within about half a second
    frame = pd.read_parquet(run.timeseries)
    assert 0 < len(frame) < 100 and frame.t.iloc[-1] <= metrics["t_stop"] + 1e-9
    assert np.isfinite(frame.drop(columns="t").to_numpy()).all()  # data kept up to that point
    assert metrics["max_abs_s1_final"] is None  # the final window was never reached
    report = run.report.read_text()
    assert "**diverged**" in report and "fig7_tracking_error.png" in report
    assert (run.figures / "fig6_tracking.png").exists()


@pytest.mark.slow
def test_divergence_time_matches_an_independent_integrator():
    """scipy's LSODA with a terminal event on |X| = bound crosses in the same output step."""
    cfg = paper_config(*ALL_TAU_FAST)
    outcome = pipeline.execute(cfg)
    ode = outcome.loop.ode
    crossed = lambda t, X: np.max(np.abs(X)) - cfg.sim.divergence_bound  # noqa: E731
    crossed.terminal = True
    sol = solve_ivp(lambda t, X: np.asarray(ode(t, X, outcome.loop.p0)).ravel(), (0, 2), outcome.loop.x0,
                    method="LSODA", rtol=1e-10, atol=1e-12, events=crossed)
    assert sol.status == 1, "LSODA must see the bound crossed"
    t_cross = sol.t_events[0][0]
    assert outcome.metrics["status"] == "diverged"
    assert t_cross <= outcome.metrics["t_stop"] < t_cross + cfg.sim.dt + 1e-9


def test_state_bound_decides_divergence():
    """A bound below the paper run's own states makes the same run `diverged`, at a time."""
    outcome = pipeline.execute(paper_config("sim.divergence_bound=2.0"))
    assert outcome.metrics["status"] == "diverged"
    states = outcome.result.states
    assert np.abs(states[:-1]).max() <= 2.0 < np.abs(states[-1]).max()
    assert outcome.result.t[-1] == outcome.metrics["t_stop"]
    # The message names the state it stopped on: the largest of the last sample, with its value.
    k = int(np.argmax(np.abs(states[-1])))
    name = outcome.result.state_names[k]
    assert outcome.metrics["message"].endswith(f"; largest state there: {name} = {states[-1][k]:.4g}")


def test_a_non_finite_state_is_named():
    from flexlab.sim.integrator import largest_state

    assert largest_state(np.array([1.0, np.nan, -np.inf]), ["a", "b", "c"]) == "non-finite: b, c"
    assert largest_state(np.array([1.0, -3.0, 2.0]), ["a", "b", "c"]) == "largest state there: b = -3"


def test_solver_failure_is_failed_with_message():
    outcome = pipeline.execute(paper_config("sim.max_num_steps=3"))
    assert outcome.metrics["status"] == "failed"
    assert "CV_TOO_MUCH_WORK" in outcome.metrics["message"]
    assert outcome.metrics["t_stop"] is not None and outcome.metrics["t_stop"] < 20
