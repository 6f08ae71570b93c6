"""Shared helpers of the sweep tests: run flexlab as a user would, in a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# Tiny jobs: 2-s horizon, metrics over the last second, no figures.
TINY = ["+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false"]


def flexlab(*args: str, cwd: Path, timeout: float = 180) -> subprocess.CompletedProcess:
    """``python -m flexlab ARGS`` from ``cwd`` (with this checkout's conf/)."""
    cmd = [sys.executable, "-m", "flexlab", *args]
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-5000:]}"
    return out
