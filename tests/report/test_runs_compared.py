"""``python -m flexlab.compare``: runs side by side, from their files; bad input refused in one line."""

from __future__ import annotations

import matplotlib.image
import pytest

from flexlab.report import runs_compared
from flexlab.runs import runfiles
from tests.support.results import short_run


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    root = tmp_path_factory.mktemp("two")
    return short_run(root / "nn_dsc"), short_run(root / "eso", "controller=eso", "sim.T=3")


def test_the_report_has_the_differing_keys_metrics_verdicts_and_figures(two, tmp_path):
    out = tmp_path / "cmp"
    assert runs_compared.main([*map(str, two), "--out", str(out)]) == 0
    report = (out / runfiles.REPORT).read_text()
    keys = runs_compared.differing([runs_compared.read_run(f, f.name) for f in two])
    assert "sim.T" in keys and "controller.name" in keys and "sim.dt" not in keys
    assert "| sim.T | 2 | 3 |" in report and "| controller.name | nn_dsc | eso |" in report
    for f in two:
        value = runfiles.read_json(f / runfiles.METRICS)["max_abs_s1_final"]
        assert f"{value:.4g}" in next(line for line in report.splitlines() if line.startswith("| max_abs_s1_final |"))
    assert next(line for line in report.splitlines() if line.startswith("| P1 |")).count("|") == 4
    assert "different plants" not in report
    for name in ("tracking_error.png", "control_input.png"):
        assert matplotlib.image.imread(out / runfiles.FIGURES / name).shape[0] > 100


def test_the_overlay_draws_each_runs_tracking_error(two):
    runs = [runs_compared.read_run(f, f.name) for f in two]
    fig = runs_compared.overlay(runs, "s1")
    lines = fig.axes[0].get_lines()
    assert [line.get_label() for line in lines] == ["nn_dsc", "eso"]
    frame = runs[1].frame
    assert (lines[1].get_ydata() == (frame["y"] - frame["yr"]).to_numpy()).all()


@pytest.mark.slow
def test_runs_of_different_plants_are_compared_and_the_report_says_so(two, tmp_path):
    other = short_run(tmp_path / "rotflex", "plant=quanser_rotflex", "observer=luenberger_quanser",
                      "controller=nn_dsc_quanser")
    assert runs_compared.main([str(two[0]), str(other), "--out", str(tmp_path / "cmp")]) == 0
    assert "**The runs are of different plants**" in (tmp_path / "cmp" / runfiles.REPORT).read_text()


@pytest.mark.parametrize("case", ["one", "not a run", "missing", "out taken"])
def test_bad_input_is_one_line_and_exit_2_before_anything_is_written(two, tmp_path, capsys, case):
    out = tmp_path / "cmp"
    args = {"one": [str(two[0])], "not a run": [str(two[0]), str(tmp_path)],
            "missing": [str(two[0]), str(tmp_path / "nowhere")], "out taken": [*map(str, two)]}[case]
    if case == "out taken":
        out.mkdir()
        (out / "note.txt").write_text("mine")
    assert runs_compared.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexlab.compare: ") and err.count("\n") == 1
    assert not (out / runfiles.REPORT).exists()
