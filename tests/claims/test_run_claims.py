"""P2c–P5 on simulated runs, the run folder's claims.json/report, and certify mode."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from flexlab import config as C
from flexlab.claims import Verdict
from flexlab.claims.observer import analyse_observer, judge_decay
from flexlab.claims.run_claims import growth, judge_boundedness, judge_estimation, judge_tracking, settling_time
from flexlab.jobs.run import certify
from flexlab.jobs.run import simulate as pipeline
from flexlab.runs import runfiles
from flexlab.sim.result import Status
from tests.support import ROOT

REQUIRED_KEYS = {"id", "statement", "verdict", "value", "threshold", "detail"}


def typed(*overrides):
    return C.to_typed(C.compose(["+experiment=paper", "run.figures=false", *overrides]))


def by_id(claims):
    return {c.id: c for c in claims}


def layout_of(outcome):
    return outcome.loop.layout


def with_claims(cfg, **changes):
    return dataclasses.replace(cfg, claims=dataclasses.replace(cfg.claims, **changes))


@pytest.fixture(scope="module")
def paper():
    return pipeline.execute(typed())


def test_paper_run_verdicts(paper):
    claims = by_id(paper.claims)
    assert [c.id for c in paper.claims] == ["P1", "P2a", "P2b", "P2c", "P3", "P4", "P5"]
    assert claims["P1"].verdict is Verdict.FAILS
    assert claims["P2b"].verdict is Verdict.HOLDS
    # the simulated error decays faster than the certified rate
    assert claims["P2c"].verdict is Verdict.HOLDS and claims["P2c"].value >= claims["P2b"].value
    assert claims["P4"].value == pytest.approx(paper.metrics["max_abs_s1_final"])
    assert claims["P4"].verdict is Verdict.FAILS  # 0.108 rad > 0.05 rad
    assert claims["P5"].verdict is Verdict.HOLDS
    # ε̂2 keeps rising (σ-modification acts on a ~500-s time scale): 20 s cannot show boundedness
    assert claims["P3"].verdict is Verdict.INCONCLUSIVE and "eps2_hat" in claims["P3"].detail


def test_P4_P5_do_not_flip_when_tolerances_are_tightened_tenfold(paper):
    base = paper.cfg.sim
    tight = pipeline.execute(typed(f"sim.rtol={base.rtol / 10}", f"sim.atol={base.atol / 10}"))
    for k in ("P4", "P5", "P2c", "P3"):
        assert by_id(tight.claims)[k].verdict is by_id(paper.claims)[k].verdict
    assert by_id(tight.claims)["P4"].value == pytest.approx(by_id(paper.claims)["P4"].value, rel=1e-5)


@pytest.mark.slow
def test_diverged_run_fails_P3_with_the_time():
    out = pipeline.execute(typed("controller.tau3=0.01", "controller.tau4=0.01"))
    assert out.result.status.value == "diverged"
    assert 0 < out.result.t_stop < 1.0  # the time itself is cross-checked in test_divergence.py
    claims = by_id(out.claims)
    assert claims["P3"].verdict is Verdict.FAILS
    assert f"t = {out.result.t_stop:.4g} s" in claims["P3"].detail
    assert claims["P4"].verdict is Verdict.FAILS and claims["P5"].verdict is Verdict.FAILS
    # E leaves the box after 0.13 s, while its fit already grows: too little data for a decay rate
    assert claims["P2c"].verdict is Verdict.INCONCLUSIVE and "too little data" in claims["P2c"].detail
    assert claims["P2c"].evidence["fitted_rate"] < 0


def test_tracking_verdict_follows_the_tolerance(paper):
    measured = paper.metrics["max_abs_s1_final"]
    below = judge_tracking(with_claims(paper.cfg, tracking_tol=measured * 0.99), paper.result, paper.metrics, layout_of(paper))
    above = judge_tracking(with_claims(paper.cfg, tracking_tol=measured * 1.01), paper.result, paper.metrics, layout_of(paper))
    assert below.verdict is Verdict.FAILS and above.verdict is Verdict.HOLDS
    t_settle = above.evidence["settling_time"]
    s1 = np.abs(paper.result.signals["y"] - paper.result.signals["yr"])
    assert np.all(s1[paper.result.t >= t_settle] <= measured * 1.01)
    assert s1[paper.result.t < t_settle][-1] > measured * 1.01


def test_estimation_verdict_follows_the_tolerance(paper):
    worst = max(paper.metrics[f"max_abs_e{i}_final"] for i in range(1, 5))
    assert judge_estimation(with_claims(paper.cfg, estimation_tol=worst / 2), paper.result,
                            paper.metrics, layout_of(paper)).verdict is Verdict.FAILS
    assert judge_estimation(with_claims(paper.cfg, estimation_tol=worst * 2), paper.result,
                            paper.metrics, layout_of(paper)).verdict is Verdict.HOLDS


def test_boundedness_verdict_follows_bounds_and_growth_tolerance(paper):
    max_u = float(np.abs(paper.result.signals["u"]).max())
    bounds = dict(paper.cfg.claims.signal_bounds, input=max_u * 0.9)
    tight = judge_boundedness(with_claims(paper.cfg, signal_bounds=bounds), paper.result, layout_of(paper))
    assert tight.verdict is Verdict.FAILS and "sup|u|" in tight.detail
    growth_seen = max(g for g in judge_boundedness(paper.cfg, paper.result, layout_of(paper)).evidence["growth"].values()
                      if g is not None)
    relaxed = judge_boundedness(with_claims(paper.cfg, growth_tol=growth_seen * 1.01), paper.result, layout_of(paper))
    assert relaxed.verdict is Verdict.HOLDS


def test_a_solver_failure_refutes_boundedness_only_if_a_bound_was_crossed_before(paper):
    stopped = dataclasses.replace(paper.result, status=Status.FAILED, t_stop=20.0, message="CV_TOO_MUCH_WORK")
    assert judge_boundedness(paper.cfg, stopped, layout_of(paper)).verdict is Verdict.INCONCLUSIVE
    bounds = dict(paper.cfg.claims.signal_bounds, input=1.0)
    crossed = judge_boundedness(with_claims(paper.cfg, signal_bounds=bounds), stopped, layout_of(paper))
    assert crossed.verdict is Verdict.FAILS and "CV_TOO_MUCH_WORK" in crossed.detail


@pytest.mark.parametrize("overrides", [[], ["controller=eso"], ["controller=backstepping"], ["scenario=sampled_1khz"],
                                       ["scenario=noise"], ["plant=twolink", "controller=eso_twolink", "reference=sine_twolink"]])
def test_P3_measures_states_on_their_columns_which_are_the_signals_of_their_names(overrides):
    """P3 reads a state's sup off the integrated states (one pass over all columns); a logged signal
    with a state's name is that very column, so the measurement is the one the signal gives."""
    from flexlab.claims.run_claims import finite_sup, sups_over_bounds

    cfg = typed("sim.T=3", "metrics.final_window_s=1", "claims.growth_window_s=1", *overrides)
    outcome = pipeline.execute(cfg)
    result, layout = outcome.result, layout_of(outcome)
    shared = set(result.signals) & set(result.state_names)
    assert shared  # the loop logs some of its states
    for name in shared:
        assert np.array_equal(result.signals[name], result.states[:, result.state_names.index(name)])
    _, sups, ratios = sups_over_bounds(result, layout, cfg.claims.signal_bounds)
    assert set(sups) == {s.name for s in layout.states} | set(layout.inputs)
    for s in layout.states:  # column by column, one state at a time
        assert sups[s.name] == finite_sup(result.states[:, result.state_names.index(s.name)])
        assert ratios[s.name] == sups[s.name] / cfg.claims.signal_bounds[s.group]
    for name in layout.inputs:
        assert sups[name] == finite_sup(result.signals[name])


def test_growth_of_a_periodic_and_of_a_growing_signal():
    t = np.linspace(0, 30, 3001)
    window = 2 * np.pi
    assert abs(growth(np.sin(t), t, window, 1e-6)) < 1e-3
    rising = growth((1 + 0.05 * t) * np.sin(t), t, window, 1e-6)
    assert rising == pytest.approx((1 + 0.05 * 30) / (1 + 0.05 * (30 - window)) - 1, rel=0.05)
    assert growth(np.sin(t[:100]), t[:100], window, 1e-6) is None  # shorter than two windows


def test_settling_time():
    t = np.arange(6.0)
    assert settling_time(t, np.array([3, 2, 0.5, 2, 0.1, 0.1]), 1.0) == 4.0
    assert settling_time(t, np.zeros(6), 1.0) == 0.0
    assert settling_time(t, np.array([0, 0, 0, 0, 0, 5.0]), 1.0) is None


def test_decay_check_refutes_a_too_fast_certificate(paper):
    a = analyse_observer(paper.cfg)
    honest = judge_decay(paper.cfg, a, paper.result, layout_of(paper), paper.loop.system.plant.true_values())
    boasting = dataclasses.replace(a, lmi=dataclasses.replace(a.lmi, alpha=2 * honest.value))
    claim = judge_decay(paper.cfg, boasting, paper.result, layout_of(paper), paper.loop.system.plant.true_values())
    assert honest.verdict is Verdict.HOLDS and claim.verdict is Verdict.FAILS


def test_decay_check_is_inconclusive_with_model_mismatch():
    out = pipeline.execute(typed("plant.nominal.K=36"))
    p2c = by_id(out.claims)["P2c"]
    assert p2c.verdict is Verdict.INCONCLUSIVE and "forcing term" in p2c.detail


def test_run_folder_has_claims_json_and_report_opens_with_verdicts(paper, tmp_path):
    run = pipeline.write(paper, tmp_path / "run")
    claims = runfiles.read_json(run.claims)
    assert [c["id"] for c in claims] == [c.id for c in paper.claims]
    assert all(REQUIRED_KEYS <= set(c) for c in claims)
    assert claims[0]["verdict"] == "fails" and claims[0]["value"] == pytest.approx(0.8534, abs=1e-3)
    report = run.report.read_text(encoding="utf-8")
    first_table = report.index("| claim | verdict | value | threshold | robustness | detail |")
    assert first_table < report.index("## Metrics")
    assert "A is **not** Hurwitz" in report and "both vertices of the Jacobian segment" in report


def test_certify_mode_judges_the_design_only(tmp_path):
    cfg = C.to_typed(C.compose(["+experiment=observer_check", "observer.gain=placed"]))
    assert cfg.run.mode == "certify"
    out = certify.certify(cfg)
    assert [c.id for c in out.claims] == ["P1", "P2a", "P2b"]
    run = certify.write_certificate(out, tmp_path)
    assert json.loads(run.claims.read_text())[0]["verdict"] == "holds"
    assert "| claim | verdict | value | threshold | detail |" in run.report.read_text(encoding="utf-8")
    assert not run.timeseries.exists()


@pytest.mark.slow
def test_observer_check_command_writes_claims_without_simulating(tmp_path):
    folder = tmp_path / "oc"
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=observer_check", f"hydra.run.dir={folder}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "P1=fails P2a=fails P2b=holds" in done.stdout
    assert {c["id"] for c in json.loads((folder / runfiles.CLAIMS).read_text())} == {"P1", "P2a", "P2b"}
    assert not (folder / runfiles.TIMESERIES).exists()


@pytest.mark.parametrize("override, key", [
    ("claims.tracking_tol=0", "claims.tracking_tol"),
    ("claims.signal_bounds.input=-1", "claims.signal_bounds"),
    ("claims.box_lower=[4,-1,-1,-1]", "claims.box_upper"),
    ("observer.gain=design", "observer.gain"),
    ("observer.poles=[-1,-1,-2,-3]", "observer.poles"),
    ("run.mode=fast", "run.mode"),
    ("claims.lmi_solver=MOSEK", "claims.lmi_solver"),
])
def test_invalid_claims_config_names_the_key(override, key):
    with pytest.raises(C.ConfigError) as err:
        typed(override)
    assert err.value.key == key


def test_nan_in_claims_config_is_rejected():
    with pytest.raises(C.ConfigError):
        typed("claims.estimation_tol=nan")


TUNED_ESO_NOISE = ["controller=eso", "controller.omega0=293.873", "controller.omegac=5.21612", "scenario=noise",
                   "sim.T=1", "metrics.final_window_s=0.5"]


def test_p3_says_an_estimate_is_unbounded_not_the_plant():
    """The tuned ESO under noise: its lumped estimate passes 1e4 while the plant tracks.  Stopped there (a
    lumped divergence bound of 1e4), or run on (the defaults) with the estimate beyond P3's bound, P3 fails
    *because the estimate is unbounded*, and says the plant's states stayed within theirs."""
    stopped = pipeline.execute(typed(*TUNED_ESO_NOISE, "sim.divergence_bounds.lumped=1e4"))
    p3 = by_id(stopped.claims)["P3"]
    assert stopped.metrics["status"] == "diverged" and p3.verdict is Verdict.FAILS
    assert p3.detail.startswith("lumped-term estimate unbounded while the plant's states stayed within their "
                                "bounds: the run diverged at t = 0.01 s (lumped-term estimate zhat5 exceeded 1e4")
    # Run on: the plant's motor velocity passes P3's 50 too (141 rad/s); with room for it and the input, the
    # estimates alone are beyond their P3 bounds.
    ran_on = pipeline.execute(typed(*TUNED_ESO_NOISE, "claims.signal_bounds.states=1e3", "claims.signal_bounds.input=1e5"))
    p3 = by_id(ran_on.claims)["P3"]
    assert ran_on.metrics["status"] == "ok" and p3.verdict is Verdict.FAILS
    assert p3.detail.startswith("estimate and lumped-term estimate unbounded while the plant's states stayed "
                                "within their bounds: beyond their bounds: ")
    assert "sup|zhat5|" in p3.detail and "sup|x" not in p3.detail
    plant_too = by_id(pipeline.execute(typed(*TUNED_ESO_NOISE)).claims)["P3"]
    assert plant_too.verdict is Verdict.FAILS and plant_too.detail.startswith("beyond their bounds: sup|x4| = ")


@pytest.mark.slow
def test_p3_of_a_plant_that_runs_away_says_unbounded():
    outcome = pipeline.execute(typed("controller.tau2=0.01", "controller.tau3=0.01", "controller.tau4=0.01"))
    p3 = by_id(outcome.claims)["P3"]
    assert p3.verdict is Verdict.FAILS and p3.detail.startswith("unbounded: the run diverged at t = ")
    assert "(plant state x4 exceeded 1e4 at t = " in p3.detail
