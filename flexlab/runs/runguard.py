"""A run's folder before Hydra writes into it: a unique default name, one writer, writable.

Hydra creates the run folder, opens its log file there and saves ``.hydra/``
before the task function starts, so a read-only folder used to fail inside
Hydra's logging set-up (a long traceback) and a second run into a busy folder
overwrote the first one's records.  These checks therefore run in the Hydra
callback that comes before all that (``hydra.callbacks.run_guard`` in
``conf/config.yaml``); each failure is one line naming the folder, exit status 2:

- ``on_run_start``: ``run.name`` can name a folder, the run folder is not in the
  source tree (outside what git ignores), is writable (its disk not full) and no other process holds it;
  it is then locked for the whole run (:mod:`flexlab.runs.runlock`) and the
  temporary files a killed run left there are removed.  With
  ``run.publish=true`` the publish folder must be writable and the source one
  clean commit (:mod:`flexlab.runs.publish`).
- ``on_multirun_start``: the same for the sweep folder (each job locks its own
  folder, :func:`flexlab.runs.jobstate.claimed`).

The ``${flexlab.unique:}`` resolver gives default folder names a suffix (pid
and four random hex digits, fixed for the process): two runs started in the
same second with the same ``run.name`` never share a folder; ``${flexlab.name:...}`` names the run by what
it runs (:mod:`flexlab.runs.naming`).
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from flexlab.config.validate import RUN_NAME, valid_run_name
from flexlab.registry.rules import ConfigError
from flexlab.runs import infolder, jobstate, naming, provenance, publish, runfiles, runlock

UNIQUE = "flexlab.unique"


def register_resolver() -> None:
    """``${flexlab.unique:}`` (cached, so every resolution in a run and its sweep's jobs agree) and
    ``${flexlab.name:RUN_NAME,OVERRIDES}``."""
    if not OmegaConf.has_resolver(UNIQUE):
        OmegaConf.register_new_resolver(UNIQUE, lambda: f"{os.getpid()}-{secrets.token_hex(2)}", use_cache=True)
    if not OmegaConf.has_resolver(naming.NAME):
        OmegaConf.register_new_resolver(naming.NAME, naming.folder_name)


register_resolver()


def refuse(message: str) -> None:
    """Say ``message`` in one line on stderr and exit with status 2 (before Hydra writes anything)."""
    print(f"flexlab: {message}", file=sys.stderr)
    sys.exit(2)


MIN_FREE_BYTES = 64 * 1024  # less free space than Hydra's own files of a run take: the disk is full


def writable(folder: Path, what: str) -> None:
    """Exit 2 naming ``folder`` unless files can be created in it and its disk is not full (Hydra writes
    its files there next, and not atomically: a full disk left an empty ``multirun.yaml``)."""
    try:
        runfiles.check_writable(folder)
    except OSError as err:
        refuse(f"cannot write the {what} {folder}: {err.strerror or err}")
    existing = Path(folder).absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    disk = os.statvfs(existing)
    if disk.f_bavail * disk.f_frsize < MIN_FREE_BYTES:
        key = "hydra.sweep.dir" if "sweep" in what else "hydra.run.dir"
        refuse(f"cannot write the {what} {folder}: no space left on device; free some space there, or choose "
               f"another {key}")


def publish_allowed(target: str | None) -> None:
    """Exit 2 unless a ``run.publish=true`` job could publish at its end (target declared, writable, clean)."""
    if not target:
        refuse("run.publish=true, but the config declares no publish folder (run.publish_dir)")
    try:
        publish.check_target(Path(target))
        publish.refuse_dirty_tree()
    except publish.PublishError as err:
        refuse(str(err))


def folder_allowed(config: DictConfig, folder: Path, key: str) -> None:
    """Exit 2 before anything is written if ``run.name`` cannot name a folder, or if ``folder`` (the value of
    ``key``) lies in the source tree flexlab runs from, outside the paths git ignores (a run never writes a
    tracked file: ``hydra.run.dir=conf`` would overwrite the configs, ``reports/paper`` the committed report)."""
    name = OmegaConf.select(config, "run.name", default=None)
    if not valid_run_name(name):
        refuse(f"invalid configuration: {ConfigError('run.name', name, RUN_NAME)}")
    if in_source_tree(folder):
        refuse(f"{key}={folder} is inside the source tree {provenance.SOURCE_ROOT} and not ignored by git: a run "
               "writes only in a folder of its own (the default is under experiments/, which git ignores); "
               "results reach reports/ by python -m flexlab.publish")


def in_source_tree(folder: Path, root: Path = provenance.SOURCE_ROOT) -> bool:
    """Is ``folder`` inside the git checkout ``root`` (followed through links or not) and not a path it ignores?"""
    if not (root / ".git").exists():
        return False  # an installed flexlab: no source tree to protect
    top = root.resolve()
    for candidate in (Path(os.path.abspath(folder)), Path(os.path.realpath(folder))):
        if candidate == top or top in candidate.parents:
            rel = candidate.relative_to(top).as_posix() if candidate != top else "."
            try:
                ignored = subprocess.run(["git", "-C", str(top), "check-ignore", "-q", "--", rel],
                                         capture_output=True, timeout=10).returncode
            except (OSError, subprocess.TimeoutExpired):
                return False
            if ignored == 1:
                return True
    return False


class RunGuard(Callback):
    """Registered in ``conf/config.yaml`` under ``hydra.callbacks.run_guard``: the checks and the lock above."""

    active: "RunGuard | None" = None  # the guard of this process's run, for :func:`refused`

    def __init__(self) -> None:
        self._lock: runlock.FolderLock | None = None
        self._folder: Path | None = None
        self._created = False

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """The run folder is allowed, writable and ours (locked for the run), cleaned of a killed run's
        temporary files; publishing is possible.  Every check comes before the folder is made."""
        folder = Path(str(config.hydra.run.dir))
        folder_allowed(config, folder, "hydra.run.dir")
        writable(folder, "run folder")
        if OmegaConf.select(config, "run.publish", default=False):
            publish_allowed(publish.declared_target(config))
        self._folder, self._created = folder, not folder.exists()
        try:
            self._lock = runlock.FolderLock(folder).acquire()
        except runlock.FolderBusy as busy:
            refuse(f"{busy}; wait for it or choose another hydra.run.dir")
        except infolder.LinkRefused as err:
            refuse(str(err))
        except OSError as err:  # Hydra would take a callback's error for a warning and go on writing
            if (full := jobstate.disk_full(err)) is None:
                raise
            refuse(jobstate.full_disk_line(folder, full))
        RunGuard.active = self
        hydras = [folder / str(OmegaConf.select(config, "hydra.output_subdir", default=".hydra") or ".hydra"),
                  *infolder.listing(folder, "*.log")]  # what Hydra writes next, itself
        if linked := next((p for p in hydras if p.is_symlink()), None):
            self._lock.release()
            refuse(str(infolder.LinkRefused(linked, folder)))
        runfiles.remove_stale_tmp(folder)

    def on_job_end(self, config: DictConfig, job_return: Any = None, **kwargs: Any) -> None:
        """A job's folder keeps no empty log (Hydra opens one for every job)."""
        remove_empty_logs(Path(str(config.hydra.runtime.output_dir)))

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Let go of the run folder's lock (its file removed)."""
        if self._lock is not None:
            self._lock.release()
        RunGuard.active = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """The sweep folder is allowed and writable (each job locks its own folder)."""
        folder = Path(str(config.hydra.sweep.dir))
        folder_allowed(config, folder, "hydra.sweep.dir")
        writable(folder, "sweep folder")


HYDRA_RECORDS = (".hydra", runlock.LOCK_NAME)  # with the logs (*.log): what Hydra and the guard put in a folder


def remove_empty_logs(folder: Path) -> None:
    """Remove the empty ``*.log`` files of ``folder``."""
    for log in infolder.listing(folder, "*.log"):
        if log.is_file() and not log.is_symlink() and log.stat().st_size == 0:
            infolder.remove(log)


def refused(folder: Path) -> None:
    """A single run refused after Hydra made its folder: remove the folder if this run made it and it holds
    only Hydra's records (its config, logs and lock); else let go of the lock, its file and an empty log."""
    guard = RunGuard.active
    if guard is None or guard._folder is None or os.path.abspath(folder) != os.path.abspath(guard._folder):
        return
    if guard._lock is not None:
        guard._lock.release()
    RunGuard.active = None
    remove_empty_logs(guard._folder)
    leftover = [p for p in guard._folder.iterdir() if p.name not in HYDRA_RECORDS and p.suffix != ".log"]
    if guard._created and not leftover and not guard._folder.is_symlink():
        shutil.rmtree(guard._folder, ignore_errors=True)
