"""Where a result came from: config hash, code version, package versions, seeds, timing.

The config hash identifies the question a job answers: it is taken over the
validated configuration without the ``run`` section (name, publishing,
figures, resume), which changes where and how results are written but not
what they are.  Two jobs with the same hash compute the same metrics, which
is what lets a resumed sweep skip finished jobs.

A run is *dirty* when its code is not all in the commit: tracked files other
than the published reports under ``reports/`` differ from it (those reports are
outputs, and counting them would make every run after the first publication
dirty), files under the code's folders (:data:`CODE_PATHS`) are untracked, or a
user's module was loaded (``FLEXLAB_PLUGINS``, entry points) that is not a
committed file of the checkout.  Each of these is listed in the record
(``git.changed``, ``git.untracked``, ``plugins``): an untracked plugin that
patches a metric is code the result came from.

Nothing in a record names a path of the machine it was made on: the command
line's program and the plugins' files are named relative to the checkout (or
by their file name alone when outside it), and the output folders given on
the command line (``hydra.run.dir``, ``hydra.sweep.dir``) are recorded as a
placeholder, so a committed report's provenance is the same wherever it was
made.  (A path the user gives as an input, e.g. ``comparison.tuned_gains``,
is recorded as given: it is part of the question.)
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
from flexlab.registry import CONTROLLERS, PLANTS, loaded_plugins
from flexlab.runs.runfiles import jsonable

PACKAGES = ("flexlab", "casadi", "numpy", "scipy", "pandas", "pyarrow", "control", "hydra-core", "omegaconf")
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the checkout: flexlab/runs/provenance.py -> ../../
# Metrics that measure the machine, not the system: kept out of every comparison of results.
TIMING_KEYS = frozenset({"sim_wall_time_s"})
PUBLISHED_ROOT = "reports"  # committed outputs of flexlab.runs.publish: not part of the source
CODE_PATHS = ("flexlab", "hydra_plugins", "conf")  # the checkout's code and configs: an untracked file here is code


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


def untracked_files(root: Path = SOURCE_ROOT) -> list[str] | None:
    """Files under :data:`CODE_PATHS` that git does not track and does not ignore (None outside git)."""
    status = _git(root, "status", "--porcelain", "--untracked-files=all", "--", *CODE_PATHS)
    return None if status is None else [line[3:] for line in status.splitlines() if line.startswith("?? ")]


def plugins(root: Path = SOURCE_ROOT, changed: list[str] | None = None) -> list[dict[str, Any]]:
    """The user's modules this process loaded (module, where named, file, sha256), each with ``committed``:
    its file is tracked in the checkout and unchanged (``changed``: the changed files, if known).  The file
    is named relative to the checkout, or by its name alone outside it."""
    records = loaded_plugins()
    if not records:
        return []
    tracked = set((_git(root, "ls-files", "--", ".") or "").splitlines())
    changed = set(changed if changed is not None else changed_files(root) or [])
    out = []
    for record in records:
        path = Path(record["file"]).resolve() if record["file"] else None
        inside = path is not None and path.is_relative_to(root.resolve())
        name = path.relative_to(root.resolve()).as_posix() if inside else (path.name if path else None)
        out.append({**record, "file": name, "in_checkout": inside,
                    "committed": inside and name in tracked and name not in changed})
    return out


def uncommitted_code(root: Path = SOURCE_ROOT) -> list[str] | None:
    """What of the code is not in the commit: changed files, untracked files, plugins outside it
    (None outside git: unknown)."""
    changed, untracked = changed_files(root), untracked_files(root)
    if changed is None or untracked is None:
        return None
    loose = [f"plugin {p['module']} ({p['file']})" for p in plugins(root, changed) if not p["committed"]]
    return [*changed, *(f"{f} (untracked)" for f in untracked), *loose]


def git_state(root: Path = SOURCE_ROOT) -> dict[str, Any]:
    """Commit of the source tree, whether its code differs from it (:func:`uncommitted_code`), and the
    changed and untracked files (None outside git)."""
    commit = _git(root, "rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    changed, untracked = changed_files(root), untracked_files(root)
    known = changed is not None and untracked is not None
    loose = [p for p in plugins(root, changed) if not p["committed"]] if known else []
    return {"commit": commit.strip(), "dirty": bool(changed or untracked or loose) if known else None,
            "changed": changed, "untracked": untracked}


OUTPUT_FOLDERS = {"hydra.run.dir": "<run folder>", "hydra.sweep.dir": "<sweep folder>"}  # where, not what


def portable_argv(argv: list[str], root: Path = SOURCE_ROOT) -> list[str]:
    """The command line with the program named relative to the checkout (or by its file name outside it)
    and the output folders' values replaced by a placeholder: the absolute path of ``flexlab/__main__.py``
    and the folder a result was written to name the machine, not the command that made the result."""
    if not argv:
        return []
    program = Path(argv[0])
    if program.is_absolute():
        resolved = program.resolve()
        inside = resolved.is_relative_to(root.resolve())
        program = resolved.relative_to(root.resolve()) if inside else Path(program.name)
    return [program.as_posix(), *(_portable_argument(a) for a in argv[1:])]


def _portable_argument(argument: str) -> str:
    key, equals, _ = argument.partition("=")
    bare = key.lstrip("+~")
    return f"{key}={OUTPUT_FOLDERS[bare]}" if equals and bare in OUTPUT_FOLDERS else argument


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
        "plugins": plugins(),
        "packages": package_versions(),
        "host": socket.gethostname(),
        "argv": portable_argv(list(sys.argv)),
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
