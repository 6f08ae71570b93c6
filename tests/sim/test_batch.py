"""Batch simulation: the engines stream the metrics Simulator.run would give, in sample order."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.bench.numpy_loop import NumpyLoop
from flexlab.config import compose, to_typed
from flexlab.metrics import batch_metrics, compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.divergence import state_bounds
from flexlab.sim.integrate import Simulator, output_grid
from flexlab.sim.rk4 import RK4, rk4_amplification
from tests.support.configs import plant_rows


def setup(*overrides: str):
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    return cfg, build_closed_loop(cfg)


# Plants inside and at the edge of the robust region, and one runaway (K = 25).
PLANTS = np.array([[1.0, 1.0, 40.0, 5.0], [1.0, 1.0, 36.5, 4.2], [1.0, 1.0, 49.0, 5.9],
                   [1.2, 0.8, 44.0, 4.5], [1.0, 1.0, 25.0, 5.0]])


@pytest.fixture(scope="module")
def paper():
    cfg, loop = setup()
    sim = Simulator(loop, cfg.sim)
    reference = [compute_metrics(sim.run(p), cfg, loop.layout) for p in plant_rows(loop, PLANTS)]
    return cfg, loop, reference


@pytest.mark.slow
def test_rk4_engine_agrees_with_the_adaptive_integrator(paper):
    cfg, loop, reference = paper
    batch = Batch(loop, cfg, engine="rk4", block=4)  # 5 samples: one full block and a padded one
    got = list(batch_metrics(batch, plant_rows(loop, PLANTS)))
    assert [m["status"] for m in got] == [m["status"] for m in reference] == ["ok"] * 4 + ["diverged"]
    for m, ref in zip(got[:4], reference[:4]):
        for key in ("max_abs_s1_final", "rms_s1_final", "max_abs_u", "max_abs_s1", "max_abs_e1_final"):
            assert m[key] == pytest.approx(ref[key], rel=1e-4), key
    assert got[4]["max_abs_s1_final"] != got[4]["max_abs_s1_final"]  # NaN: the window was never reached


@pytest.mark.slow
def test_rk4_engine_finds_the_bound_crossing_of_an_independent_integrator(paper):
    """K = 25: LSODA on the NumPy loop, the rk4 engine and CVODES cross |X| = bound at the same sample.

    (With ``sim.linear_solver=csparse`` CVODES stops earlier on this plant, at 4.98 s, when a
    Newton iterate makes the right-hand side non-finite while the solution is still near
    |X| = 74; the default dense LU does not.)
    """
    cfg, loop, reference = paper
    numpy_loop = NumpyLoop(cfg, PLANTS[4])
    grid = output_grid(cfg.sim)
    bounds = state_bounds(loop, cfg.sim).values  # every state's own bound, as the engines use them

    def crossing(t, X):
        return np.min(bounds - np.abs(X))

    crossing.terminal = True
    sol = solve_ivp(numpy_loop.rhs, (0, cfg.sim.T), numpy_loop.x0, method="LSODA", events=crossing,
                    rtol=1e-9, atol=1e-11)
    assert sol.status == 1  # stopped at the crossing
    first_sample_beyond = grid[np.searchsorted(grid, sol.t_events[0][0])]
    got = next(batch_metrics(Batch(loop, cfg, engine="rk4"), plant_rows(loop, PLANTS[4:])))
    assert got["status"] == "diverged" and got["t_stop"] == pytest.approx(first_sample_beyond, abs=1e-9)
    assert reference[4]["status"] == "diverged" and reference[4]["t_stop"] == got["t_stop"]


@pytest.mark.slow
def test_cvodes_engine_is_simulator_run_in_order(paper):
    cfg, loop, reference = paper
    batch = Batch(loop, cfg, engine="cvodes", workers=2, block=2)
    stream = batch_metrics(batch, plant_rows(loop, PLANTS))
    assert isinstance(stream, types.GeneratorType)  # results stream out, nothing is held
    for m, ref in zip(stream, reference):
        assert m["status"] == ref["status"] and m["t_stop"] == ref["t_stop"]
        assert m["max_abs_s1"] == ref["max_abs_s1"]


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["rk4", "idas"])
def test_an_integrator_serves_simulator_and_batch_alike(paper, engine):
    """The same integrator object behind both: the same metrics, sample by sample."""
    cfg, loop, _ = paper
    single = Simulator(loop, dataclasses.replace(cfg.sim, integrator=engine))
    expected = [compute_metrics(single.run(p), cfg, loop.layout) for p in plant_rows(loop, PLANTS[[0, 4]])]
    batch = Batch(loop, cfg, engine=engine, block=2)
    streamed = list(batch_metrics(batch, plant_rows(loop, PLANTS[[0, 4]])))
    assert [m["status"] for m in streamed] == ["ok", "diverged"]
    for got, want in zip(streamed, expected):
        del got["sim_wall_time_s"], want["sim_wall_time_s"]
        np.testing.assert_equal(got, want)


def test_simulator_checks_the_rk4_step_too():
    cfg, loop = setup("controller.tau2=0.001")
    with pytest.raises(ValueError, match="unstable.*raise substeps"):
        Simulator(loop, dataclasses.replace(cfg.sim, integrator="rk4")).run()


def test_start_states_are_per_sample(paper):
    cfg, loop, _ = paper
    X0 = np.tile(loop.x0, (2, 1))
    X0[1, :8] = 0.0  # observer started on the state: no estimation error ever
    batch = Batch(loop, cfg, engine="rk4", block=2)
    got = list(batch_metrics(batch, plant_rows(loop, PLANTS[[0, 0]]), X0))  # nominal = true plant
    assert got[1]["max_abs_e1_final"] < 1e-12 < got[0]["max_abs_e1_final"]


def test_unstable_fixed_step_is_refused_before_any_work():
    cfg, loop = setup("controller.tau2=0.001")  # filter eigenvalue near -1000
    batch = Batch(loop, cfg, engine=RK4(substeps=1))
    with pytest.raises(ValueError, match="unstable.*raise substeps"):
        next(batch_metrics(batch, plant_rows(loop, PLANTS[:1])))
    assert rk4_amplification(np.array([-2.7])) < 1 < rk4_amplification(np.array([-2.9]))


def test_bad_samples_and_options_are_rejected(paper):
    cfg, loop, _ = paper
    with pytest.raises(ValueError, match="engine"):
        Batch(loop, cfg, engine="euler")
    batch = Batch(loop, cfg, engine="cvodes")
    with pytest.raises(ValueError, match=f"{loop.p.numel()} columns"):
        next(batch_metrics(batch, np.ones((3, 3))))
    with pytest.raises(ValueError, match="X0 must have shape"):
        next(batch_metrics(batch, plant_rows(loop, PLANTS[:2]), np.zeros((2, 5))))
