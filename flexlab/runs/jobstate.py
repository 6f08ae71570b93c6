"""One job of a sweep: skip it if already done, never let it stop the sweep, record where it came from.

A sweep's job ends in one of these states, each a row of the comparison
report:

- a simulation result (``ok`` / ``diverged`` / ``failed``, from the SimResult):
  complete, skipped when the sweep is rerun with the same config hash;
- ``invalid``: the configuration was rejected by validation (the message names the key);
- ``error``: the job raised; the message holds the exception;
- ``incomplete`` / ``missing`` (seen only by the report): the job was killed
  before finishing, or never started;
- ``stale`` (seen only by the report): the folder holds a finished result of
  another configuration than the one the sweep now defines for this job
  (a different grid run into the same folder); a rerun recomputes it.

``invalid`` and ``error`` jobs are not complete, so a rerun tries them again.
A job holds its folder's lock while it runs (:func:`claimed`): a second
process resuming the same sweep skips the jobs the first one is writing.
Before a job writes anything it removes the folder's old completion marker
(:func:`begin`), so a job killed half-way through rewriting a folder never
leaves the old marker vouching for the new files.
"""

from __future__ import annotations

import errno
import sys
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from flexlab.config.schema import FlexlabConfig
from flexlab.runs import infolder, provenance, runfiles, runlock

INVALID = "invalid"
ERROR = "error"
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)  # a full disk, or the user's quota on it
INCOMPLETE = "incomplete"
MISSING = "missing"
STALE = "stale"


@contextmanager
def claimed(folder: Path) -> Iterator[bool]:
    """Hold the job folder's lock while the job runs; False if another process holds it, or if the folder
    is a link (a sweep's jobs are written inside the sweep folder)."""
    try:
        if Path(folder).is_symlink():
            raise infolder.LinkRefused(Path(folder), Path(folder).parent)
        lock = runlock.FolderLock(Path(folder)).acquire()
    except (runlock.FolderBusy, infolder.LinkRefused) as busy:
        print(f"flexlab: {busy}; skipped", file=sys.stderr)
        yield False
        return
    try:
        runfiles.remove_stale_tmp(folder)
        yield True
    finally:
        lock.release()


def begin(folder: Path) -> None:
    """Remove the folder's completion marker before the job writes anything."""
    infolder.remove(runfiles.RunFolder(Path(folder)).provenance)


def already_done(folder: Path, cfg: FlexlabConfig) -> bool:
    """Does ``folder`` hold a complete result for this very configuration?"""
    return runfiles.RunFolder(Path(folder)).complete_hash() == provenance.config_hash(cfg)


def record_failure(folder: Path, status: str, message: str, *, cfg: FlexlabConfig | None = None,
                   wall_time_s: float = 0.0, overrides: list[str] | None = None) -> None:
    """Write the metrics and provenance of a job that produced no result."""
    begin(folder)
    run = runfiles.RunFolder(Path(folder))
    runfiles.write_json(run.metrics, {"status": status, "message": message})
    record_provenance(folder, cfg, complete=False, status=status, wall_time_s=wall_time_s, overrides=overrides)


def exception_message(err: BaseException) -> str:
    """One line for the table (type and message) and the last frame, for the reader."""
    frames = traceback.extract_tb(err.__traceback__)
    where = f" (at {frames[-1].filename}:{frames[-1].lineno})" if frames else ""
    return f"{type(err).__name__}: {err}{where}"


def record_provenance(folder: Path, cfg: FlexlabConfig | None, *, complete: bool, status: str,
                      wall_time_s: float, overrides: list[str] | None = None,
                      seeds: dict[str, Any] | None = None, kind: str | None = None) -> None:
    """Write ``provenance.json`` last: with ``complete`` it marks the result as reusable.

    It names the job's kind (``kind``: the folder's marker, :func:`flexlab.runs.runfiles.folder_kind`) and
    holds the manifest of every file the job wrote (what publishing and ``flexlab.load`` check)."""
    record = provenance.provenance(cfg, complete=complete, wall_time_s=wall_time_s, seeds=seeds,
                                   overrides=overrides, status=status)
    record[runfiles.KIND_KEY] = kind
    record[provenance.MANIFEST] = provenance.manifest(folder)
    runfiles.write_json(runfiles.RunFolder(Path(folder)).provenance, record)


def disk_full(err: BaseException) -> OSError | None:
    """The full-disk error behind ``err`` (itself, or what it was raised from), else None."""
    seen: set[int] = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, OSError) and err.errno in DISK_FULL:
            return err
        err = err.__cause__ or err.__context__
    return None


def full_disk_line(folder: Path, err: OSError, sweeping: bool = False) -> str:
    """One line for a job that met a full disk: the folder, the cause in the OS's words, what to do."""
    cause = "no space left on device" if err.errno == errno.ENOSPC else "disk quota exceeded"
    what, key = ("sweep job folder", "hydra.sweep.dir") if sweeping else ("run folder", "hydra.run.dir")
    return f"cannot write the {what} {folder}: {cause}; free some space there, or choose another {key}"


def record_full_disk(folder: Path, err: OSError, sweeping: bool = False, **record: Any) -> str:
    """Record a full disk as the job's failure, if the small files still fit (what the job was writing
    when the disk filled was removed, its temporary file with it); the one line either way."""
    line = full_disk_line(Path(folder), err, sweeping)
    try:
        record_failure(folder, ERROR, line, **record)
    except OSError:
        pass  # nothing fits: the folder has no provenance, so it never reads as a result
    return line


def refresh_manifest(folder: Path) -> None:
    """Record the folder's files again in its ``provenance.json`` (after a re-render rewrote its report)."""
    run = runfiles.RunFolder(Path(folder))
    record = runfiles.read_json(run.provenance)
    record[provenance.MANIFEST] = provenance.manifest(folder)
    runfiles.write_json(run.provenance, record)
