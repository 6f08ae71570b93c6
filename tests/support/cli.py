"""Run ``python -m flexlab`` in a subprocess, as a user would."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.support import ROOT


def run_flexlab(*args: str, run_dir: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m flexlab ARGS hydra.run.dir=RUN_DIR`` from the project root."""
    return subprocess.run([sys.executable, "-m", "flexlab", *args, f"hydra.run.dir={run_dir}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)
