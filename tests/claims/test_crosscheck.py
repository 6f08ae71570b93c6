"""sim.crosscheck: the run repeated by a second integrator 100 x tighter; metrics compared, fragile verdicts shown."""

from __future__ import annotations

import dataclasses
import types

import pytest

from flexlab.jobs.compare import comparison as compare
from flexlab.jobs.compare import report as compare_report
from flexlab import config
from flexlab.jobs.run import simulate as pipeline
from flexlab.runs import runfiles
from flexlab.claims.crosscheck import agree, crosscheck_sim, relative_difference
from flexlab.config.schema import ComparisonConfig, ComparisonVariant
from flexlab.config.validate import ConfigError
from flexlab.jobs.sweep.aggregate import sweep_table
from tests.support.sweep import flexlab

SHORT = ["+experiment=paper", "sim.T=6", "metrics.final_window_s=2", "claims.growth_window_s=2", "run.figures=false"]


def typed(*overrides):
    return config.to_typed(config.compose([*SHORT, *overrides]))


def test_off_by_default_and_claims_json_unchanged(tmp_path):
    outcome = pipeline.execute(typed())
    assert outcome.crosscheck is None and all(c.crosscheck is None for c in outcome.claims)
    run = pipeline.write(outcome, tmp_path / "run")
    assert not run.crosscheck.exists()
    assert all("fragile" not in c and "crosscheck" not in c for c in runfiles.read_json(run.claims))
    assert "## Cross-check" not in run.report.read_text()


def test_a_second_integrator_tighter_agrees_on_every_headline_metric(tmp_path):
    cfg = typed("sim.crosscheck=bdf")
    second = crosscheck_sim(cfg.sim)
    assert (second.integrator, second.rtol, second.atol) == ("bdf", cfg.sim.rtol / 100, cfg.sim.atol / 100)
    outcome = pipeline.execute(cfg)
    cc = outcome.crosscheck
    assert [m["metric"] for m in cc.metrics] == ["max_abs_s1_final", "rms_s1_final", "max_abs_u",
                                                 "max_abs_e1_final", "max_abs_e2_final", "max_abs_e3_final",
                                                 "max_abs_e4_final"]
    for m in cc.metrics:
        assert m["value"] == outcome.metrics[m["metric"]]
        assert m["agree"] and 0 < m["rel_diff"] <= 1e-4  # two integrators never agree to the last bit
    assert not cc.fragile and all(c.crosscheck["verdict"] == c.verdict.value for c in outcome.claims)
    run = pipeline.write(outcome, tmp_path / "run")
    stored = runfiles.read_json(run.claims)
    assert all(c["fragile"] is False and c["crosscheck"]["integrator"] == "bdf" for c in stored)
    assert runfiles.read_json(run.crosscheck)["disagreeing_metrics"] == []
    text = run.report.read_text()
    assert "## Cross-check" in text and "| max_abs_s1_final | " in text and "fragile claims: none" in text


@pytest.mark.slow
def test_a_verdict_that_hangs_on_the_numerics_is_fragile(tmp_path):
    """P4's tolerance set between the two integrators' max|s1|: one verdict holds, the other fails."""
    plain = pipeline.execute(typed())
    tight = pipeline.execute(dataclasses.replace(plain.cfg, sim=crosscheck_sim(typed("sim.crosscheck=bdf").sim)))
    a, b = plain.metrics["max_abs_s1_final"], tight.metrics["max_abs_s1_final"]
    assert a != b
    outcome = pipeline.execute(typed("sim.crosscheck=bdf", f"claims.tracking_tol={(a + b) / 2!r}"))
    p4 = next(c for c in outcome.claims if c.id == "P4")
    assert p4.fragile and {p4.verdict.value, p4.crosscheck["verdict"]} == {"holds", "fails"}
    assert p4.value == a and p4.crosscheck["value"] == b
    assert outcome.crosscheck.fragile == ["P4"]
    assert all(not c.fragile for c in outcome.claims if c.id != "P4")
    run = pipeline.write(outcome, tmp_path / "run")
    stored = {c["id"]: c for c in runfiles.read_json(run.claims)}
    assert stored["P4"]["fragile"] is True and stored["P4"]["crosscheck"]["value"] == b
    row = next(line for line in run.report.read_text().splitlines() if line.startswith("| P4 | "))
    assert "**fragile**" in row and "with bdf rtol 1e-11" in row


def test_a_second_run_whose_solver_gives_up_leaves_verdicts_unconfirmed_not_fragile(tmp_path):
    """200 steps per 1-s chunk suffice for cvodes at rtol 1e-9, not for bdf at 1e-11: the second run
    fails before the final window, so P4 and P5 (judged there) are unconfirmed, not contradicted."""
    outcome = pipeline.execute(typed("sim.crosscheck=bdf", "sim.max_num_steps=200"))
    cc = outcome.crosscheck
    assert outcome.result.status.value == "ok" and cc.status == "failed"
    assert cc.fragile == [] and cc.unconfirmed == ["P4", "P5"]
    p4 = next(c for c in outcome.claims if c.id == "P4")
    assert p4.unconfirmed and not p4.fragile and p4.crosscheck["verdict"] == "inconclusive"
    run = pipeline.write(outcome, tmp_path / "run")
    assert runfiles.read_json(run.crosscheck)["unconfirmed_claims"] == ["P4", "P5"]
    row = next(line for line in run.report.read_text().splitlines() if line.startswith("| P4 | "))
    assert "*unconfirmed*: bdf rtol 1e-11 failed" in row


def test_metrics_agree_relatively_or_below_the_absolute_floor():
    assert agree(1e-13, 3e-13, 1e-4, 1e-8)  # rounding-level errors of an exact observer
    assert agree(1.0, 1.00005, 1e-4, 1e-8) and not agree(1.0, 1.001, 1e-4, 1e-8)
    assert not agree(1e-6, 3e-6, 1e-4, 1e-8)  # above the floor, relatively far apart
    assert agree(None, float("nan"), 1e-4, 1e-8) and not agree(None, 1.0, 1e-4, 1e-8)


@pytest.mark.slow
def test_every_variant_of_a_comparison_is_cross_checked(tmp_path):
    labels = {"nn_dsc": ["controller=nn_dsc"], "eso": ["controller=eso"]}
    configs = {label: typed(*o, "sim.crosscheck=bdf") for label, o in labels.items()}
    settings = ComparisonConfig(variants=[ComparisonVariant(label=label) for label in labels], mismatch=[0.1],
                                mismatch_params=["K"])
    comparison = compare.run(settings, configs)
    out = compare_report.write(comparison, tmp_path / "job")
    for label, outcome in comparison.outcomes.items():
        assert outcome.crosscheck is not None and not outcome.crosscheck.disagreeing
        assert "## Cross-check" in out.variant(label).report.read_text()
        assert runfiles.RunFolder(out.variant(label).root).crosscheck.exists()
    assert comparison.outcomes["eso"].crosscheck.metrics[3]["metric"] == "max_abs_ez1_final"
    p7 = next(c for c in comparison.claims if c.id == "P7a")
    assert p7.crosscheck["integrator"] == "bdf" and p7.crosscheck["verdict"] == p7.verdict.value and not p7.fragile
    text = out.report.read_text()
    assert "## Cross-check" in text and "P7 is judged again on the repeated runs: fragile none" in text
    assert "| eso | ok | none | none | none |" in text
    assert set(runfiles.read_json(out.summary)["crosscheck"]) == {"nn_dsc", "eso"}


@pytest.mark.slow
def test_a_p7_verdict_the_second_runs_reverse_is_fragile():
    """P7 judged on each variant's cross-check run: the winner changes, so the verdict is fragile."""
    def outcome(first, second):
        metrics = {"status": "ok", "max_abs_s1_final": first, "rms_s1_final": first, "max_abs_u": 1.0,
                   "control_energy": 1.0}
        cfg = typed("sim.crosscheck=bdf")
        tighter = crosscheck_sim(cfg.sim)  # the second run's tolerances, which give its accuracy floor
        rows = [{"metric": m, "value": first, "crosscheck": second} for m in ("max_abs_s1_final", "rms_s1_final")]
        cc = types.SimpleNamespace(status="ok", rtol=tighter.rtol, atol=tighter.atol, metrics=rows,
                                   second_metrics={**metrics, "max_abs_s1_final": second, "rms_s1_final": second})
        return types.SimpleNamespace(metrics=metrics, crosscheck=cc, cfg=cfg)

    # the two runs differ by 2e-5: above the accuracy floors (10 x that), yet enough to reverse the order
    claims = compare.crosschecked_p7("ours", {"ours": outcome(0.01, 0.01002), "theirs": outcome(0.01001, 0.01001)})
    assert [c.id for c in claims] == ["P7a"]
    assert claims[0].verdict.value == "holds" and claims[0].crosscheck["verdict"] == "fails" and claims[0].fragile
    plain = compare.crosschecked_p7("ours", {"ours": outcome(0.01, 0.01), "theirs": outcome(0.011, 0.011)})
    assert not plain[0].fragile and plain[0].crosscheck["verdict"] == "holds"


@pytest.mark.slow
def test_relative_difference_and_bad_values():
    assert relative_difference(2.0, 1.0) == 0.5 and relative_difference(0.0, 0.0) == 0.0
    assert relative_difference(None, 1.0) is None and relative_difference(float("nan"), 1.0) is None
    with pytest.raises(ConfigError, match=r"sim.crosscheck = 'lsoda' is invalid: must be null or one of"):
        typed("sim.crosscheck=lsoda")
    with pytest.raises(ConfigError, match=r"sim.crosscheck = 'bdf' is invalid: must be null, cvodes or idas"):
        typed("sim.crosscheck=bdf", "sim.compile=never")
    with pytest.raises(ConfigError, match=r"sim.crosscheck = 'bdf' is invalid: must be null in a Monte Carlo job"):
        config.to_typed(config.compose(["+experiment=montecarlo", "sim.crosscheck=bdf"]))


@pytest.mark.slow
def test_a_sweep_lists_the_jobs_whose_verdicts_are_fragile(tmp_path):
    """Two jobs, both cross-checked: one P4 tolerance far from max|s1|, one between the two integrators' values."""

    plain = pipeline.execute(typed())
    tight = pipeline.execute(dataclasses.replace(plain.cfg, sim=crosscheck_sim(typed("sim.crosscheck=bdf").sim)))
    middle = (plain.metrics["max_abs_s1_final"] + tight.metrics["max_abs_s1_final"]) / 2
    sweep = tmp_path / "sweep"
    flexlab("-m", *SHORT, "sim.crosscheck=bdf", f"claims.tracking_tol=0.5,{middle!r}", f"hydra.sweep.dir={sweep}",
            cwd=tmp_path)
    frame = sweep_table(sweep).frame.set_index("job")
    assert list(frame["crosscheck_fragile"]) == ["", "P4"]
    assert list(frame["crosscheck_unconfirmed"]) == ["", ""]
    text = (sweep / runfiles.REPORT).read_text()
    assert "## Cross-check" in text and "2 of 2 jobs were repeated" in text and "Fragile verdicts: job 1: P4." in text
