"""Divergence and solver failure are results with their own status, not crashes."""

from __future__ import annotations

import dataclasses
import types

import casadi as ca
import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from flexlab.config.validate import ConfigError, validate
from flexlab.jobs.run import simulate as pipeline
from flexlab.registry import INTEGRATORS
from flexlab.runs import runfiles
from flexlab.runs.runfiles import RunFolder
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.divergence import StateBounds, crossing, first_divergence, group_label, nearest_bound, state_bounds
from flexlab.sim.integrate import Simulator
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
    """scipy's LSODA with a terminal event on the first state reaching its bound crosses in the same output step."""
    cfg = paper_config(*ALL_TAU_FAST)
    outcome = pipeline.execute(cfg)
    ode, bounds = outcome.loop.ode, state_bounds(outcome.loop, cfg.sim).values
    crossed = lambda t, X: np.max(np.abs(X) - bounds)  # noqa: E731
    crossed.terminal = True
    sol = solve_ivp(lambda t, X: np.asarray(ode(t, X, outcome.loop.p0)).ravel(), (0, 2), outcome.loop.x0,
                    method="LSODA", rtol=1e-10, atol=1e-12, events=crossed)
    assert sol.status == 1, "LSODA must see the bound crossed"
    t_cross = sol.t_events[0][0]
    assert outcome.metrics["status"] == "diverged"
    assert t_cross <= outcome.metrics["t_stop"] < t_cross + cfg.sim.dt + 1e-9
    first = int(np.argmax(np.abs(sol.y[:, -1]) - bounds))  # the state LSODA saw reach its bound first
    assert outcome.metrics["crossing_signal"] == outcome.loop.state_names[first]


def test_state_bound_decides_divergence():
    """One bound for every group (sim.divergence_bound, as before the groups) below the paper run's own
    states makes the same run `diverged`, at a time, and names the state that crossed it."""
    outcome = pipeline.execute(paper_config("sim.divergence_bound=2.0"))
    metrics, states = outcome.metrics, outcome.result.states
    assert metrics["status"] == "diverged"
    assert np.abs(states[:-1]).max() <= 2.0 < np.abs(states[-1]).max()
    assert outcome.result.t[-1] == metrics["t_stop"] == metrics["crossing_t"]
    k = outcome.result.state_names.index(metrics["crossing_signal"])
    assert metrics["crossing_value"] == states[-1][k] and abs(states[-1][k]) > 2.0 == metrics["crossing_bound"]
    group = outcome.loop.layout.states[k].group
    assert metrics["crossing_group"] == group
    assert metrics["message"] == (f"{group_label(group)} {metrics['crossing_signal']} exceeded 2 at t = "
                                  f"{metrics['t_stop']:.4g} s ({metrics['crossing_signal']} = {states[-1][k]:.4g}; "
                                  "sim.divergence_bound)")


def test_the_crossing_named_is_a_plant_state_first_then_the_furthest_beyond():
    bounds = StateBounds(np.array([10.0, 10.0, 1e3, 1e3]), ("x1", "x2", "zhat4", "zhat5"),
                         ("states", "states", "estimates", "lumped"), "sim.divergence_bounds")
    furthest = crossing(np.array([1.0, 2.0, 5e3, 2e3]), 0.5, bounds)
    assert (furthest.group, furthest.signal, furthest.value, furthest.t) == ("estimates", "zhat4", 5e3, 0.5)
    assert not furthest.plant and furthest.key == "sim.divergence_bounds.estimates"
    assert furthest.message() == ("estimate zhat4 exceeded 1e3 at t = 0.5 s (zhat4 = 5000; "
                                  "sim.divergence_bounds.estimates)")
    plant = crossing(np.array([1.0, 11.0, 1e5, 2e3]), 0.5, bounds)  # the plant left its bound: its fate
    assert plant.plant and plant.signal == "x2"
    non_finite = crossing(np.array([1.0, 2.0, np.nan, 2e3]), 0.5, bounds)
    assert non_finite.signal == "zhat4" and "non-finite" in non_finite.message()
    assert first_divergence(np.array([[1.0, 2.0, 999.0, 0.0], [1.0, 2.0, 1001.0, 0.0], [np.nan] * 4]),
                            bounds.values) == (1, 2)
    assert first_divergence(np.array([[1.0, 2.0, 999.0, 0.0], [np.nan] * 4]), bounds.values) == (1, 1)
    assert nearest_bound(np.array([1.0, 9.0, 5e2, 0.0]), bounds).startswith("nearest its bound there: plant state x2")


def two_rates(bound_b: float):
    """a' = 0.997 (a plant state, bound 10: crosses at t = 10.03), b' = 210 (a lumped term, bound ``bound_b``);
    neither crossing on a sample, so no rounding decides the sample."""
    t, X, p = ca.SX.sym("t"), ca.SX.sym("X", 2), ca.SX.sym("p", 0)
    system = types.SimpleNamespace(t=t, X=X, p=p, rhs=ca.vertcat(0.997, 210) + 0 * X,
                                   signals=ca.Function("s", [t, X, p], [X]),
                                   state_names=["a", "b"], state_groups=("states", "lumped"))
    cfg = paper_config("sim.T=20", "sim.divergence_bounds.states=10", f"sim.divergence_bounds.lumped={bound_b}")
    return system, cfg.sim


@pytest.mark.parametrize("name", ["cvodes", "idas", "dopri5", "adams", "bdf", "rk4"])
def test_each_state_is_held_to_its_own_bound_by_every_integrator(name):
    """The bound is per state in every route (the C drivers get one bound per state): b, bounded at 1e3,
    stops the run at t = 4.76; at 1e5 it never crosses, and a stops it at t = 10.03."""
    grid = np.arange(2001) * 0.01
    for bound_b, (signal, t_cross) in {1e3: ("b", 1e3 / 210), 1e5: ("a", 10 / 0.997)}.items():
        system, sim_cfg = two_rates(bound_b)
        run = INTEGRATORS[name]().build(system, sim_cfg, grid).run(np.zeros(0), np.zeros(2))
        assert run.status.value == "diverged" and run.crossing.signal == signal
        assert t_cross < run.t_stop <= t_cross + 0.01 + 1e-9 and run.t_stop == run.crossing.t


TUNED_ESO = ["controller=eso", "controller.omega0=293.873", "controller.omegac=5.21612", "sim.T=1",
             "metrics.final_window_s=0.5"]


def tuned_eso(*overrides: str):
    """The ESO tuned to the 15.5 N m budget (reports/scenarios) on a 1-s horizon."""
    return paper_config(*TUNED_ESO, *overrides)


def route_results(cfg) -> dict[str, object]:
    """One run of cfg by every route: Simulator with each integrator, the rk4 engine and a cvodes batch."""
    loop = build_closed_loop(cfg)
    results = {name: Simulator(loop, dataclasses.replace(cfg.sim, integrator=name)).run()
               for name in ("cvodes", "idas", "dopri5", "adams", "bdf")}
    results["rk4"] = next(Batch(loop, cfg, engine="rk4", workers=1, block=1).results(np.atleast_2d(loop.p0)))
    results["batch"] = next(Batch(loop, cfg, engine="bdf", workers=1, block=2).results(np.atleast_2d(loop.p0)))
    return results


@pytest.mark.slow
def test_an_estimate_beyond_its_bound_while_the_plant_tracks_is_named_by_every_route():
    """The tuned ESO under sensor noise: its lumped estimate passes 1e4 within 0.01 s while the plant's
    states stay near their reference.  With the lumped bound at 1e4 every route stops there and names it;
    with the defaults it is not stopped (the plant never leaves its bound over the horizon)."""
    stopped = route_results(tuned_eso("scenario=noise", "sim.divergence_bounds.lumped=1e4"))
    for name, result in stopped.items():
        assert result.status.value == "diverged", name
        assert (result.crossing.group, result.crossing.signal, result.t_stop) == ("lumped", "zhat5", 0.01), name
        assert result.message.startswith("lumped-term estimate zhat5 exceeded 1e4 at t = 0.01 s"), name
        assert np.abs(result.states[:, :4]).max() < 1e4  # the plant's states: nowhere near their bound
    free = pipeline.execute(tuned_eso("scenario=noise"))
    assert free.metrics["status"] == "ok" and "crossing_group" not in free.metrics
    assert np.abs(free.result.states[:, 4:]).max() > 1e4  # the estimates went past the old common bound


@pytest.mark.slow
def test_a_plant_beyond_its_bound_is_named_by_every_route():
    """The paper loop with all filters fast runs away: every route names the plant state at the same time."""
    results = route_results(paper_config(*ALL_TAU_FAST))
    crossings = {name: (r.crossing.group, r.crossing.signal, r.t_stop) for name, r in results.items()}
    assert set(crossings.values()) == {("states", "x4", crossings["cvodes"][2])}, crossings


def test_the_sampled_route_names_the_group_too():
    """A digital ESO at 200 Hz: the plant itself runs away (named as such with the default bounds); at 1 kHz
    the plant tracks and a lumped bound of 1e4 stops the run on the lumped estimate."""
    plant = pipeline.execute(tuned_eso("scenario=sampled_200hz"))
    assert plant.metrics["status"] == "diverged" and plant.metrics["crossing_group"] == "states"
    assert plant.metrics["message"].startswith("plant state ")
    estimate = pipeline.execute(tuned_eso("scenario=sampled_1khz", "sim.divergence_bounds.lumped=1e4"))
    assert estimate.metrics["crossing_group"] == "lumped" and estimate.metrics["crossing_signal"] == "zhat5"
    assert np.abs(estimate.result.states[:, :4]).max() < 1e4  # the plant's states: within theirs


def test_bounds_per_group_are_overridden_and_checked():
    filters = pipeline.execute(paper_config("sim.divergence_bounds.filters=0.5"))
    assert filters.metrics["crossing_group"] == "filters" and filters.metrics["crossing_bound"] == 0.5
    assert "sim.divergence_bounds.filters" in filters.metrics["message"]
    with pytest.raises(ConfigError, match=r"sim.divergence_bounds.input = .*the input is not a state"):
        build_closed_loop(paper_config("+sim.divergence_bounds.input=10"))
    with pytest.raises(ConfigError, match=r"sim.divergence_bounds.flters = .*not a group of states"):
        build_closed_loop(paper_config("+sim.divergence_bounds.flters=10"))
    with pytest.raises(ConfigError, match=r"sim.divergence_bound = .*must be null when sim.divergence_bounds is set"):
        validate(paper_config("sim.divergence_bound=1e6", "sim.divergence_bounds.lumped=1e8"))
    with pytest.raises(ConfigError, match=r"sim.divergence_bounds = .*bounds > 0"):
        validate(paper_config("sim.divergence_bounds.states=-1"))


def test_solver_failure_is_failed_with_message():
    outcome = pipeline.execute(paper_config("sim.max_num_steps=3"))
    assert outcome.metrics["status"] == "failed"
    assert "CV_TOO_MUCH_WORK" in outcome.metrics["message"]
    assert outcome.metrics["t_stop"] is not None and outcome.metrics["t_stop"] < 20
