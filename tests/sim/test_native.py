"""What every compiled C integrator with error control (dopri5, adams, bdf) must do: exact solutions, the stops,
batch, no compiler; and what the registry and the config must agree on."""

from __future__ import annotations

import types

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.config import compose, to_typed
from flexlab.config.validate import ConfigError, validate
from flexlab.metrics import batch_metrics, compute_metrics
from flexlab.registry import INTEGRATORS as REGISTRY
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.divergence import state_bounds
from flexlab.sim.integrate import Simulator, output_grid
from flexlab.sim.native import NativeIntegrator
from flexlab.sim.sundials import Sundials
from tests.support.configs import plant_rows

COMPILED_INTEGRATORS, SUNDIALS_INTEGRATORS = REGISTRY.compiled(), REGISTRY.uncompiled()
INTEGRATORS = sorted(COMPILED_INTEGRATORS)
# Worst error each method reaches on the test problems below, at their tolerances.  The multistep
# methods control the local error only; CVODES's own Adams and BDF at the same tolerances:
# oscillator 6.5e-9 and 2.1e-8 (ours 6.9e-9 and 1.1e-7), z' = z^2 up to z = 100 1.7e-6 and 7.4e-6 (relative).
OSCILLATOR_ERROR = {"dopri5": 1e-8, "adams": 2e-8, "bdf": 3e-7}
BLOW_UP_ERROR = {"dopri5": 1e-6, "adams": 5e-6, "bdf": 1e-5}
ALL_TAU_FAST = ("controller.tau2=0.01", "controller.tau3=0.01", "controller.tau4=0.01")
# Plants inside and at the edge of the robust region, and one runaway (K = 25).
PLANTS = np.array([[1.0, 1.0, 40.0, 5.0], [1.0, 1.0, 36.5, 4.2], [1.2, 0.8, 44.0, 4.5], [1.0, 1.0, 25.0, 5.0]])


def setup(*overrides: str):
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    return cfg, build_closed_loop(cfg)


def system(t, X, p, rhs):
    """The (t, X, p, rhs, signals) a compiled integrator is built from; the state is the one signal."""
    return types.SimpleNamespace(t=t, X=X, p=p, rhs=rhs, signals=ca.Function("signals", [t, X, p], [X]))


def scalar_system(rhs):
    """x' = rhs(t, x) for one state."""
    t, X, p = ca.SX.sym("t"), ca.SX.sym("X", 1), ca.SX.sym("p", 1)
    return system(t, X, p, rhs(t, X))


def forced_oscillator():
    """q'' = -w^2 q (w = p0) and z' = -a z + sin t (a = p1): exact solutions, a time-varying input."""
    t, X, p = ca.SX.sym("t"), ca.SX.sym("X", 3), ca.SX.sym("p", 2)
    rhs = ca.vertcat(X[1], -p[0] ** 2 * X[0], -p[1] * X[2] + ca.sin(t))
    return system(t, X, p, rhs)


def test_the_config_offers_the_registered_integrators_with_error_control():
    """Every name the config accepts is registered as its kind; rk4 (fixed step) is the one it does not offer."""
    assert (COMPILED_INTEGRATORS, SUNDIALS_INTEGRATORS) == (["adams", "bdf", "dopri5"], ["cvodes", "idas"])
    assert all(issubclass(REGISTRY[name], Sundials) for name in SUNDIALS_INTEGRATORS)
    assert all(issubclass(REGISTRY[name], NativeIntegrator) for name in COMPILED_INTEGRATORS)
    assert set(REGISTRY) - {*SUNDIALS_INTEGRATORS, *COMPILED_INTEGRATORS} == {"rk4"}
    assert all(REGISTRY[name].NAME == name for name in REGISTRY)
    for name in SUNDIALS_INTEGRATORS:
        validate(to_typed(compose(["+experiment=paper", f"sim.integrator={name}"])))
    with pytest.raises(ConfigError, match="sim.integrator = 'rk45' is invalid"):
        validate(to_typed(compose(["+experiment=paper", "sim.integrator=rk45"])))


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_exact_solution_of_a_linear_system_on_the_grid(name):
    cfg, _ = setup("sim.rtol=1e-10", "sim.atol=1e-12")
    grid = output_grid(cfg.sim)
    w, a, z0 = 2.0, 0.5, 1.0
    integrator = REGISTRY[name]().build(forced_oscillator(), cfg.sim, grid)
    out = np.empty((len(grid), 3))
    code, n_out, _, (accepted, _, _) = integrator.integrate(np.array([w, a]), np.array([1.0, 0.0, z0]), out)
    assert code == 0 and n_out == len(grid)
    c = z0 + 1 / (a**2 + 1)
    exact = np.column_stack([np.cos(w * grid), -w * np.sin(w * grid),
                             c * np.exp(-a * grid) + (a * np.sin(grid) - np.cos(grid)) / (a**2 + 1)])
    assert np.max(np.abs(out - exact)) < OSCILLATOR_ERROR[name]
    assert accepted < len(grid) - 1  # steps longer than the grid: samples come from the interpolant
    with pytest.raises(ValueError, match="out"):  # C writes n_grid x nx numbers: a short buffer is refused
        integrator.integrate(np.array([w, a]), np.array([1.0, 0.0, z0]), out[:-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_diverging_config_stops_in_the_output_step_the_bound_is_crossed(name):
    cfg, loop = setup(f"sim.integrator={name}", *ALL_TAU_FAST)
    result = Simulator(loop, cfg.sim).run()
    bounds = state_bounds(loop, cfg.sim).values
    crossed = lambda t, X: np.max(np.abs(X) - bounds)  # noqa: E731
    crossed.terminal = True
    sol = solve_ivp(lambda t, X: np.asarray(loop.ode(t, X, loop.p0)).ravel(), (0, 1), loop.x0,
                    method="LSODA", rtol=1e-10, atol=1e-12, events=crossed)
    t_cross = sol.t_events[0][0]
    assert result.status.value == "diverged" and "sim.divergence_bounds" in result.message
    assert t_cross <= result.t_stop < t_cross + cfg.sim.dt + 1e-9
    assert result.t[-1] == result.t_stop and len(result.states) == len(result.t)
    assert (np.abs(result.states[:-1]) <= bounds).all() and (np.abs(result.states[-1]) > bounds).any()
    k = result.state_names.index(result.crossing.signal)  # the state named is one beyond its bound there
    assert abs(result.states[-1][k]) > bounds[k] == result.crossing.bound


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_step_budget_is_per_chunk_of_the_horizon(name):
    """sim.max_num_steps bounds the steps per sim.chunk_s, as for the SUNDIALS route: a 20-s run with
    one 20-s chunk gets 50 steps, with 1-s chunks 1000 (the paper run needs more than either)."""
    one_chunk = Simulator(*_loop_and_sim(name, "sim.chunk_s=20")).run()
    twenty = Simulator(*_loop_and_sim(name, "sim.chunk_s=1")).run()
    assert one_chunk.status.value == twenty.status.value == "failed"
    assert "1000 steps (sim.max_num_steps = 50 per sim.chunk_s = 1 s)" in twenty.message
    assert one_chunk.t_stop < twenty.t_stop


def _loop_and_sim(name, *overrides):
    cfg, loop = setup(f"sim.integrator={name}", "sim.max_num_steps=50", *overrides)
    return loop, cfg.sim


@pytest.mark.parametrize("name", INTEGRATORS)
def test_step_budget_exhausted_is_failed_with_a_message(name):
    cfg, loop = setup(f"sim.integrator={name}", "sim.max_num_steps=50")
    result = Simulator(loop, cfg.sim).run()
    assert result.status.value == "failed"
    assert "sim.max_num_steps = 50" in result.message and name in result.message
    assert 0 < result.t_stop < cfg.sim.T and len(result.t) == len(result.states) > 1
    assert result.t[-1] <= result.t_stop


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_blow_up_in_finite_time_is_a_step_size_underflow(name):
    """z' = z^2, z(0) = 1 leaves every bound at t = 1, never at a finite sample: the steps shrink to nothing."""
    cfg, _ = setup("sim.divergence_bound=1e300", "sim.T=2", "metrics.final_window_s=1")
    grid = output_grid(cfg.sim)
    integrator = REGISTRY[name]().build(scalar_system(lambda t, X: X**2), cfg.sim, grid)
    out = np.empty((len(grid), 1))
    states, status, message, t_stop, _ = integrator.judge(out, *integrator.integrate(np.zeros(1), np.ones(1), out)[:3])
    assert status.value == "failed" and "underflow" in message
    assert t_stop == pytest.approx(1.0, abs=1e-6) and len(states) == 100  # samples 0 .. 0.99
    np.testing.assert_allclose(states[:, 0], 1 / (1 - grid[:100]), rtol=BLOW_UP_ERROR[name])


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_right_hand_side_non_finite_past_a_point_is_diverged_there(name):
    """z' = sqrt(0.5 - t) is NaN for t > 0.5: every step past it fails, whatever its size."""
    cfg, _ = setup("sim.T=1", "metrics.final_window_s=0.5")
    grid = output_grid(cfg.sim)
    integrator = REGISTRY[name]().build(scalar_system(lambda t, X: ca.sqrt(0.5 - t) + 0 * X), cfg.sim, grid)
    out = np.empty((len(grid), 1))
    states, status, message, t_stop, _ = integrator.judge(out, *integrator.integrate(np.zeros(1), np.zeros(1), out)[:3])
    assert status.value == "diverged" and "non-finite" in message
    assert t_stop == pytest.approx(0.5, abs=1e-6)
    assert len(states) == np.sum(grid <= t_stop) >= 50  # every sample up to where it stopped
    exact = (0.5**1.5 - (0.5 - grid[:len(states)]) ** 1.5) / 1.5
    np.testing.assert_allclose(states[:, 0], exact, atol=1e-6)


@pytest.mark.parametrize("overrides", [(), ALL_TAU_FAST], ids=["paper", "diverging"])
@pytest.mark.parametrize("name", [*INTEGRATORS, "rk4"])
def test_the_driver_call_writes_the_signals_with_casadis_numbers(name, overrides):
    """At every output row it keeps, the driver evaluates the loop's signals: bit for bit CasADi's evaluator."""
    cfg, loop = setup(*overrides)
    grid = output_grid(cfg.sim)
    solver = REGISTRY[name]().build(loop, cfg.sim, grid)
    out, signals = np.empty((len(grid), loop.X.numel())), np.full((len(loop.signal_names), len(grid)), np.nan)
    _, n_out, _, _ = solver.integrate(loop.p0, loop.x0, out, signals)
    assert (n_out == len(grid)) == (not overrides)
    evaluated = np.array(loop.signals.map(n_out)(grid[:n_out], out[:n_out].T, loop.p0))
    np.testing.assert_array_equal(signals[:, :n_out], evaluated)
    assert np.isnan(signals[:, n_out:]).all()  # rows not kept are not written


@pytest.mark.parametrize("name", INTEGRATORS)
def test_batch_engine_streams_simulator_metrics_in_order(name):
    cfg, loop = setup(f"sim.integrator={name}")
    batch = Batch(loop, cfg, engine=name, workers=2, block=3)
    streamed = list(batch_metrics(batch, plant_rows(loop, PLANTS)))
    single = Simulator(loop, cfg.sim)
    expected = [compute_metrics(single.run(p), cfg, loop.layout) for p in plant_rows(loop, PLANTS)]
    assert [m["status"] for m in streamed] == [m["status"] for m in expected] == ["ok"] * 3 + ["diverged"]
    for got, want in zip(streamed, expected):  # same C, same numbers
        del got["sim_wall_time_s"], want["sim_wall_time_s"]
        np.testing.assert_equal(got, want)


@pytest.mark.slow
@pytest.mark.parametrize("name", INTEGRATORS)
def test_needs_compiled_code(monkeypatch, name):
    with pytest.raises(ConfigError, match="sim.compile"):
        validate(to_typed(compose(["+experiment=paper", f"sim.integrator={name}", "sim.compile=never"])))
    cfg, loop = setup(f"sim.integrator={name}")
    monkeypatch.setenv("CC", "")
    with pytest.raises(ConfigError, match=f"sim.integrator = '{name}' is invalid: .*no C compiler"):
        Simulator(loop, cfg.sim)
