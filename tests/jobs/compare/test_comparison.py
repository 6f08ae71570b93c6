"""Comparison job and claims P6–P8: law sizes, verdict logic, the end-to-end job."""

import json
import math
import subprocess
import sys

import pytest

from flexlab import config
from flexlab.analysis.complexity import StepSize, law_sizes
from flexlab.claims.claim import Verdict
from flexlab.claims.comparison import p6_complexity, p7_superiority, p8_robustness
from flexlab.config.schema import ComparisonConfig, ComparisonVariant
from flexlab.config.validate import ConfigError
from flexlab.jobs.compare import comparison as compare, report as compare_report
from flexlab.runs import runfiles
from flexlab.system import resolve
from tests.support import ROOT


def sizes_of(controller):
    return law_sizes(config.to_typed(config.compose([f"controller={controller}"])))


def test_backstepping_law_grows_step_by_step_and_dsc_does_not():
    bs, dsc = sizes_of("backstepping"), sizes_of("nn_dsc")
    assert [s.step for s in bs] == [s.step for s in dsc] == ["alpha1", "alpha2", "alpha3", "u"]
    marginal = [s.marginal_ops for s in bs]
    assert all(b > a for a, b in zip(marginal, marginal[1:]))
    assert all(b > a for a, b in zip([s.ops for s in bs], [s.ops for s in bs][1:]))
    assert all(b > a for a, b in zip([s.raw_ops for s in bs], [s.raw_ops for s in bs][1:]))
    assert all(b > a for a, b in zip([s.nodes for s in bs], [s.nodes for s in bs][1:]))
    d = [s.marginal_ops for s in dsc]
    assert d[-1] <= max(d[:-1])
    claim = p6_complexity(dsc, bs)
    assert claim.verdict is Verdict.HOLDS
    assert claim.value["backstepping_marginal_ops"] == marginal


def test_law_size_counts_a_known_expression():
    """α1 = ẏr - k1 (x1 - yr) with yr = sin t: cos, sin, sub, mul, sub = 5 operations."""
    assert sizes_of("backstepping")[0] == StepSize("alpha1", nodes=8, ops=5, raw_ops=5, marginal_ops=5)


def _sizes(marginal):
    return [StepSize(f"s{i}", 0, m, m, m) for i, m in enumerate(marginal)]


def test_p6_fails_when_dsc_grows_or_backstepping_does_not():
    assert p6_complexity(_sizes([5, 10, 20, 40]), _sizes([5, 14, 25, 28])).verdict is Verdict.FAILS
    assert p6_complexity(_sizes([5, 80, 8, 26]), _sizes([5, 14, 14, 28])).verdict is Verdict.FAILS
    assert p6_complexity(None, _sizes([5, 14, 25, 28])).verdict is Verdict.INCONCLUSIVE


def test_p7_verdicts_follow_the_tracking_metrics():
    ours = {"max_abs_s1_final": 0.1, "rms_s1_final": 0.05, "max_abs_u": 15, "control_energy": 200}
    metrics = {"ours": ours,
               "worse": {"max_abs_s1_final": 0.2, "rms_s1_final": 0.1, "max_abs_u": 5, "control_energy": 50},
               "better": {"max_abs_s1_final": 0.01, "rms_s1_final": 0.02, "max_abs_u": 50, "control_energy": 900},
               "split": {"max_abs_s1_final": 0.05, "rms_s1_final": 0.2, "max_abs_u": 15, "control_energy": 200},
               "diverged": {"max_abs_s1_final": None, "rms_s1_final": None, "max_abs_u": 1e4, "control_energy": None}}
    claims = {c.statement.split(" vs ")[1]: c for c in p7_superiority("ours", metrics)}
    assert claims["worse"].verdict is Verdict.HOLDS
    assert claims["better"].verdict is Verdict.FAILS
    assert claims["split"].verdict is Verdict.INCONCLUSIVE
    assert claims["diverged"].verdict is Verdict.HOLDS
    assert claims["better"].value["max_abs_s1_final"]["winner"] == "better"
    assert claims["worse"].value["max_abs_u"]["winner"] == "worse"  # effort is reported, not judged
    assert "baseline/ours = 0.1" in claims["better"].detail


def test_p8_lists_where_the_tolerance_holds():
    rows = [{"label": "ours", "param": "K", "mismatch": m, "status": st, "max_abs_s1_final": v}
            for m, st, v in [(-0.2, "diverged", math.nan), (0.0, "ok", 0.01), (0.2, "ok", 0.08)]]
    rows.append({"label": "other", "param": "K", "mismatch": 0.0, "status": "ok", "max_abs_s1_final": 0.01})
    claim = p8_robustness("ours", rows, tolerance=0.05)
    assert claim.verdict is Verdict.FAILS
    assert claim.value == {"within": 1, "points": 3, "lost": 1, "worst_finished": 0.08}
    assert "K +0%" in claim.detail and "K -20% (diverged" in claim.detail and "other 1/1" in claim.detail
    assert p8_robustness("ours", [r for r in rows if r["max_abs_s1_final"] == 0.01], 0.05).verdict is Verdict.HOLDS


def variant_configs(*extra):
    labels = {"nn_dsc": ["controller=nn_dsc"], "backstepping_state": ["controller=backstepping"],
              "eso": ["controller=eso"]}
    return {label: config.to_typed(config.compose([*o, *extra])) for label, o in labels.items()}


@pytest.mark.slow
def test_comparison_job_end_to_end(tmp_path):
    settings = ComparisonConfig(variants=[ComparisonVariant(label=l) for l in ("nn_dsc", "backstepping_state", "eso")],
                                mismatch=[-0.1, 0.2], mismatch_params=["K"])
    comparison = compare.run(settings, variant_configs("run.figures=false"))
    assert comparison.claimed == "nn_dsc"
    grid = comparison.robustness
    assert len(grid) == 3 * 3  # per controller: nominal + 2 mismatches
    nominal = next(r for r in grid if r["label"] == "eso" and r["mismatch"] == 0.0)
    assert nominal["max_abs_s1_final"] == comparison.outcomes["eso"].metrics["max_abs_s1_final"]
    shifted = next(r for r in grid if r["label"] == "eso" and r["mismatch"] == 0.2)
    assert shifted["true_value"] == pytest.approx(48.0)
    assert shifted["max_abs_s1_final"] != pytest.approx(nominal["max_abs_s1_final"], rel=1e-6)
    assert [c.id for c in comparison.claims] == ["P6", "P7a", "P7b", "P8"]

    out = compare_report.write(comparison, tmp_path / "job")
    summary = runfiles.read_json(out.summary)
    assert summary["metrics"]["backstepping_state"]["est_e1_final"] is None
    assert summary["metrics"]["eso"]["est_e1_final"] < 1e-3
    assert (out.variant("eso").metrics).exists()
    for name in ("tracking_error.png", "control_input.png", "robustness.png"):
        assert (out.figures / name).exists()
    report = out.report.read_text()
    for text in ("## Metrics", "## Claims", "## P6", "## P8", "backstepping_state", "∫u² dt"):
        assert text in report


def test_a_variant_with_too_short_a_reference_is_refused_before_running():
    configs = variant_configs("reference=smooth_step", "reference.continuity=2")
    settings = ComparisonConfig(variants=[ComparisonVariant(label=l) for l in configs])
    with pytest.raises(ConfigError, match="comparison variant 'backstepping_state': reference.kind"):
        compare.run(settings, configs)


@pytest.mark.parametrize("overrides, key", [
    (["comparison.variants=[{label: a}]"], "comparison.variants"),
    (["comparison.variants=[{label: 'a b'},{label: c}]"], r"comparison.variants\[0\].label"),
    (["comparison.mismatch=[-1.0]"], "comparison.mismatch"),
    (["comparison.mismatch_params=[L]"], "comparison.mismatch_params"),
])
def test_invalid_comparison_settings_name_the_key(overrides, key):
    with pytest.raises(ConfigError, match=key):
        resolve(config.to_typed(config.compose(["+experiment=baselines", *overrides])))


@pytest.mark.slow
def test_cli_runs_the_baselines_experiment(tmp_path):
    """``python -m flexlab +experiment=baselines``: variants composed inside the Hydra app; no publishing
    unless asked (run.publish=true)."""
    cmd = [sys.executable, "-m", "flexlab", "+experiment=baselines", "comparison.mismatch=[0.1]",
           "comparison.mismatch_params=[MgL]", f"comparison.publish_dir={tmp_path / 'pub'}", "run.figures=false",
           f"hydra.run.dir={tmp_path / 'run'}"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "P6 holds" in done.stdout
    summary = json.loads((tmp_path / "run" / runfiles.COMPARISON).read_text())
    assert list(summary["metrics"]) == ["nn_dsc", "backstepping_state", "eso", "backstepping_observer"]
    assert summary["metrics"]["eso"]["max_abs_s1_final"] == pytest.approx(0.024, rel=0.05)
    assert (tmp_path / "run" / runfiles.REPORT).exists() and not (tmp_path / "pub").exists()


@pytest.mark.slow
def test_cli_refuses_an_order_mismatch_before_running(tmp_path):
    cmd = [sys.executable, "-m", "flexlab", "controller=eso", "reference=smooth_step", "reference.continuity=3",
           f"hydra.run.dir={tmp_path / 'run'}"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "reference.kind = 'smooth_step' is invalid" in done.stderr and "needs order 4" in done.stderr
    assert not (tmp_path / "run" / runfiles.METRICS).exists()
