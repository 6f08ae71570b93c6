"""ESO baseline (spec §6): figures, bandwidth placement, explicit gains."""

import numpy as np
import pytest

from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.config.validate import ConfigError
from flexlab.control.eso import ESOConfig, controller_gains, observer_gains


def run(*overrides):
    return pipeline.execute(config.to_typed(config.compose(["controller=eso", *overrides])))


def test_matches_spec_figures():
    m = run("controller.omega0=40", "controller.omegac=6").metrics
    assert m["status"] == "ok"
    assert m["max_abs_s1_final"] == pytest.approx(0.024, rel=0.05)
    assert m["max_abs_u"] == pytest.approx(21, rel=0.05)


@pytest.mark.parametrize("w0, wc", [(40.0, 6.0), (7.5, 2.5)])
def test_bandwidth_gains_are_the_polynomial_coefficients(w0, wc):
    c = ESOConfig(omega0=w0, omegac=wc)
    np.testing.assert_allclose(observer_gains(c), np.poly([-w0] * 5)[1:])
    # k1 multiplies (ẑ1 - yr): the constant coefficient of (s + ωc)^4
    np.testing.assert_allclose(controller_gains(c), np.poly([-wc] * 4)[1:][::-1])


def test_explicit_gains_override_bandwidth():
    bandwidth = run("controller.omega0=40", "controller.omegac=6").metrics
    beta = [float(v) for v in np.poly([-40.0] * 5)[1:]]
    k = [float(v) for v in np.poly([-6.0] * 4)[1:][::-1]]
    explicit = run(f"controller.beta={beta}", f"controller.k={k}", "controller.omega0=1", "controller.omegac=1").metrics
    assert explicit["max_abs_s1_final"] == pytest.approx(bandwidth["max_abs_s1_final"], rel=1e-9)
    other = run("controller.beta=[100,4000,8e4,8e5,3.2e6]").metrics
    assert other["max_abs_s1_final"] != pytest.approx(bandwidth["max_abs_s1_final"], rel=1e-3)


@pytest.mark.parametrize("override, key", [("controller.beta=[1,2,3]", "controller.beta"),
                                           ("controller.k=[1,2,3,-4]", "controller.k"),
                                           ("controller.zhat0=[0,0]", "controller.zhat0"),
                                           ("controller.omega0=0", "controller.omega0")])
def test_invalid_gains_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config.to_typed(config.compose(["controller=eso", override]))


def test_eso_loop_agrees_with_an_independent_scipy_integration():
    """Plant + ESO + law written out in numpy, integrated by LSODA: same s1 and u as the CasADi loop."""
    from scipy.integrate import solve_ivp

    I, J, K, MgL = 1.0, 1.0, 40.0, 5.0
    b0 = K / (I * J)
    w0, wc = 40.0, 6.0
    beta = [5 * w0, 10 * w0**2, 10 * w0**3, 5 * w0**4, w0**5]
    k = [wc**4, 4 * wc**3, 6 * wc**2, 4 * wc]

    def law(t, z):
        yr = [np.sin(t), np.cos(t), -np.sin(t), -np.cos(t), np.sin(t)]
        return (yr[4] - sum(k[i] * (z[i] - yr[i]) for i in range(4)) - z[4]) / b0

    def rhs(t, X):
        x, z = X[:4], X[4:]
        u = law(t, z)
        innovation = x[0] - z[0]
        return [x[1], (-MgL * np.sin(x[0]) - K * (x[0] - x[2])) / I, x[3], (K * (x[0] - x[2]) + u) / J,
                z[1] + beta[0] * innovation, z[2] + beta[1] * innovation, z[3] + beta[2] * innovation,
                z[4] + beta[3] * innovation + b0 * u, beta[4] * innovation]

    grid = np.arange(2001) * 0.01
    ref = solve_ivp(rhs, (0, 20), np.zeros(9), method="LSODA", t_eval=grid, rtol=1e-10, atol=1e-12)
    s1_ref = ref.y[0] - np.sin(grid)
    u_ref = np.array([law(t, ref.y[4:, j]) for j, t in enumerate(grid)])

    ours = run("controller.omega0=40", "controller.omegac=6").result.signals
    np.testing.assert_allclose(ours["y"] - ours["yr"], s1_ref, atol=1e-5)
    np.testing.assert_allclose(ours["u"], u_ref, atol=1e-3 * np.max(np.abs(u_ref)))
