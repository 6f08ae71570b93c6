"""A comparison across scenarios: each scenario a full comparison, who wins where, tuned gains from a file."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from tests.support import ROOT

SMALL = ["+experiment=scenarios", "sim.T=2", "metrics.final_window_s=1", "comparison.mismatch=[]",
         "comparison.scenarios=[nominal,saturation,sampled_200hz]",
         "comparison.variants=[{label: nn_dsc, overrides: ['controller=nn_dsc']}, {label: eso, overrides: ['controller=eso']}]"]


BUDGET = 15.0  # the ESO at its option's gains peaks at 21 N m: outside it; nn_dsc's gains count as tuned to it


def flexlab(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "flexlab", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenarios")
    gains = folder / "gains.yaml"
    gains.write_text(yaml.safe_dump({"nn_dsc": {"controller.c1": 6.0, "controller.tau3": 2.5}}))
    done = flexlab(*SMALL, f"comparison.tuned_gains={gains}", f"comparison.budget={BUDGET}",
                   f"hydra.run.dir={folder / 'run'}")
    assert done.returncode == 0, done.stderr
    return folder / "run"


@pytest.mark.slow
def test_each_scenario_is_a_whole_comparison_with_its_own_scenario(job):
    for name in ("nominal", "saturation", "sampled_200hz"):
        summary = json.loads((job / "scenarios" / name / "comparison.json").read_text())
        assert set(summary["metrics"]) == {"nn_dsc", "eso"}
        assert {c["id"] for c in summary["claims"]} >= {"P6", "P7a", "P8"}
        saved = yaml.safe_load((job / "scenarios" / name / "variants" / "eso" / "config.yaml").read_text())
        assert saved["scenario"]["name"] == name
    limited = json.loads((job / "scenarios" / "saturation" / "comparison.json").read_text())["metrics"]
    assert max(m["max_abs_u"] for m in limited.values()) <= 20.0 + 1e-9  # the scenario's torque limit
    free = json.loads((job / "scenarios" / "nominal" / "comparison.json").read_text())["metrics"]
    assert free["eso"]["max_abs_u"] > 20.0  # 21 N m at its start: the limit was active


@pytest.mark.slow
def test_tuned_gains_reach_their_variants_and_only_them(job):
    for scenario in ("nominal", "sampled_200hz"):
        config = yaml.safe_load((job / "scenarios" / scenario / "variants" / "nn_dsc" / "config.yaml").read_text())
        assert (config["controller"]["c1"], config["controller"]["tau3"], config["controller"]["c2"]) == (6.0, 2.5, 3.5)
    eso = yaml.safe_load((job / "scenarios" / "nominal" / "variants" / "eso" / "config.yaml").read_text())
    assert eso["controller"]["omega0"] == 40.0  # no tuned gains for it: its option's


@pytest.mark.slow
def test_who_wins_where_ranks_only_variants_at_equal_effort(job):
    summary = json.loads((job / "comparison.json").read_text())
    outside = 0
    for scenario, won in summary["winners"].items():
        metrics = summary["scenarios"][scenario]["metrics"]
        equal = {k: m["max_abs_s1_final"] for k, m in metrics.items()
                 if m["status"] == "ok" and (k == "nn_dsc" or m["max_abs_u"] <= BUDGET)}
        assert won["max_abs_s1_final"][0] == min(equal, key=equal.get)
        outside += metrics["eso"]["status"] == "ok" and metrics["eso"]["max_abs_u"] > BUDGET
        if metrics["eso"]["max_abs_u"] > BUDGET:
            assert "eso" not in won["max_abs_s1_final"]
    assert outside >= 1  # the case the ranking must leave out happened
    report = (job / "report.md").read_text()
    section = report.split("## Final-window max |s1| [rad]")[1].split("##")[0]
    nominal = next(line for line in section.splitlines() if line.startswith("| nominal |"))
    eso_cell = nominal.split("|")[3]
    assert "× budget)" in eso_cell and "**" not in eso_cell, nominal
    assert "## Who wins where" in report and "| sampled_200hz |" in report and "rate_hz=200.0" in report
    assert "best final max \\|s1\\|" in report and (job / "figures" / "scenarios.png").exists()


@pytest.mark.slow
@pytest.mark.parametrize("bad, text", [
    ("comparison.scenarios=[nominal,sampled_0hz]", "comparison.scenarios = 'sampled_0hz' is invalid"),
    ("comparison.tuned_gains=/nonexistent/gains.yaml", "comparison.tuned_gains"),
])
def test_bad_scenario_lists_and_gains_files_are_one_line_before_any_work(tmp_path, bad, text):
    done = flexlab("+experiment=scenarios", bad, f"hydra.run.dir={tmp_path / 'run'}", timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], done.stderr
    assert not (tmp_path / "run" / "scenarios").exists()


@pytest.mark.slow
def test_a_gains_file_naming_no_variant_is_refused(tmp_path):
    gains = tmp_path / "gains.yaml"
    gains.write_text(yaml.safe_dump({"pid": {"controller.kp": 1.0}}))
    done = flexlab("+experiment=scenarios", f"comparison.tuned_gains={gains}", f"hydra.run.dir={tmp_path / 'run'}",
                   timeout=120)
    assert done.returncode == 2 and "names ['pid'], which are not variants" in done.stderr


@pytest.mark.slow
def test_a_cross_checked_scenario_comparison_says_what_the_second_integrator_judged(tmp_path):
    done = flexlab(*SMALL[:4], "comparison.scenarios=[nominal,sampled_200hz]", SMALL[5], "sim.crosscheck=bdf",
                   f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "run" / "report.md").read_text()
    assert "## Cross-check" in report
    assert "| nominal | 2 of 2 | none | none |" in report and "| sampled_200hz | 2 of 2 | none | none |" in report
