"""Extension is one module + one YAML: a toy plant and controller registered from tests/, run end to end.

``tests.support.extension_plugin`` registers a rigid single link and a PD
law with gravity compensation without touching flexlab/; the YAML options
live in a temporary config folder on Hydra's search path.  They run through
the pipeline, the claims and the report, from Python and from the command
line, and the tracking error matches the closed form of the designed error
dynamics.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.claims import Verdict
from flexlab.config import ConfigError
from flexlab.system import resolve
from tests.support import ROOT
import tests.support.extension_plugin  # noqa: F401  (registers rigid_link and pd_gravity)

OPTIONS = {
    "plant/rigid.yaml": "defaults:\n  - rigid_link_schema\n  - _self_\nname: rigid\nI: 0.5\nMgL: 2.0\nx0: [0.3, 0.0]\n",
    "controller/pd_gravity.yaml": "defaults:\n  - pd_gravity_schema\n  - _self_\nkp: 25.0\nkd: 10.0\n",
}


@pytest.fixture(scope="module")
def user_conf(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user_conf")
    for name, text in OPTIONS.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    return folder


def compose(user_conf, *overrides):
    return config.to_typed(config.compose([f"hydra.searchpath=[file://{user_conf}]", *overrides]))


def test_toy_plant_and_controller_run_through_pipeline_claims_and_report(user_conf, tmp_path):
    cfg = compose(user_conf, "plant=rigid", "controller=pd_gravity")
    outcome = pipeline.execute(cfg)
    assert outcome.loop.state_names == ["q", "dq"] and outcome.loop.layout.estimator is None
    # Exact model: e = yr - q obeys e'' + 10 e' + 25 e = 0, e(0) = -0.3, e'(0) = 1 -> e = (-0.3 - 0.5 t) e^(-5t)
    t = outcome.result.t
    s1 = outcome.result.signals["y"] - outcome.result.signals["yr"]
    np.testing.assert_allclose(s1, (0.3 + 0.5 * t) * np.exp(-5 * t), atol=1e-7)
    claims = {c.id: c for c in outcome.claims}
    for k in ("P1", "P2a", "P2b", "P2c", "P5"):
        assert claims[k].verdict is Verdict.NOT_APPLICABLE, k
    assert claims["P3"].verdict is Verdict.HOLDS and claims["P4"].verdict is Verdict.HOLDS
    run = pipeline.write(outcome, tmp_path / "run")
    saved = {c["id"]: c["verdict"] for c in json.loads(run.claims.read_text())}
    assert saved["P1"] == "not applicable" and saved["P4"] == "holds"
    report = run.report.read_text()
    assert "Plant `rigid` (rigid_link" in report and "| P5 | not applicable |" in report
    assert (run.figures / "plant_states.png").exists()


@pytest.mark.slow
def test_toy_parts_refuse_the_built_in_ones_naming_both(user_conf):
    with pytest.raises(ConfigError, match="controller 'nn_dsc' does not support plant 'rigid'"):
        resolve(compose(user_conf, "plant=rigid"))
    with pytest.raises(ConfigError, match="controller 'pd_gravity' does not support plant 'paper'"):
        resolve(compose(user_conf, "controller=pd_gravity"))
    with pytest.raises(ConfigError, match=r"plant\.I = -1\.0 is invalid: must be > 0"):
        compose(user_conf, "plant=rigid", "controller=pd_gravity", "plant.I=-1")


@pytest.mark.slow
def test_toy_parts_run_from_the_command_line_as_a_plugin(user_conf, tmp_path):
    env = dict(os.environ, FLEXLAB_PLUGINS="tests.support.extension_plugin",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-m", "flexlab", f"hydra.searchpath=[file://{user_conf}]", "plant=rigid",
                           "controller=pd_gravity", "sim.T=2", "metrics.final_window_s=1", "run.figures=false",
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "P1=not applicable" in done.stdout and "P4=holds" in done.stdout
