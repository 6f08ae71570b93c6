"""``python -m flexlab.runs``: one row per run, sweep job and comparison variant, read from their files."""

from __future__ import annotations

import csv
import io
import shutil

import pytest

from flexlab.runs import listing, runfiles
from tests.support.results import short_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two finished runs, a sweep of one finished and one killed job, in one folder."""
    root = tmp_path_factory.mktemp("runs")
    short_run(root / "a_paper")
    short_run(root / "b_eso", "controller=eso")
    sweep = root / "c_sweep"
    shutil.copytree(root / "b_eso", sweep / "0")
    shutil.copytree(root / "a_paper", sweep / "1")
    (sweep / "1" / runfiles.PROVENANCE).unlink()  # killed before it finished
    return root


def rows_of(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def test_the_csv_has_a_row_per_run_and_sweep_job_with_its_numbers(runs, capsys):
    assert listing.main([str(runs), "--csv"]) == 0
    rows = {r["folder"]: r for r in rows_of(capsys.readouterr().out)}
    assert list(rows) == ["a_paper", "b_eso", "c_sweep/0", "c_sweep/1"]
    eso_metrics = runfiles.read_json(runs / "b_eso" / runfiles.METRICS)
    assert float(rows["b_eso"]["max_abs_s1_final"]) == eso_metrics["max_abs_s1_final"]
    assert "controller=eso" in rows["b_eso"]["overrides"].split() and rows["b_eso"]["name"] == "paper"
    assert rows["b_eso"]["status"] == "ok" and rows["c_sweep/1"]["status"] == "incomplete"
    verdicts = dict(v.split("=") for v in rows["a_paper"]["verdicts"].split(" ") if "=" in v)
    claims = runfiles.read_json(runs / "a_paper" / runfiles.CLAIMS)
    assert verdicts["P1"] == next(c["verdict"] for c in claims if c["id"] == "P1")


def test_the_table_aligns_its_columns(runs, capsys):
    assert listing.main([str(runs)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["time", "folder", "kind"] and len(lines) == 5
    column = lines[0].index("status")
    assert [line[column:].split()[0] for line in lines[1:]] == ["ok", "ok", "ok", "incomplete"]


def test_a_missing_folder_is_one_line_and_exit_2_an_empty_one_says_so(tmp_path, capsys):
    assert listing.main([str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err == f"flexlab.runs: no such folder: {tmp_path / 'nowhere'}\n"
    assert listing.main([str(tmp_path)]) == 0
    assert capsys.readouterr().out == f"flexlab.runs: no runs in {tmp_path}\n"


def test_without_a_folder_it_lists_experiments_runs_and_says_when_there_is_none_yet(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert listing.main([]) == 0
    assert capsys.readouterr().out == "flexlab.runs: no runs in experiments/runs\n"
    short_run(tmp_path / "experiments" / "runs" / "one")
    assert listing.main(["--csv"]) == 0
    assert [r["folder"] for r in rows_of(capsys.readouterr().out)] == ["one"]
