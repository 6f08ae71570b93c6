"""Disturbance torque, seeded measurement noise, actuator limit (the scenarios that add them), and the Quanser preset."""

import casadi as ca
import numpy as np
import pytest

from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.config.validate import ConfigError
from flexlab.model.sensor import noise_samples
from flexlab.sim import build_closed_loop


def typed(*overrides):
    return config.to_typed(config.compose(list(overrides)))


@pytest.mark.parametrize("channel, row, scale", [("motor", 3, "J"), ("link", 1, "I")])
def test_disturbance_enters_the_configured_equation(channel, row, scale):
    base = build_closed_loop(typed("controller=eso", "plant.I=2.0", "plant.J=0.5"))
    loop = build_closed_loop(typed("controller=eso", "plant.I=2.0", "plant.J=0.5", "scenario=disturbance",
                                   "scenario.disturbance.constant=0.3", "scenario.disturbance.amplitude=0.2",
                                   "scenario.disturbance.omega=2.0", f"scenario.disturbance.channel={channel}"))
    f0, f1 = (ca.Function("f", [l.t, l.X, l.p], [l.rhs]) for l in (base, loop))
    X = np.random.default_rng(1).normal(size=loop.X.numel())
    tv = 0.7
    diff = np.asarray(f1(tv, X, loop.p0) - f0(tv, X, base.p0)).ravel()
    d = 0.3 + 0.2 * np.sin(2.0 * tv)
    expected = np.zeros_like(diff)
    expected[row] = d / {"I": 2.0, "J": 0.5}[scale]
    np.testing.assert_allclose(diff, expected, atol=1e-12)  # only the plant row moves: no controller sees d


@pytest.mark.slow
def test_noise_is_seeded_and_feeds_only_the_measurement():
    runs = [pipeline.execute(typed("controller=eso", "scenario=noise", "scenario.noise.std=1e-3", f"scenario.noise.seed={s}",
                                   "sim.T=5", "metrics.final_window_s=2")) for s in (7, 7, 8)]
    a, b, c = (r.result.signals for r in runs)
    np.testing.assert_array_equal(a["y_meas"], b["y_meas"])
    assert np.max(np.abs(a["y_meas"] - c["y_meas"])) > 1e-4
    n = a["y_meas"] - a["x1"]
    # the 0.01-s output grid hits the noise samples: the logged noise is the drawn sequence
    grid, samples = noise_samples(runs[0].cfg.scenario.noise, 5.0)
    np.testing.assert_allclose(n, samples[: len(n)], atol=1e-12)
    np.testing.assert_array_equal(a["y"], a["x1"])  # metrics track the true output
    m, t = runs[0].metrics, runs[0].result.t
    final = t >= 3 - 1e-12
    assert m["status"] == "ok"
    assert m["max_abs_s1_final"] == pytest.approx(np.max(np.abs(a["x1"] - a["yr"])[final]), rel=1e-12)
    assert m["max_abs_s1_final"] != pytest.approx(np.max(np.abs(a["y_meas"] - a["yr"])[final]), rel=1e-3)


@pytest.mark.parametrize("kind", ["hard", "smooth"])
def test_actuator_limit(kind):
    r = pipeline.execute(typed("controller=backstepping", "scenario=saturation", "scenario.actuator.limit=50",
                               f"scenario.actuator.kind={kind}"))
    s = r.result.signals
    assert np.max(np.abs(s["u"])) <= 50 + 1e-9
    assert np.max(np.abs(s["u_cmd"])) > 50
    expected = np.clip(s["u_cmd"], -50, 50) if kind == "hard" else 50 * np.tanh(s["u_cmd"] / 50)
    np.testing.assert_allclose(s["u"], expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("overrides, key", [
    (["scenario=disturbance", "scenario.disturbance.channel=base"], "scenario.disturbance.channel"),
    (["scenario=noise", "scenario.noise.std=-1"], "scenario.noise.std"),
    (["scenario=saturation", "scenario.actuator.limit=0"], "scenario.actuator.limit"),
    (["scenario=saturation", "scenario.actuator.kind=soft"], "scenario.actuator.kind"),
])
def test_invalid_realism_names_the_key(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        typed(*overrides)


QUANSER_VARIANTS = {
    "nn_dsc": ["controller=nn_dsc_quanser"],
    "backstepping_state": ["controller=backstepping", "controller.feedback=state"],
    "eso": ["controller=eso_quanser"],
}


@pytest.mark.slow
def test_quanser_preset_variants_match_the_experiment_file():
    """The options tested below are the ones conf/experiment/baselines_quanser.yaml ships, with their gains."""
    cfg = typed("+experiment=baselines_quanser")
    shipped = {v.label: list(v.overrides) for v in cfg.comparison.variants}
    for label, overrides in QUANSER_VARIANTS.items():
        assert shipped[label] == overrides
    nn = typed("+experiment=baselines_quanser", "controller=nn_dsc_quanser").controller
    assert (nn.nn_target, nn.c1, nn.c4, nn.tau3, nn.tuned_for) == ("residual", 10.0, 10.0, 0.01, "quanser_rotflex")
    eso = typed("+experiment=baselines_quanser", "controller=eso_quanser").controller
    assert (eso.omega0, eso.omegac) == (400.0, 10.0)


@pytest.mark.slow
@pytest.mark.parametrize("label", list(QUANSER_VARIANTS))
def test_every_controller_tracks_on_the_quanser_preset(label):
    cfg = typed("+experiment=baselines_quanser", *QUANSER_VARIANTS[label])
    assert cfg.plant.name == "quanser_rotflex" and 1.3 <= cfg.plant.K <= 1.6
    m = pipeline.execute(cfg).metrics
    assert m["status"] == "ok"
    assert m["max_abs_s1_final"] < 0.05  # the comparison's tracking tolerance, on a 0.5-rad sine
