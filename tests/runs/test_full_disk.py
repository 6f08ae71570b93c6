"""A full disk under a run or sweep folder is one line naming the folder (exit 2), with nothing half-written:
no temporary file left, no file without its whole content, and a result folder never reads as complete."""

from __future__ import annotations

import errno
import subprocess
import sys
from pathlib import Path

import pytest

from flexlab.runs import jobstate, runfiles
from tests.support import ROOT
from tests.support.cli import run_flexlab
from tests.support.disk import fill, tmpfs

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.progress=false"]  # stderr: the one line


def line(folder: Path, what: str = "run folder", key: str = "hydra.run.dir") -> str:
    return f"flexlab: cannot write the {what} {folder}: no space left on device; free some space there, or " \
           f"choose another {key}\n"


def test_the_full_disk_behind_an_error_is_found_through_its_causes():
    full = OSError(errno.ENOSPC, "No space left on device")
    try:
        try:
            raise full
        except OSError as err:
            raise RuntimeError("saving the figure failed") from err
    except RuntimeError as wrapped:
        assert jobstate.disk_full(wrapped) is full
    assert jobstate.disk_full(OSError(errno.EACCES, "Permission denied")) is None
    assert jobstate.disk_full(ValueError("x")) is None


def test_a_full_disk_is_recorded_as_the_jobs_failure_when_the_small_files_fit(tmp_path):
    full = OSError(errno.ENOSPC, "No space left on device")
    line = jobstate.record_full_disk(tmp_path, full)
    assert line == (f"cannot write the run folder {tmp_path}: no space left on device; free some space there, or "
                    "choose another hydra.run.dir")
    assert runfiles.read_json(tmp_path / runfiles.METRICS) == {"status": "error", "message": line}
    record = runfiles.read_json(tmp_path / runfiles.PROVENANCE)
    assert record["complete"] is False and record["status"] == "error"


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(f"*{runfiles.TMP_SUFFIX}"))


@pytest.mark.slow
def test_a_run_folder_on_a_small_disk_is_one_line_and_its_failure_recorded(tmp_path):
    """A 160 kB tmpfs, as in the report: the figures fill it before the time series is written."""
    with tmpfs(tmp_path / "disk", "160k") as disk:
        folder = disk / "run"
        out = run_flexlab(*SHORT, run_dir=folder)
        assert (out.returncode, out.stderr) == (2, line(folder))
        assert leftovers(folder) == []
        assert runfiles.RunFolder(folder).complete_hash() is None  # never reads as a result
        assert runfiles.read_json(folder / runfiles.METRICS)["message"] == line(folder)[len("flexlab: "):-1]


@pytest.mark.slow
def test_a_full_disk_is_refused_before_anything_is_written(tmp_path):
    with tmpfs(tmp_path / "disk", "160k") as disk:
        fill(disk)
        out = run_flexlab(*SHORT, run_dir=disk / "run")
        assert (out.returncode, out.stderr) == (2, line(disk / "run"))
        sweep = subprocess.run([sys.executable, "-m", "flexlab", "-m", *SHORT, "controller.c1=3,4",
                                f"hydra.sweep.dir={disk / 'sweep'}"], cwd=ROOT, capture_output=True, text=True,
                               timeout=120)
        assert (sweep.returncode, sweep.stderr) == (2, line(disk / "sweep", "sweep folder", "hydra.sweep.dir"))
        assert sorted(p.name for p in disk.iterdir()) == ["ballast"]


@pytest.mark.slow
def test_rerendering_onto_a_full_disk_is_one_line(tmp_path):
    with tmpfs(tmp_path / "disk", "4m") as disk:
        folder = disk / "run"
        made = run_flexlab(*SHORT, "run.figures=false", run_dir=folder)
        assert made.returncode == 0, made.stderr
        fill(disk)
        out = subprocess.run([sys.executable, "-m", "flexlab.rerender", str(folder)], cwd=ROOT, capture_output=True,
                             text=True, timeout=120)
        assert (out.returncode, out.stderr) == (
            2, f"flexlab.rerender: cannot write {folder}: no space left on device; free some space there\n")
        assert leftovers(folder) == [] and runfiles.RunFolder(folder).complete_hash() is not None
