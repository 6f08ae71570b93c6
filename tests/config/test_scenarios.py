"""The scenario group: each option's own keys, its values in the loop, and its refusals in one line."""

import subprocess
import sys

import numpy as np
import pytest

from flexlab import config
from flexlab.config import ConfigError
from flexlab.config.errors import one_line
from flexlab.sim import build_closed_loop
from flexlab.system import resolve
from tests.support import ROOT



def typed(*overrides):
    return config.to_typed(config.compose(list(overrides)))


def test_default_is_nominal_and_adds_nothing():
    loop = build_closed_loop(typed())
    assert loop.system.cfg.scenario.name == "nominal" and loop.sampling is None
    assert not any(k.startswith("scenario.") for k in loop.param_slices)


@pytest.mark.parametrize("overrides, key", [
    (["scenario=noise", "scenario.rate_hz=1000"], "scenario.rate_hz"),
    (["scenario=sampled", "scenario.noise.std=0.1"], "scenario.noise"),
    (["scenario=nominal", "scenario.actuator.limit=3"], "scenario.actuator"),
    (["plant.noise.std=1e-3"], "plant.noise"),  # the realism keys left the plant
])
def test_a_key_of_another_scenario_is_refused_naming_it(overrides, key):
    with pytest.raises(Exception) as err:
        typed(*overrides)
    line = one_line(err.value)
    assert line is not None and line.startswith(f"{key} is not a key of") and "\n" not in line


def test_scenario_numbers_are_runtime_parameters():
    loop = build_closed_loop(typed("scenario=disturbance"))
    assert loop.p0[loop.param("scenario.disturbance.amplitude")] == 0.5
    sat = build_closed_loop(typed("controller=eso", "scenario=saturation"))
    assert sat.p0[sat.param("scenario.actuator.limit")] == 20.0


def test_mismatch_scales_the_true_plant_and_keeps_the_design_model():
    loop = build_closed_loop(typed("scenario=mismatch", "scenario.scale.K=0.5"))
    assert loop.p0[loop.param("plant.K")] == 20.0 and loop.p0[loop.param("plant.nominal.K")] == 40.0
    assert loop.p0[loop.param("plant.MgL")] == 6.25 and loop.p0[loop.param("plant.nominal.MgL")] == 5.0
    assert loop.p0[loop.param("plant.I")] == 1.0  # a parameter the scenario does not name is matched
    arm = build_closed_loop(typed("+experiment=twolink", "scenario=mismatch", "~scenario.scale.K",
                                  "~scenario.scale.MgL", "+scenario.scale.k=1.1"))
    np.testing.assert_allclose(arm.p0[arm.param("plant.k")], [110.0, 110.0])
    np.testing.assert_allclose(arm.p0[arm.param("plant.nominal.k")], [100.0, 100.0])


@pytest.mark.parametrize("overrides, key, text", [
    (["+experiment=twolink", "scenario=mismatch"], "scenario.scale.K", "must name a parameter of plant 'twolink'"),
    (["scenario=mismatch", "scenario.scale.K=0"], "scenario.scale.K", "must be > 0"),
    (["scenario=sampled", "scenario.rate_hz=0.3"], "scenario.rate_hz",
     "highest frequency 0.1592 Hz (reference.omega = 1.0 rad/s)"),
    (["scenario=sampled", "scenario.rate_hz=250"], "scenario.rate_hz", "whole number"),
    (["scenario=sampled", "scenario.counts_per_rev=1"], "scenario.counts_per_rev", "integer >= 2"),
])
def test_scenario_refusals_name_the_key(overrides, key, text):
    with pytest.raises(ConfigError) as err:
        resolve(typed(*overrides))
    assert err.value.key == key and text in str(err.value)


def test_the_reference_frequency_check_follows_the_reference():
    resolve(typed("scenario=sampled", "scenario.rate_hz=0.5"))  # sin t: 0.159 Hz, Nyquist 0.318 Hz
    with pytest.raises(ConfigError, match=r"2π / reference.duration = 2π / 2 s"):
        resolve(typed("controller=nn_dsc", "reference=smooth_step", "scenario=sampled", "scenario.rate_hz=0.5",
                      "sim.dt=2"))
    with pytest.raises(ConfigError, match=r"largest of reference.omegas = \[0.5, 1.3, 2.1\]"):
        resolve(typed("reference=multisine", "scenario=sampled", "scenario.rate_hz=0.5", "sim.dt=2"))


@pytest.mark.slow
@pytest.mark.parametrize("overrides, text", [
    (["scenario=noise", "scenario.rate_hz=1000"], "scenario.rate_hz is not a key of NoiseScenario"),
    (["scenario=sampled", "scenario.rate_hz=0.2"], "the reference's highest frequency 0.1592 Hz"),
])
def test_cli_refuses_bad_scenario_input_in_one_line_with_exit_2(tmp_path, overrides, text):
    done = subprocess.run([sys.executable, "-m", "flexlab", *overrides, f"hydra.run.dir={tmp_path / 'run'}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], done.stderr
    assert not (tmp_path / "run" / "metrics.json").exists()
