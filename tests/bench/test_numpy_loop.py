"""The benchmark's independent NumPy loop is the same system as flexlab's CasADi loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.bench.numpy_loop import NumpyLoop
from flexlab.config import compose, to_typed
from flexlab.metrics import compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator, output_grid


@pytest.mark.parametrize("overrides", [
    [],
    ["controller.nn_target=residual", "plant.nominal.K=36", "plant.nominal.MgL=4.5",
     "observer.sign_convention=plus_L_in_A", "controller.rbf.denominator=b2"],
])
def test_same_start_and_right_hand_side(overrides):
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    loop, numpy_loop = build_closed_loop(cfg), NumpyLoop(cfg)
    np.testing.assert_allclose(numpy_loop.x0, loop.x0, rtol=1e-13, atol=1e-13)
    rng = np.random.default_rng(7)
    for _ in range(20):
        X, t = loop.x0 + rng.normal(scale=0.5, size=loop.x0.size), rng.uniform(0, 20)
        np.testing.assert_allclose(numpy_loop.rhs(t, X), np.asarray(loop.ode(t, X, loop.p0)).ravel(),
                                   rtol=1e-12, atol=1e-11)


def test_scipy_lsoda_on_the_numpy_loop_reproduces_the_paper_run():
    cfg = to_typed(compose(["+experiment=paper"]))
    loop, numpy_loop = build_closed_loop(cfg), NumpyLoop(cfg)
    grid = output_grid(cfg.sim)
    sol = solve_ivp(numpy_loop.rhs, (0, cfg.sim.T), numpy_loop.x0, method="LSODA", t_eval=grid,
                    rtol=1e-7, atol=1e-9)
    assert sol.success
    s1 = sol.y[0] - np.sin(grid)
    final = np.max(np.abs(s1[grid >= 15.0 - 1e-12]))
    flexlab = compute_metrics(Simulator(loop, cfg.sim).run(), cfg, loop.layout)["max_abs_s1_final"]
    assert final == pytest.approx(flexlab, rel=1e-4)
