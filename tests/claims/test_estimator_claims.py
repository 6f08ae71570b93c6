"""Claims judge the system in the loop: the estimator the controller uses, every state in its declared group."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flexlab.jobs.run import simulate as pipeline
from flexlab.claims import Verdict

from tests.support.configs import paper_config

OBSERVER_CLAIMS = ("P1", "P2a", "P2b", "P2c")


@pytest.fixture(scope="module")
def runs():
    variants = {"nn_dsc": [], "eso": ["controller=eso"], "state": ["controller=backstepping"],
                "observer": ["controller=backstepping", "controller.feedback=observer"]}
    return {k: pipeline.execute(paper_config(*v, "run.figures=false")) for k, v in variants.items()}


def verdicts(outcome):
    return {c.id: c for c in outcome.claims}


@pytest.mark.slow
def test_eso_on_the_paper_setup_reproduces_its_figures_and_judges_its_own_estimator(runs):
    eso = runs["eso"]
    assert eso.metrics["max_abs_s1_final"] == pytest.approx(0.02395, rel=1e-3)
    assert eso.metrics["max_abs_u"] == pytest.approx(21.0, rel=1e-3)
    assert eso.loop.state_names == ["x1", "x2", "x3", "x4", "zhat1", "zhat2", "zhat3", "zhat4", "zhat5"]
    c = verdicts(eso)
    # P1: the ESO's error matrix [-β | shift] with β from (s + 40)^5: all eigenvalues near -40
    assert c["P1"].verdict is Verdict.HOLDS and c["P1"].value == pytest.approx(-40.0, abs=0.1)
    assert np.allclose(c["P1"].evidence["char_poly"], np.poly([-40.0] * 5))
    for k in ("P2a", "P2b", "P2c"):
        assert c[k].verdict is Verdict.NOT_APPLICABLE and "extended state observer" in c[k].detail
    # P5 is about ẑ1..ẑ4 against q, q', q'', q''' (not the Luenberger observer, which is not in the loop)
    assert set(c["P5"].evidence["max_abs_final"]) == {"ez1", "ez2", "ez3", "ez4"}
    assert "ez1 = xi1 - zhat1" in c["P5"].check


def test_eso_targets_are_the_output_derivatives_along_the_loop(runs):
    """xi1..xi4 logged by the loop are q1, q1', q1'' and q1''' (here: against the plant's own equations)."""
    s = runs["eso"].result.signals
    I, J, K, MgL = 1.0, 1.0, 40.0, 5.0
    np.testing.assert_allclose(s["xi1"], s["x1"], atol=0)
    np.testing.assert_allclose(s["xi2"], s["x2"], atol=0)
    ddq = (-MgL * np.sin(s["x1"]) - K * (s["x1"] - s["x3"])) / I
    np.testing.assert_allclose(s["xi3"], ddq, atol=1e-9)
    dddq = (-MgL * np.cos(s["x1"]) * s["x2"] - K * (s["x2"] - s["x4"])) / I
    np.testing.assert_allclose(s["xi4"], dddq, atol=1e-8)


def test_state_feedback_has_no_estimator_claims(runs, tmp_path):
    state = runs["state"]
    c = verdicts(state)
    for k in (*OBSERVER_CLAIMS, "P5"):
        assert c[k].verdict is Verdict.NOT_APPLICABLE, k
    run = pipeline.write(state, tmp_path)
    saved = {x["id"]: x for x in json.loads(run.claims.read_text())}
    assert all(saved[k]["verdict"] == "not applicable" and saved[k]["value"] is None for k in (*OBSERVER_CLAIMS, "P5"))
    assert "| P2b | not applicable |" in run.report.read_text()


def test_observer_fed_controllers_get_the_luenberger_claims(runs):
    for key in ("nn_dsc", "observer"):
        c = verdicts(runs[key])
        assert c["P1"].verdict is Verdict.FAILS and c["P2b"].verdict is Verdict.HOLDS  # the paper's L
        assert set(c["P5"].evidence["max_abs_final"]) == {"e1", "e2", "e3", "e4"}


@pytest.mark.parametrize("key", ["nn_dsc", "eso", "state", "observer"])
def test_p3_bounds_every_state_of_the_loop_in_its_declared_group(runs, key):
    outcome = runs[key]
    p3 = verdicts(outcome)["P3"]
    covered = {name for names in p3.evidence["groups"].values() for name in names}
    assert covered == {*outcome.loop.state_names, *outcome.loop.layout.inputs}
    groups = {n: g for g, names in p3.evidence["groups"].items() for n in names}
    expected = {"x1": "states", "u": "input"}
    if key in ("nn_dsc", "observer"):
        expected["xhat2"] = "estimates"
    if key == "nn_dsc":
        expected.update(z3="filters", W_hat4="weights", theta_hat7="weights", eps2_hat="robust_terms")
    if key == "eso":
        expected.update(zhat3="estimates", zhat5="lumped")
    if key == "state":  # backstepping's error coordinates z1..z4 are signals, not states: nothing to bound
        assert covered == {"x1", "x2", "x3", "x4", "u"}
    for name, group in expected.items():
        assert groups[name] == group, name


def test_a_bound_on_the_eso_lumped_state_is_enforced(runs):
    """ẑ5 was in no P3 group before; now a bound below its sup refutes P3."""
    from flexlab.claims.run_claims import judge_boundedness
    import dataclasses

    eso = runs["eso"]
    sup = float(np.abs(eso.result.states[:, eso.loop.state_names.index("zhat5")]).max())
    cfg = dataclasses.replace(eso.cfg, claims=dataclasses.replace(
        eso.cfg.claims, signal_bounds={**eso.cfg.claims.signal_bounds, "lumped": sup / 2}))
    claim = judge_boundedness(cfg, eso.result, eso.loop.layout)
    assert claim.verdict is Verdict.FAILS and "zhat5" in claim.detail

