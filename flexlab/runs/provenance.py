"""Where a result came from: config hash, code version, package versions, seeds, timing.

The config hash identifies the question a job answers: it is taken over the
validated configuration without the ``run`` section (name, publishing,
figures, resume), which changes where and how results are written but not
what they are.  Two jobs with the same hash compute the same metrics, which
is what lets a resumed sweep skip finished jobs.

A run is *dirty* when tracked files other than the published reports under
``reports/`` differ from the commit: those reports are outputs, and counting
them would make every run after the first publication dirty.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import json
import os
import platform
import socket
import subprocess
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from flexlab.config.schema import FlexlabConfig
from flexlab.registry import CONTROLLERS, PLANTS
from flexlab.runs.runfiles import jsonable

PACKAGES = ("flexlab", "casadi", "numpy", "scipy", "pandas", "pyarrow", "control", "hydra-core", "omegaconf")
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the checkout: flexlab/runs/provenance.py -> ../../
# Metrics that measure the machine, not the system: kept out of every comparison of results.
TIMING_KEYS = frozenset({"sim_wall_time_s"})
PUBLISHED_ROOT = "reports"  # committed outputs of flexlab.runs.publish: not part of the source


def config_hash(cfg: FlexlabConfig) -> str:
    """SHA-256 (hex, 16 chars) of the canonical JSON of the config without ``run``."""
    tree = dataclasses.asdict(cfg)
    tree.pop("run", None)
    text = json.dumps(jsonable(tree), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def package_versions() -> dict[str, str | None]:
    """The versions of Python and of the packages a result depends on (None: not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def changed_files(root: Path = SOURCE_ROOT) -> list[str] | None:
    """Tracked files that differ from the commit, the published reports aside (None outside git)."""
    status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", ".",
                  f":(exclude){PUBLISHED_ROOT}")
    return None if status is None else [line[3:] for line in status.splitlines() if line.strip()]


def git_state(root: Path = SOURCE_ROOT) -> dict[str, Any]:
    """Commit of the source tree and whether its source differs from it (None outside git)."""
    commit = _git(root, "rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    commit = commit.strip()
    changed = changed_files(root)
    return {"commit": commit, "dirty": None if changed is None else bool(changed)}


def provenance(cfg: FlexlabConfig | None, *, complete: bool, wall_time_s: float,
               seeds: dict[str, Any] | None = None, overrides: list[str] | None = None,
               status: str | None = None) -> dict[str, Any]:
    """The provenance record of one job (``complete``: its result may be reused on resume)."""
    return {
        "config_hash": config_hash(cfg) if cfg is not None else None,
        "complete": complete,
        "status": status,
        "wall_time_s": wall_time_s,
        "finished_at": datetime.now(timezone.utc).isoformat(timespec="microseconds"),
        "seeds": seeds or {},
        "overrides": list(overrides or []),
        "git": git_state(),
        "packages": package_versions(),
        "host": socket.gethostname(),
        "argv": list(sys.argv),
        "implementation": implementation(cfg) if cfg is not None else {},
    }


def implementation(cfg: FlexlabConfig) -> dict[str, str]:
    """The module of the plant and of the controller class the config selects: a plugin's module is
    needed to run (or read back) the job again, and the command line alone does not name it."""
    return {"plant": PLANTS.for_schema(cfg.plant).__module__,
            "controller": CONTROLLERS.for_schema(cfg.controller).__module__}


def comparable(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics without the timing keys: what must be bit-identical on a rerun."""
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}


MANIFEST = "manifest"  # provenance.json: file name (relative, "/"-separated) -> sha256 of every file of the result
MANIFEST_LEFT_OUT = ("provenance.json", "*.log")  # the record itself, and Hydra's log (written after it)


def file_sha256(path: Path) -> str:
    """The sha256 (hex) of the file at ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest(folder: Path) -> dict[str, str]:
    """Name -> sha256 of every file of the result in ``folder``: all but hidden names (Hydra's ``.hydra/``,
    locks, temporary files) and :data:`MANIFEST_LEFT_OUT`; links are not followed."""
    folder = Path(folder)
    found = {}
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for name in sorted(files):
            path = Path(root) / name
            rel = path.relative_to(folder).as_posix()
            if name.startswith(".") or path.is_symlink() or any(fnmatch.fnmatch(rel, p) for p in MANIFEST_LEFT_OUT):
                continue
            found[rel] = file_sha256(path)
    return found


def manifest_mismatch(folder: Path, record: dict[str, Any], digests: bool = True) -> str | None:
    """What in ``folder`` differs from the manifest its provenance ``record`` holds (one line), or None;
    without ``digests``, only the files missing (a reader checking contents its own way first)."""
    listed = record.get(MANIFEST)
    if not isinstance(listed, dict):
        return f"{Path(folder) / 'provenance.json'} holds no manifest of the result's files (made by an older flexlab?)"
    missing = [name for name in listed if not (Path(folder) / name).is_file()]
    if missing:
        return (f"{Path(folder)}: {', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''} "
                f"{'is' if len(missing) == 1 else 'are'} missing (listed in its provenance.json)")
    changed = [name for name, digest in listed.items() if digests and file_sha256(Path(folder) / name) != digest]
    if changed:
        return (f"{Path(folder)}: {', '.join(changed[:3])}{', ...' if len(changed) > 3 else ''} "
                "changed since the run recorded it (sha256 differs from its provenance.json)")
    return None
