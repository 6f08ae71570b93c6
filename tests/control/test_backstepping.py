"""Backstepping baseline (spec §5): figures, exactness of the symbolic α_i', feedback source."""

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.config.validate import ConfigError
from flexlab.sim import build_closed_loop


def run(*overrides):
    return pipeline.execute(config.to_typed(config.compose(["controller=backstepping", *overrides])))


@pytest.fixture(scope="module")
def state_feedback():
    return run()


def test_matches_spec_figures(state_feedback):
    m = state_feedback.metrics
    assert m["status"] == "ok"
    # spec: final-window max |s1| ≈ 4e-10 (a solver floor, see below): pinned to 1e-6 absolute
    assert m["max_abs_s1_final"] < 1e-6
    assert m["max_abs_u"] == pytest.approx(326, rel=0.05)


def test_error_dynamics_are_the_designed_linear_system(state_feedback):
    """On the exact model z' = M z with M = -k I + skew(1, b, 1): integrate it by expm, independently.

    This pins every symbolic α_i' (an error in any derivative breaks the match), and shows
    the exact final-window |s1| is ~1e-25: the simulated ~1e-9 is the integrator's floor.
    """
    r = state_feedback.result
    z = np.column_stack([r.signals[f"z{i}"] for i in range(1, 5)])
    k, b = 4.0, 40.0
    M = np.array([[-k, 1, 0, 0], [-1, -k, b, 0], [0, -b, -k, 1], [0, 0, -1, -k]])
    for t in (0.25, 0.5, 1.0, 2.0, 3.0):
        i = int(round(t / 0.01))
        np.testing.assert_allclose(z[i], scipy.linalg.expm(M * t) @ z[0], atol=1e-8)
    exact_final = max(abs((scipy.linalg.expm(M * t) @ z[0])[0]) for t in np.arange(15, 20.001, 0.05))
    assert exact_final < 1e-20


def test_tighter_tolerance_lowers_the_floor():
    loose = run().metrics["max_abs_s1_final"]
    tight = run("sim.rtol=1e-11", "sim.atol=1e-13").metrics["max_abs_s1_final"]
    assert tight < loose / 10


def test_feedback_source():
    """State feedback: u is a function of x and the loop has no observer; observer feedback: of x̂ alone."""
    def states(loop, prefix):
        return ca.vertcat(*(loop.X[i] for i, n in enumerate(loop.state_names) if n.rstrip("0123456789") == prefix))

    state = build_closed_loop(config.to_typed(config.compose(["controller=backstepping", "controller.feedback=state"])))
    assert state.state_names == ["x1", "x2", "x3", "x4"] and state.layout.estimator is None
    assert ca.depends_on(state.logged["u_cmd"], states(state, "x"))
    observer = build_closed_loop(config.to_typed(config.compose(
        ["controller=backstepping", "controller.feedback=observer"])))
    assert observer.layout.estimator == "luenberger"
    assert ca.depends_on(observer.logged["u_cmd"], states(observer, "xhat"))
    assert not ca.depends_on(observer.logged["u_cmd"], states(observer, "x"))


def test_refused_when_reference_lacks_order():
    cfg = config.to_typed(config.compose(["controller=backstepping", "reference=smooth_step",
                                          "reference.continuity=3"]))
    with pytest.raises(ConfigError, match=r"reference.kind = 'smooth_step'.*order 3.*'backstepping' needs order 4"):
        build_closed_loop(cfg)


def test_accepted_with_enough_order():
    m = pipeline.execute(config.to_typed(config.compose(
        ["controller=backstepping", "reference=smooth_step", "reference.continuity=4"]))).metrics
    assert m["status"] == "ok" and m["max_abs_s1_final"] < 1e-6


def test_symbolic_derivatives_match_finite_differences_along_the_run():
    """α_i' logged from CasADi vs a 5-point difference of the logged α_i on a 2-ms grid.

    On the exact model the nominal drift is the motion, so the total derivative
    must equal d/dt of α_i along the simulated trajectory.
    """
    s = run("sim.T=4", "sim.dt=0.002", "metrics.final_window_s=1").result.signals
    h = 0.002
    for i in (1, 2, 3):
        a = s[f"alpha{i}"]
        numeric = (-a[4:] + 8 * a[3:-1] - 8 * a[1:-3] + a[:-4]) / (12 * h)
        symbolic = s[f"dalpha{i}"][2:-2]
        np.testing.assert_allclose(numeric[50:], symbolic[50:], atol=1e-4 * np.max(np.abs(symbolic)))
