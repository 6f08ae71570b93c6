"""The same loop through independent routes: two SUNDIALS integrators, scipy's
LSODA on the same right-hand side, and cases with closed-form answers."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.jobs.run import simulate as pipeline
from flexlab.model.observer import gain_matrix, observer_rhs
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import output_grid

from tests.support.configs import paper_config, single_link


def test_cvodes_and_idas_agree(paper_outcome):
    idas = pipeline.execute(paper_config("sim.integrator=idas"))
    assert idas.metrics["status"] == "ok"
    assert idas.metrics["max_abs_s1_final"] == pytest.approx(paper_outcome.metrics["max_abs_s1_final"], rel=1e-5)
    np.testing.assert_allclose(idas.result.states, paper_outcome.result.states, atol=1e-5)


@pytest.mark.slow
def test_scipy_lsoda_on_the_same_rhs_agrees(paper_outcome):
    cfg = paper_config()
    loop = build_closed_loop(cfg)
    ode = loop.ode
    grid = output_grid(cfg.sim)
    sol = solve_ivp(lambda t, X: np.asarray(ode(t, X, loop.p0)).ravel(), (0, cfg.sim.T), loop.x0,
                    method="LSODA", t_eval=grid, rtol=1e-10, atol=1e-12)
    assert sol.success
    np.testing.assert_allclose(sol.y.T, paper_outcome.result.states, atol=2e-5)


def test_observer_started_on_the_state_stays_exact():
    """E(0) = 0 and nominal = true give E' = A E + F(X) - F(X̂) = 0: no estimation error, ever."""
    outcome = pipeline.execute(paper_config("observer.xhat0=[0.0,0.0,0.0,0.0]"))
    for i in range(1, 5):
        assert np.max(np.abs(outcome.result.signals[f"e{i}"])) < 1e-9


def test_free_plant_matches_two_mass_oscillator():
    """MgL = 0, u = 0: r = x1 - x3 oscillates at sqrt(K (1/I + 1/J)), I x1 + J x3 is constant."""
    plant, _, p = single_link(I=0.8, J=1.7, K=40.0, MgL=0.0)
    x = ca.SX.sym("x", 4)
    t_out = np.linspace(0.05, 3.0, 60)
    F = ca.integrator("free", "cvodes", {"x": x, "ode": plant.rhs(x, 0, p)}, 0.0, t_out,
                      {"reltol": 1e-11, "abstol": 1e-12})
    r0 = 0.3
    X = np.asarray(F(x0=[r0, 0, 0, 0])["xf"]).T
    omega = np.sqrt(p.K * (1 / p.I + 1 / p.J))
    r = r0 * np.cos(omega * t_out)
    np.testing.assert_allclose(X[:, 0], (p.I * r0 + p.J * r) / (p.I + p.J), atol=1e-8)
    np.testing.assert_allclose(X[:, 2], (p.I * r0 - p.I * r) / (p.I + p.J), atol=1e-8)


def test_observer_canonical_form_reproduces_plant():
    """With y = x1, A X + L y + F(X) + B u equals the plant's right-hand side (docs/model.md §2)."""
    plant, form, p = single_link(1.3, 0.7, 35.0, 4.0)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    for L in (np.array([12.0, 40.0, -6.0, -32.0]), np.array([-1.0, 2.5, 0.0, 7.0])):
        observer = observer_rhs(form, x, x[0], u, ca.DM(gain_matrix(L, form)), p)
        diff = ca.Function("d", [x, u], [observer - plant.rhs(x, u, p)])
        rng = np.random.default_rng(3)
        for point in rng.uniform(-3, 3, size=(10, 5)):
            assert np.max(np.abs(np.asarray(diff(point[:4], point[4])))) < 1e-12


def test_start_state_of_a_moved_start_equals_a_rebuilt_loop():
    """ClosedLoop.start_state(x0, x̂0) gives what building the loop from that start gives."""
    x0, xhat0 = [0.3, -0.1, 0.2, 0.05], [0.1, 0.4, -0.2, 0.6]
    moved = build_closed_loop(paper_config(f"plant.x0={x0}", f"observer.xhat0={xhat0}"))
    np.testing.assert_array_equal(build_closed_loop(paper_config()).start_state(x0, xhat0), moved.x0)
