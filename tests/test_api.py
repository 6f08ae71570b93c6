"""The Python API: flexlab.run and flexlab.load give the same outcome; a folder is read only if it is what it
says; docs/api.md's examples run as written (on a 2-s horizon); python -m flexlab.rerender re-renders a run."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import flexlab
from flexlab import api
from flexlab.config import ConfigError
from flexlab.jobs.rerender import RERENDERED, main as report_main
from flexlab.runs import provenance, runfiles
from tests.support import ROOT

SHORT = ["sim.T=2", "metrics.final_window_s=1"]
PAPER = ["+experiment=paper", *SHORT]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """(outcome of a short paper run, the complete run folder it wrote)."""
    outcome = flexlab.run(PAPER)
    folder = tmp_path_factory.mktemp("api") / "paper"
    written = outcome.write(folder)
    assert written.root == folder
    return outcome, folder


def copy_of(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / folder.name))


@pytest.mark.slow
def test_run_gives_frame_metrics_and_claims(written):
    outcome, _ = written
    assert outcome.metrics["status"] == "ok" and outcome.frame["t"].iloc[-1] == pytest.approx(2.0)
    assert {"t", "x1", "xhat1", "y", "yr", "u"} <= set(outcome.frame.columns)
    assert [c.id for c in outcome.claims][:3] == ["P1", "P2a", "P2b"]
    assert outcome.overrides == PAPER and outcome.cfg.sim.T == 2.0


def test_load_reads_back_what_write_wrote(written):
    outcome, folder = written
    again = flexlab.load(folder)
    pd.testing.assert_frame_equal(again.frame, outcome.frame)
    assert again.metrics == outcome.metrics
    # As claims.json stores them: NaN and inf become None, arrays lists.
    assert [c.to_dict() for c in again.claims] == runfiles.jsonable([c.to_dict() for c in outcome.claims])
    assert [c.verdict for c in again.claims] == [c.verdict for c in outcome.claims]
    assert provenance.config_hash(again.cfg) == provenance.config_hash(outcome.cfg)
    assert again.loop.layout == outcome.loop.layout and again.overrides == PAPER
    record = runfiles.read_json(runfiles.RunFolder(folder).provenance)
    assert record["complete"] is True and record["status"] == "ok"


@pytest.mark.slow
def test_load_accepts_what_write_returns(written):
    """The README's ``flexlab.load(outcome.write(...))``: the RunFolder write returns, as well as its path."""
    outcome, folder = written
    assert flexlab.load(runfiles.RunFolder(folder)).metrics == outcome.metrics
    assert flexlab.load(str(folder)).metrics == outcome.metrics


@pytest.mark.slow
def test_load_reads_a_folder_written_by_the_command_line(tmp_path):
    run_dir = tmp_path / "cli"
    out = subprocess.run([sys.executable, "-m", "flexlab", *PAPER, "controller=eso", "run.figures=false",
                          f"hydra.run.dir={run_dir}"], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    loaded = flexlab.load(run_dir)
    assert loaded.cfg.controller.name == "eso" and loaded.loop.layout.estimator == "eso"
    pd.testing.assert_frame_equal(loaded.frame, pd.read_parquet(run_dir / runfiles.TIMESERIES))
    assert [c.to_dict() for c in loaded.claims] == runfiles.read_json(run_dir / runfiles.CLAIMS)


def _edit_yaml(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_load_refuses_a_config_edited_after_the_run(written, tmp_path):
    folder = copy_of(written[1], tmp_path)
    _edit_yaml(folder / runfiles.CONFIG, "c1: 4.5", "c1: 5.0")
    with pytest.raises(api.LoadError, match=r"config.yaml is not the config this run recorded: its hash is"):
        flexlab.load(folder)


def test_load_refuses_metrics_that_the_time_series_does_not_give(written, tmp_path):
    folder = copy_of(written[1], tmp_path)
    metrics = runfiles.read_json(folder / runfiles.METRICS)
    runfiles.write_json(folder / runfiles.METRICS, {**metrics, "max_abs_u": metrics["max_abs_u"] * 1.001})
    with pytest.raises(api.LoadError, match=r"metrics.json: max_abs_u = .* but timeseries.parquet gives"):
        flexlab.load(folder)


def test_load_refuses_a_time_series_without_the_loops_signals(written, tmp_path):
    folder = copy_of(written[1], tmp_path)
    frame = pd.read_parquet(folder / runfiles.TIMESERIES)
    runfiles.write_parquet(folder / runfiles.TIMESERIES, frame.drop(columns="xhat2"))
    with pytest.raises(api.LoadError, match=r"timeseries.parquet lacks \['xhat2'\]"):
        flexlab.load(folder)


def test_load_refuses_unfinished_runs_and_other_folders(written, tmp_path):
    folder = copy_of(written[1], tmp_path)
    record = runfiles.read_json(folder / runfiles.PROVENANCE)
    runfiles.write_json(folder / runfiles.PROVENANCE, {**record, "complete": False, "status": "error"})
    with pytest.raises(api.LoadError, match="the run did not complete"):
        flexlab.load(folder)
    (folder / runfiles.PROVENANCE).unlink()
    with pytest.raises(api.LoadError, match="no provenance.json: the run did not finish"):
        flexlab.load(folder)
    sweep = tmp_path / "sweep"
    shutil.copytree(written[1], sweep / "0")
    with pytest.raises(api.LoadError, match="is a sweep folder"):
        flexlab.load(sweep)
    with pytest.raises(api.LoadError, match="is not a run folder"):
        flexlab.load(tmp_path)
    with pytest.raises(api.LoadError, match="is not a folder"):
        flexlab.load(tmp_path / "nothing")


def test_run_gives_a_short_repr_and_a_notebook_summary(written):
    outcome = written[0]
    text = repr(outcome)
    assert len(text) < 300 and text.startswith("RunOutcome(paper: ok, max_abs_s1_final=")
    shown = outcome._repr_markdown_()
    assert f"| final-window max \\|s1\\| [rad] | {outcome.metrics['max_abs_s1_final']:.4g} |" in shown
    for claim in outcome.claims:
        assert f"| {claim.id} | {claim.verdict.value} |" in shown
        assert f"<td>{claim.id}</td><td>{claim.verdict.value}</td>" in outcome._repr_html_()


def test_plot_gives_the_figures_the_run_folder_holds(written):
    import matplotlib.pyplot as plt

    figures = written[0].plot()
    assert set(figures) == {p.name for p in (written[1] / runfiles.FIGURES).iterdir()}
    assert all(isinstance(f, plt.Figure) for f in figures.values())
    plt.close("all")


def docs_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)


@pytest.mark.slow
def test_the_examples_of_docs_api_run_as_written(tmp_path, monkeypatch, capsys):
    """Every ```python block of docs/api.md, in order, in one namespace, from a folder holding the docs'
    example config folder; flexlab.run gets the 2-s horizon on top of each call's overrides."""
    shutil.copytree(ROOT / "docs" / "examples", tmp_path / "docs" / "examples")
    monkeypatch.chdir(tmp_path)
    real_run = api.run
    calls = []

    def short_run(overrides=()):
        calls.append(list(overrides))
        return real_run([*overrides, *SHORT])

    monkeypatch.setattr(api, "run", short_run)
    blocks = docs_blocks()
    assert len(blocks) >= 6
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "docs/api.md", "exec"), namespace)  # noqa: S102 - the documentation's own code
    printed = capsys.readouterr().out
    assert ["+experiment=paper", "controller=eso"] in calls and len(calls) >= 6
    assert "controller.tau3 = -1 is invalid" in printed
    assert "runs/paper_eso/metrics.json: max_abs_u = 1.0, but timeseries.parquet gives" in printed
    assert list(namespace["table"]["controller"]) == ["nn_dsc", "eso", "backstepping"]
    assert namespace["mine"].cfg.controller.omega0 == 80.0
    assert (tmp_path / "tracking.png").stat().st_size > 1000
    assert (tmp_path / "runs" / "paper_eso" / runfiles.PROVENANCE).exists()


@pytest.mark.slow
def test_the_python_example_of_the_readme_runs_as_written(tmp_path, monkeypatch, capsys):
    """The README's ```python block, on the 2-s horizon, from an empty folder: it writes and reads back a run."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    real_run = api.run
    monkeypatch.setattr(api, "run", lambda overrides=(): real_run([*overrides, *SHORT]))
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - the README's own code
    assert namespace["again"].metrics == namespace["outcome"].metrics
    assert provenance.config_hash(namespace["again"].cfg) == provenance.config_hash(namespace["outcome"].cfg)
    assert (tmp_path / "my_runs" / "eso" / runfiles.PROVENANCE).exists()
    assert str(namespace["outcome"].metrics["max_abs_s1_final"]) in capsys.readouterr().out


@pytest.mark.slow
def test_report_rerenders_a_run_folder_from_its_files(tmp_path, capsys):
    outcome = flexlab.run([*PAPER, "run.figures=false"])
    folder = tmp_path / "run"
    outcome.write(folder)
    assert not (folder / runfiles.FIGURES).exists()
    before = (folder / runfiles.REPORT).read_text()
    assert report_main([str(folder), "--csv"]) == 0
    after = (folder / runfiles.REPORT).read_text()
    assert RERENDERED in after
    figures = sorted(p.name for p in (folder / runfiles.FIGURES).glob("*.png"))
    assert figures == sorted(["fig2_x1.png", "fig3_x2.png", "fig4_x3.png", "fig5_x4.png", "fig6_tracking.png",
                              "fig7_tracking_error.png", "control_input.png"])
    assert all(f"(figures/{name})" in after for name in figures)
    for section in ("## Verdicts on the paper's claims", "## Metrics", "## System simulated"):
        assert before.split(section)[1].split("\n## ")[0] == after.split(section)[1].split("\n## ")[0], section
    csv = pd.read_csv(folder / runfiles.TIMESERIES_CSV)
    pd.testing.assert_frame_equal(csv, outcome.frame, check_exact=False, rtol=1e-15)
    assert flexlab.load(folder).metrics == outcome.metrics  # the data files were not touched


def test_report_refuses_what_it_cannot_render_in_one_line(written, tmp_path, capsys):
    sweep = tmp_path / "sweep"
    for n in (0, 1):
        shutil.copytree(written[1], sweep / str(n))
    cases = {(str(tmp_path / "empty"),): "no such folder",
             (str(sweep.parent),): "is neither a run folder",
             (str(sweep), "--primary", "nonexistent"): "--primary nonexistent: no job of",
             (str(sweep), "--csv"): "is a sweep folder: --csv writes a run's time series",
             (str(sweep / "0"), "--primary", "max_abs_u"): "is a run folder: --primary, --maximize and --budget",
             (str(sweep / "0"), "--budget", "15.5"): "is a run folder: --primary, --maximize and --budget",
             (str(sweep), "--budget", "-1"): "--budget must be > 0"}
    for args, message in cases.items():
        assert report_main(list(args)) == 2, args
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (args, err)
    assert report_main([str(sweep), "--primary", "max_abs_u"]) == 0
    assert "Primary metric: `max_abs_u`" in (sweep / runfiles.REPORT).read_text()


def test_load_refuses_a_run_missing_a_file_or_with_a_file_changed(written, tmp_path):
    folder = copy_of(written[1], tmp_path)
    (folder / runfiles.CLAIMS).unlink()
    with pytest.raises(api.LoadError, match=r"no claims.json: the run did not finish"):
        flexlab.load(folder)
    folder = copy_of(written[1], tmp_path / "b")
    (folder / runfiles.FIGURES / "fig6_tracking.png").unlink()
    with pytest.raises(api.LoadError, match=r"figures/fig6_tracking.png is missing \(listed in its provenance.json\)"):
        flexlab.load(folder)
    folder = copy_of(written[1], tmp_path / "c")
    (folder / runfiles.REPORT).write_text("# another report\n")
    with pytest.raises(api.LoadError, match=r"report.md changed since the run recorded it"):
        flexlab.load(folder)
