"""Every committed report regenerates from the repository alone: no report, and nothing the regeneration
script or the scenarios experiment reads, names a path under experiments/runs/ (run output, not in a clone).

The scenarios report feeds on the fair comparison's tuned gains through committed controller options
(conf/controller/*_tuned_15.5.yaml); its nominal row is recomputed here from those options alone and must
be the committed report's."""

from __future__ import annotations

import importlib.util
import re

import pytest

from flexlab.config import compose, to_typed
from tests.support import ROOT
from tests.support.cli import run_flexlab

_SPEC = importlib.util.spec_from_file_location("check_tuned_options", ROOT / "experiments" / "check_tuned_options.py")
check_options = importlib.util.module_from_spec(_SPEC)  # the regeneration script's own check
_SPEC.loader.exec_module(check_options)

RUNS = "experiments/runs/"
TUNED = {"nn_dsc": "controller=nn_dsc_tuned_15.5", "backstepping_state": "controller=backstepping_tuned_15.5",
         "eso": "controller=eso_tuned_15.5"}


def test_no_committed_report_names_a_run_folder():
    """Fails until the reports are regenerated with the committed tuned options (reports/scenarios read its
    gains from experiments/runs/fair_comparison_for_reports/...)."""
    named = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "reports").rglob("*.md")) if RUNS in p.read_text()]
    assert not named, f"committed reports naming {RUNS}: {named}"


def test_the_regeneration_script_reads_nothing_under_experiments_runs():
    script = (ROOT / "experiments" / "regenerate_reports.sh").read_text()
    assert RUNS not in script and "tuned_gains" not in script
    fair, check, scenarios = (script.index(s) for s in ("+experiment=fair_comparison", "check_tuned_options.py",
                                                         "+experiment=scenarios"))
    assert fair < check < scenarios  # a fair comparison that tuned other gains stops the script before scenarios


def test_the_options_check_names_a_gain_the_committed_options_do_not_hold(tmp_path):
    """Gains as the committed options hold them pass; one changed gain fails, named."""
    import yaml

    gains = {label: {f"controller.{k}": v for k, v in yaml.safe_load(
        (ROOT / "conf" / "controller" / f"{option}.yaml").read_text()).items() if isinstance(v, float)}
        for label, option in check_options.OPTIONS.items()}
    assert check_options.differences(gains) == [] and len(gains["nn_dsc"]) == 6
    held = gains["eso"]["controller.omega0"]
    gains["eso"]["controller.omega0"] = held + 1.0
    assert check_options.differences(gains) == [f"eso: controller.omega0 {held!r} != {held + 1.0!r}"]
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump(gains))
    assert check_options.main([str(path)]) == 1


def test_the_scenarios_experiment_runs_at_the_committed_tuned_options():
    cfg = to_typed(compose(["+experiment=scenarios"]))
    assert cfg.comparison.tuned_gains is None
    variants = {v.label: list(v.overrides) for v in cfg.comparison.variants}
    assert {label: variants[label] for label in TUNED} == {label: [o] for label, o in TUNED.items()}
    for option in TUNED.values():  # each names the study its gains came from, and none a run folder
        text = (ROOT / "conf" / "controller" / f"{option.split('=')[1]}.yaml").read_text()
        assert "+experiment=fair_comparison" in text and "reports/fair_comparison" in text and RUNS not in text
    # every digit of the committed fair comparison's 15.5-N m gains (published beside its report)
    assert check_options.main([str(ROOT / "reports" / "fair_comparison" / "gains" / "paper_budget_15.5.yaml")]) == 0


def _nominal_row(report: str) -> dict[str, str]:
    """The nominal row of the report's "Final-window max |s1|" table, by variant."""
    block = report[report.index("## Final-window max |s1|"):]
    header = next(line for line in block.splitlines() if line.startswith("| scenario |"))
    row = next(line for line in block.splitlines() if line.startswith("| nominal |"))
    cells = lambda line: [c.strip().strip("*") for c in line.strip("|").split("|")]  # noqa: E731
    return dict(zip(cells(header)[1:], cells(row)[1:]))


@pytest.mark.slow
def test_the_scenarios_report_regenerates_from_the_repository(tmp_path):
    """The nominal scenario (full horizon, a one-point robustness grid) at the committed options: the report's
    text names no run folder and names the options, and its numbers are the committed report's."""
    out = run_flexlab("+experiment=scenarios", "comparison.scenarios=[nominal]", "comparison.mismatch=[0.1]",
                      "comparison.mismatch_params=[K]", "run.figures=false", run_dir=tmp_path / "sc", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    report = (tmp_path / "sc" / "report.md").read_text()
    assert RUNS not in report and all(f"`{o}`" in report for o in TUNED.values())
    committed = _nominal_row((ROOT / "reports" / "scenarios" / "report.md").read_text())
    again = _nominal_row(report)
    for label in TUNED:
        assert re.fullmatch(r"[0-9.e+-]+", again[label]) and again[label] == committed[label], label
