"""Finished result folders for the tests that read them (listing, comparing, reading back): small runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import flexlab
from tests.support import ROOT

SHORT = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false"]
SMALL_COMPARISON = ["+experiment=baselines", "sim.T=2", "metrics.final_window_s=1", "comparison.mismatch=[0.1]",
                    "comparison.mismatch_params=[MgL]", "run.figures=false"]


def short_run(folder: Path, *overrides: str) -> Path:
    """A complete 2-s paper run with ``overrides`` written into ``folder`` (in this process)."""
    flexlab.run([*SHORT, *overrides]).write(folder)
    return folder


def small_comparison(folder: Path) -> Path:
    """``+experiment=baselines`` on a 2-s horizon and a one-point grid, run by ``python -m flexlab``."""
    done = subprocess.run([sys.executable, "-m", "flexlab", *SMALL_COMPARISON, f"hydra.run.dir={folder}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return folder
