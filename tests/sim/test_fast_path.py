"""Simulator.run's whole-horizon fast path keeps the chunked procedure's answers and semantics."""

from __future__ import annotations

import numpy as np
import pytest

from flexlab.config import compose, to_typed
from flexlab.sim import build_closed_loop
from flexlab.sim.divergence import group_label, state_bounds
from flexlab.sim.integrate import Simulator


def simulator(*overrides: str) -> Simulator:
    cfg = to_typed(compose(["+experiment=paper", *overrides]))
    return Simulator(build_closed_loop(cfg), cfg.sim)


def test_whole_horizon_matches_chunks_on_the_paper_run():
    sim = simulator()
    fast = sim.run()
    chunked, status, _, _, _ = sim.solver.chunked(sim.loop.x0, sim.loop.p0)
    assert fast.status.value == status.value == "ok"
    assert fast.states.shape == chunked.shape == (2001, len(sim.loop.x0))
    np.testing.assert_allclose(fast.states, chunked, atol=2e-6)


def test_bound_crossing_is_found_at_the_same_sample_by_both_routes():
    sim = simulator("sim.divergence_bound=2.0")
    fast = sim.run()
    rows, status, message, t_stop, crossed = sim.solver.chunked(sim.loop.x0, sim.loop.p0)
    assert fast.status.value == status.value == "diverged"
    assert fast.t_stop == pytest.approx(t_stop) and len(fast.t) == len(rows)
    assert fast.message == message and fast.crossing == crossed  # the same sample, the same state named
    assert np.abs(fast.states[:-1]).max() <= 2.0 < np.abs(fast.states[-1]).max()


@pytest.mark.slow
def test_runaway_plant_stops_early_with_finite_data():
    """K = 25 with the paper's gains runs away: diverged at the first sample beyond a state's bound (a DSC
    filter's, before the plant's), and the message names that state."""
    sim = simulator()
    result = sim.run(sim.loop.with_params({"plant.K": 25.0}))
    assert result.status.value == "diverged"
    assert result.t_stop is not None and result.t_stop < 20.0 and result.t[-1] == result.t_stop
    bounds = state_bounds(sim.loop, sim.cfg).values
    k = result.state_names.index(result.crossing.signal)
    assert abs(result.states[-1][k]) > bounds[k] and (np.abs(result.states[:-1]) <= bounds).all()
    assert result.message.startswith(f"{group_label(result.crossing.group)} {result.crossing.signal} exceeded "
                                     f"1e4 at t = {result.t_stop:.4g} s")
    assert np.isfinite(result.states).all()


@pytest.mark.slow
def test_step_limit_is_per_chunk_as_before():
    """sim.max_num_steps bounds one chunk: the whole-horizon call may exceed it, the chunks do not."""
    limited = simulator("sim.max_num_steps=300").run()  # < the horizon's ~3000 steps, > any chunk's
    assert limited.status.value == "ok"
    np.testing.assert_allclose(limited.states, simulator().run().states, atol=2e-6)


def test_solver_failure_is_found_by_the_chunks_with_time_and_message():
    result = simulator("sim.max_num_steps=3").run()
    assert result.status.value == "failed" and "CV_TOO_MUCH_WORK" in result.message
    assert result.t_stop is not None and result.t_stop < 20.0
    reference = simulator().run()
    np.testing.assert_allclose(result.states, reference.states[: len(result.t)], atol=1e-6)
