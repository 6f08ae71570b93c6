"""A run's folder before Hydra writes into it: a unique default name, one writer, writable.

Hydra creates the run folder, opens its log file there and saves ``.hydra/``
before the task function starts, so a read-only folder used to fail inside
Hydra's logging set-up (a long traceback) and a second run into a busy folder
overwrote the first one's records.  These checks therefore run in the Hydra
callback that comes before all that (``hydra.callbacks.run_guard`` in
``conf/config.yaml``); each failure is one line naming the folder, exit status 2:

- ``on_run_start``: the run folder is writable (its disk not full) and no other process holds it;
  it is then locked for the whole run (:mod:`flexlab.runs.runlock`) and the
  temporary files a killed run left there are removed.  With
  ``run.publish=true`` the publish folder must be writable and the source one
  clean commit (:mod:`flexlab.runs.publish`).
- ``on_multirun_start``: the sweep folder is writable (each job locks its own
  folder, :func:`flexlab.runs.jobstate.claimed`).

The ``${flexlab.unique:}`` resolver gives default folder names a suffix (pid
and four random hex digits, fixed for the process): two runs started in the
same second with the same ``run.name`` never share a folder; ``${flexlab.name:...}`` names the run by what
it runs (:mod:`flexlab.runs.naming`).
"""

from __future__ import annotations

import os
import secrets
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from flexlab.runs import jobstate, naming, publish, runfiles, runlock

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


class RunGuard(Callback):
    """Registered in ``conf/config.yaml`` under ``hydra.callbacks.run_guard``: the checks and the lock above."""
    def __init__(self) -> None:
        self._lock: runlock.FolderLock | None = None

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """The run folder is writable and ours (locked for the run), cleaned of a killed run's temporary files; publishing is possible."""
        folder = Path(str(config.hydra.run.dir))
        writable(folder, "run folder")
        try:
            self._lock = runlock.FolderLock(folder).acquire()
        except runlock.FolderBusy as busy:
            refuse(f"{busy}; wait for it or choose another hydra.run.dir")
        except OSError as err:  # Hydra would take a callback's error for a warning and go on writing
            if (full := jobstate.disk_full(err)) is None:
                raise
            refuse(jobstate.full_disk_line(folder, full))
        runfiles.remove_stale_tmp(folder)
        if OmegaConf.select(config, "run.publish", default=False):
            publish_allowed(publish.declared_target(config))

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Let go of the run folder's lock."""
        if self._lock is not None:
            self._lock.release()

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """The sweep folder is writable (each job locks its own folder)."""
        writable(Path(str(config.hydra.sweep.dir)), "sweep folder")
