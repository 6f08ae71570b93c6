"""A fresh git clone of this checkout, with the working tree as it is committed on top: the code under test
in a clean tree, as a user gets it (``python -m flexlab`` run inside it imports the clone's flexlab)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from tests.support import ROOT


def git(*args: str, cwd: Path) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


def snapshot_clone(dst: Path) -> Path:
    """``git clone`` of this checkout into ``dst``; uncommitted changes are copied and committed there."""
    git("clone", "--quiet", "--no-hardlinks", str(ROOT), str(dst), cwd=ROOT)
    changed = git("ls-files", "-z", "--modified", "--others", "--exclude-standard", cwd=ROOT).split("\0")
    for name in filter(None, changed):
        source, target = ROOT / name, dst / name
        if source.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
        else:
            target.unlink(missing_ok=True)
    if git("status", "--porcelain", cwd=dst):
        git("add", "-A", cwd=dst)
        git("-c", "user.name=flexlab tests", "-c", "user.email=tests@localhost", "commit", "--quiet", "-m",
            "the working tree under test", cwd=dst)
    return dst


def run(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python ARGS`` inside the clone."""
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def porcelain(clone: Path) -> str:
    """``git status --porcelain``: empty when the run left the clone as it was."""
    return git("status", "--porcelain", cwd=clone)
