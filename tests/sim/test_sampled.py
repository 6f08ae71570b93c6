"""The digital implementation (scenario=sampled): a hand-computed trajectory, convergence, a visible 200 Hz.

On the linear plant of ``linear_plugin`` every step of the sampled loop has a closed form (the plant's
exact response to a held input, the controller's forward-Euler step, the encoder's rounding), so the
simulated trajectory is compared with one computed here by hand.  On the paper's loop, the digital
implementation without quantisation converges to the continuous run at first order in 1/rate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import tests.support.linear_plugin  # noqa: F401  (registers linear_first_order and pi_observer)
from flexlab import config
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator
from flexlab.sim.result import Status
from flexlab.sim.sampled import quantise

OPTIONS = {
    "plant/linear.yaml": "defaults:\n  - linear_first_order_schema\n  - _self_\nname: linear\n",
    "controller/pi_observer.yaml": "defaults:\n  - pi_observer_schema\n  - _self_\n",
}


@pytest.fixture(scope="module")
def user_conf(tmp_path_factory):
    folder = tmp_path_factory.mktemp("linear_conf")
    for name, text in OPTIONS.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    return folder


def linear_config(user_conf, *overrides):
    return config.to_typed(config.compose([f"hydra.searchpath=[file://{user_conf}]", "plant=linear",
                                           "controller=pi_observer", "sim.T=2", "metrics.final_window_s=1",
                                           "sim.rtol=1e-10", "sim.atol=1e-12", *overrides]))


def by_hand(rate: float, T: float, counts: int | None, delay: bool, x0=0.3, a=-0.5, b=2.0, kp=1.5, ki=0.8, l=3.0,
            every: float = 0.01):
    """The digital loop, step by step: x(t) on the grid ``every``, the held u there, and y_meas at samples."""
    h = 1.0 / rate
    n = int(round(T * rate))
    x, xi, zhat, u_prev = x0, 0.0, 0.0, 0.0
    samples = []  # (t_k, x_k, xi_k, zhat_k, y_k, u_held)
    for k in range(n + 1):
        t = k * h
        y = x if counts is None else math.floor(x / (2 * math.pi / counts) + 0.5) * (2 * math.pi / counts)
        error = math.sin(t) - y
        u = kp * error + ki * xi
        held = u_prev if delay else u
        samples.append((t, x, xi, zhat, y, held))
        x_next = math.exp(a * h) * x + (math.exp(a * h) - 1) / a * b * held  # exact response to the held input
        xi, zhat = xi + h * error, zhat + h * (a * zhat + b * held + l * (y - zhat))  # forward Euler
        x, u_prev = x_next, u
    grid = np.arange(int(round(T / every)) + 1) * every
    out = []
    for t in grid:
        k = min(int(math.floor(t * rate + 1e-9)), n)
        tk, xk, xik, zk, yk, held = samples[k]
        tau = t - tk
        x_t = math.exp(a * tau) * xk + (math.exp(a * tau) - 1) / a * b * held if tau > 0 else xk
        out.append((x_t, xik, zk, yk, held))
    return grid, np.array(out)


@pytest.mark.parametrize("rate, counts, delay", [
    (100.0, 64, False),   # one sample per output step, a coarse 64-count encoder
    (50.0, 64, True),     # two output steps per sample (outputs inside the hold), one-sample delay
    (500.0, None, True),  # five samples per output step, exact encoder, delay
])
def test_zero_order_hold_quantiser_and_euler_match_the_hand_computed_trajectory(user_conf, rate, counts, delay):
    cfg = linear_config(user_conf, "scenario=sampled", f"scenario.rate_hz={rate}",
                        f"scenario.counts_per_rev={'null' if counts is None else counts}", f"scenario.delay={delay}")
    loop = build_closed_loop(cfg)
    result = Simulator(loop, cfg.sim).run()
    assert result.status is Status.OK and loop.state_names == ["x1", "xi", "zhat"]
    grid, expected = by_hand(rate, cfg.sim.T, counts, delay)
    np.testing.assert_allclose(result.t, grid, atol=1e-12)
    np.testing.assert_allclose(result.states[:, 0], expected[:, 0], atol=1e-8)  # plant: the integrator's tolerance
    # The controller's arithmetic is exact; what it reads is the integrated x (error ~1e-10) unless the
    # encoder rounds that error away.
    exact = 1e-12 if counts is not None else 1e-8
    np.testing.assert_allclose(result.states[:, 1:], expected[:, 1:3], atol=exact)
    np.testing.assert_allclose(result.signals["y_meas"], expected[:, 3], atol=exact)
    np.testing.assert_allclose(result.signals["u"], expected[:, 4], atol=exact)
    if counts is not None:  # every reading is a whole number of counts, and the rounding was active
        counts_read = result.signals["y_meas"] / (2 * math.pi / counts)
        np.testing.assert_allclose(counts_read, np.round(counts_read), atol=1e-9)
        assert np.max(np.abs(result.signals["y_meas"] - result.signals["y"])) > 1e-3


def test_quantiser_rounds_to_the_nearest_count():
    step = 2 * math.pi / 4096
    y = np.array([0.49 * step, 0.51 * step, -0.51 * step, 1000.2 * step, 0.0])
    np.testing.assert_allclose(quantise(y, 4096) / step, [0, 1, -1, 1000, 0], atol=1e-9)
    assert quantise(y, None) is y


def _paper(*overrides):
    return config.to_typed(config.compose(["sim.T=1", "metrics.final_window_s=0.5", "sim.integrator=bdf",
                                           "sim.rtol=1e-9", *overrides]))


@pytest.fixture(scope="module")
def continuous():
    cfg = _paper()
    return Simulator(build_closed_loop(cfg), cfg.sim).run()


def _sampled(rate: float, counts="null"):
    cfg = _paper("scenario=sampled", f"scenario.rate_hz={rate}", f"scenario.counts_per_rev={counts}")
    return Simulator(build_closed_loop(cfg), cfg.sim).run()


@pytest.mark.slow
def test_a_fast_digital_loop_converges_to_the_continuous_one_at_first_order(continuous):
    """Forward Euler and the hold are first order: the error is C h + O(h²), so error · rate agrees at two
    rates (the O(h²) part within 10 %), and at 20 kHz it is below 30 / rate (C ≈ 24 rad s on this loop)."""
    errors = {}
    for rate in (10_000.0, 20_000.0):
        result = _sampled(rate)
        assert result.status is Status.OK
        errors[rate] = np.max(np.abs(result.states - continuous.states))
    scaled = {rate: e * rate for rate, e in errors.items()}
    assert scaled[20_000.0] == pytest.approx(scaled[10_000.0], rel=0.1)
    assert errors[20_000.0] < 30 / 20_000.0
    assert errors[10_000.0] / errors[20_000.0] == pytest.approx(2.0, rel=0.1)


def test_a_200_hz_loop_with_an_encoder_is_measurably_different(continuous):
    result = _sampled(200.0, 4096)
    assert result.status is Status.OK
    # First order with C ≈ 24 rad s over 2 s predicts ~0.1 rad; over this 1-s run 0.047, against < 1.5e-3 at 20 kHz.
    assert np.max(np.abs(result.states[:, :4] - continuous.states[:, :4])) > 0.02
    counts_read = result.signals["y_meas"] / (2 * math.pi / 4096)
    np.testing.assert_allclose(counts_read, np.round(counts_read), atol=1e-9)  # the encoder's grid


def test_a_batch_of_digital_loops_gives_what_one_run_gives(user_conf):
    from flexlab.metrics import batch_metrics
    from flexlab.sim.batch import Batch

    cfg = linear_config(user_conf, "scenario=sampled", "scenario.rate_hz=100", "scenario.counts_per_rev=64")
    loop = build_closed_loop(cfg)
    p = np.vstack([loop.p0, loop.with_params({"controller.kp": 3.0})])
    batch = Batch(loop, cfg, engine="cvodes", workers=1)
    rows = list(batch_metrics(batch, p, np.vstack([loop.x0, loop.start_for(p[1])])))
    single = Simulator(loop, cfg.sim).run(p[1], loop.start_for(p[1]))
    assert rows[0]["max_abs_u"] != rows[1]["max_abs_u"]
    assert rows[1]["max_abs_u"] == np.max(np.abs(single.signals["u"]))


def test_the_plant_between_samples_is_integrated_by_the_segment_integrator(user_conf):
    from flexlab.sim.dopri5 import Dopri5
    from flexlab.sim.integrate import method
    from flexlab.sim.multistep import BDF
    from flexlab.sim.sampled import Sampled

    loop = build_closed_loop(linear_config(user_conf, "scenario=sampled", "scenario.rate_hz=100"))
    chosen = method(loop, "bdf")
    assert isinstance(chosen, Sampled) and isinstance(chosen.inner, Dopri5)  # the one-step default
    own = build_closed_loop(linear_config(user_conf, "scenario=sampled", "scenario.rate_hz=100",
                                          "scenario.segment_integrator=null"))
    assert isinstance(method(own, "bdf").inner, BDF)
    assert isinstance(method(build_closed_loop(linear_config(user_conf)), "bdf"), BDF)  # continuous: itself


@pytest.mark.parametrize("overrides, key", [((), "scenario.segment_integrator"),
                                            (("scenario.segment_integrator=null", "sim.integrator=bdf"),
                                             "sim.integrator")])
def test_a_compiled_segment_method_without_a_compiler_names_the_key_that_chose_it(monkeypatch, overrides, key):
    cfg = _paper("sim.T=0.2", "metrics.final_window_s=0.1", "scenario=sampled", *overrides)
    loop = build_closed_loop(cfg)
    monkeypatch.setenv("CC", "")
    with pytest.raises(config.ConfigError) as err:
        Simulator(loop, cfg.sim)
    assert err.value.key == key and f"use {key} = cvodes" in str(err.value) and "no C compiler" in str(err.value)
