"""The compiled Dormand–Prince 5(4) integrator against CVODES and an independent referee.

What every compiled integrator must do (exact solutions, stops, batch, no compiler) is in test_native.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexlab.bench.numpy_loop import NumpyLoop
from flexlab.config import compose, to_typed
from flexlab.metrics import compute_metrics
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator, output_grid


def setup(*overrides: str):
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    return cfg, build_closed_loop(cfg)


@pytest.fixture(scope="module")
def paper():
    cfg, loop = setup()
    return cfg, loop, Simulator(loop, cfg.sim).run()  # CVODES, rtol 1e-9


def test_paper_run_matches_cvodes_at_tight_tolerance(paper):
    cfg, loop, cvodes = paper
    sim = Simulator(loop, setup("sim.integrator=dopri5")[0].sim)
    result = sim.run()
    assert result.status.value == "ok" and result.states.shape == cvodes.states.shape
    assert np.max(np.abs(result.states - cvodes.states)) < 1e-6
    assert set(result.signals) == set(cvodes.signals)
    assert np.max(np.abs(result.signals["u"] - cvodes.signals["u"])) < 1e-5  # signals come from the states


@pytest.mark.slow
def test_paper_run_matches_scipy_dop853_on_the_independent_numpy_loop():
    """An independent referee: scipy's 8th-order DOP853 at rtol 1e-12 on the NumPy right-hand side.

    dopri5 at the paper's rtol 1e-9 lands within ~2e-9 of it (CVODES at rtol 1e-9: ~1e-7).
    """
    cfg, loop = setup("sim.integrator=dopri5")
    result = Simulator(loop, cfg.sim).run()
    numpy_loop, grid = NumpyLoop(cfg), output_grid(cfg.sim)
    sol = solve_ivp(numpy_loop.rhs, (0, cfg.sim.T), numpy_loop.x0, method="DOP853", t_eval=grid,
                    rtol=1e-12, atol=1e-14)
    assert sol.success
    assert np.max(np.abs(result.states - sol.y.T)) < 1e-8


def test_final_window_tracking_at_rtol_1e7_matches_cvodes(paper):
    cfg, loop, cvodes = paper
    fast_cfg, _ = setup("sim.integrator=dopri5", "sim.rtol=1e-7", "sim.atol=1e-9")
    fast = compute_metrics(Simulator(loop, fast_cfg.sim).run(), fast_cfg, loop.layout)["max_abs_s1_final"]
    reference = compute_metrics(cvodes, cfg, loop.layout)["max_abs_s1_final"]
    assert abs(fast / reference - 1) < 1e-5
