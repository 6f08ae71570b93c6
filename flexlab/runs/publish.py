"""Publishing: copy a finished result's report, claims, tables and figures to its committed folder.

A run writes only into its own folder.  The committed reports under
``reports/`` change only when asked: ``run.publish=true`` (the job publishes
itself once its result is complete) or ``python -m flexlab.publish RUN_DIR``
for a finished run, certificate, comparison, Monte Carlo or sweep folder.  The
target is the folder the result's config declares — ``run.publish_dir``,
``comparison.publish_dir`` for a comparison, the sweep callback's
``publish_dir`` for a sweep — or ``--to DIR``.

A published folder says where it came from: ``provenance.json`` (the source
folder's name, never its path; git commit(s), dirty flag, the source's own provenance) and a line
under the report's title.  Results of uncommitted code are refused unless
``--allow-dirty``, and then marked as such at the top of the report.  A result
is published only if its files are those its provenance's manifest lists
(names and sha256).  The new set is assembled beside the target and swapped in
by rename, so a publication cut short leaves the complete old set or the
complete new one; a second publisher of the same target is refused while the
first works.
"""

from __future__ import annotations

import argparse
import ctypes
import datetime as dt
import errno
import fnmatch
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, Mapping

from flexlab.runs import infolder, provenance, runfiles, runlock, testhook

PUBLISHED_FILES = (runfiles.REPORT, runfiles.CLAIMS, runfiles.RADIUS_SUMMARY, runfiles.SUMMARY_CSV,
                   runfiles.SUMMARY_PARQUET, runfiles.FALSIFICATION, runfiles.SEARCHES, runfiles.TRIALS)
REPLAY_FILES = (runfiles.REPORT, runfiles.CLAIMS)  # of each counterexample's run folder, which the report links
FIGURE_GLOB = "*.png"
SWEEP_CALLBACK = "sweep_report"  # hydra.callbacks.<this>.publish_dir: a sweep's publish folder


class PublishError(Exception):
    """Publishing is refused; the message is one line naming the folder or the reason."""


def declared_target(cfg: Mapping[str, Any]) -> str | None:
    """The publish folder a job's config declares (a comparison's own, else ``run.publish_dir``)."""
    comparison = cfg.get("comparison") or {}
    return comparison.get("publish_dir") or (cfg.get("run") or {}).get("publish_dir")


def folder_target(folder: Path) -> str | None:
    """The publish folder declared by the config recorded in a result folder."""
    folder = Path(folder)
    sweep = runfiles.SweepFolder(folder)
    if sweep.multirun.exists():
        callbacks = (runfiles.read_yaml(sweep.multirun).get("hydra") or {}).get("callbacks") or {}
        return (callbacks.get(SWEEP_CALLBACK) or {}).get("publish_dir")
    for config in (folder / ".hydra" / "config.yaml", folder / runfiles.CONFIG):
        if config.exists():
            return declared_target(runfiles.read_yaml(config))
    return None


def git_records(folder: Path) -> tuple[list[dict], dict | None]:
    """The git states the result was made from, and its own provenance (None for a sweep).

    Raises :class:`PublishError` for a result that is not finished.
    """
    folder = Path(folder)
    sweep = runfiles.SweepFolder(folder)
    if sweep.multirun.exists() or sweep.jobs():
        if not sweep.report.exists():
            raise PublishError(f"{folder} has no sweep report yet: run `python -m flexlab.rerender {folder}` first")
        records = [runfiles.read_json(job.provenance) for job in sweep.jobs().values() if job.provenance.exists()]
        if not records:
            raise PublishError(f"{folder}: no job of this sweep has finished")
        return [r.get("git") or {} for r in records], None
    run = runfiles.RunFolder(folder)
    if not run.provenance.exists() or not run.report.exists():
        raise PublishError(f"{folder} holds no finished result (no {runfiles.PROVENANCE} or {runfiles.REPORT})")
    record = runfiles.read_json(run.provenance)
    if not record.get("complete"):
        raise PublishError(f"{folder}: the job did not complete (status {record.get('status')!r}); nothing to publish")
    return [record.get("git") or {}], record


def source_state(records: list[dict]) -> dict[str, Any]:
    """Commits the result was made from and whether any of it came from uncommitted code."""
    commits = sorted({str(r.get("commit")) for r in records if r.get("commit")})
    dirty = any(r.get("dirty") is not False for r in records)  # unknown (outside git) counts as dirty
    return {"commits": commits, "dirty": dirty}


def refuse_dirty(state: dict[str, Any], what: str) -> None:
    """Raise :class:`PublishError` if ``state`` is not one clean commit."""
    if state["dirty"] or len(state["commits"]) != 1:
        where = ", ".join(c[:12] for c in state["commits"]) or "no git commit"
        raise PublishError(f"{what} was made from uncommitted code ({where}, with changes): committed reports "
                           "must come from a commit. Commit first, or publish with "
                           "`python -m flexlab.publish RUN_DIR --allow-dirty` (marked in the report)")


def refuse_dirty_tree() -> None:
    """Before a ``run.publish=true`` job starts: the source must be one clean commit."""
    if provenance.git_state()["dirty"] is not False:
        changed = provenance.uncommitted_code() or []
        listed = f" ({len(changed)} changed: {', '.join(changed[:3])}{', ...' if len(changed) > 3 else ''})" \
            if changed else ""
        raise PublishError(f"run.publish=true refused: the source tree{listed} is not a clean git commit; "
                           "commit first, or run without run.publish and use "
                           "`python -m flexlab.publish RUN_DIR --allow-dirty`")


def check_target(target: Path) -> None:
    """Raise :class:`PublishError` naming ``target`` unless it can be written: created or replaced in its folder."""
    try:
        runfiles.check_writable(Path(os.path.abspath(target)).parent)
    except OSError as err:
        raise PublishError(f"cannot write the publish folder {target}: {err.strerror or err}") from None


def sources(folder: Path) -> dict[str, Path]:
    """Published name -> file in the result folder: report, claims, tables, figures."""
    folder = Path(folder)
    files = {name: folder / name for name in PUBLISHED_FILES if (folder / name).exists()}
    files.update({f"{runfiles.FIGURES}/{p.name}": p for p in sorted((folder / runfiles.FIGURES).glob(FIGURE_GLOB))})
    files.update({p.relative_to(folder).as_posix(): p for name in REPLAY_FILES
                  for p in sorted((folder / runfiles.REPLAYS).glob(f"*/{name}"))})
    files.update({f"{runfiles.GAINS}/{p.name}": p for p in sorted((folder / runfiles.GAINS).glob("*.yaml"))})
    return files


def stamp(report: str, state: dict[str, Any]) -> str:
    """The report with its origin under the title (the commit; a warning if the code was not committed)."""
    commits = ", ".join(f"`{c[:12]}`" for c in state["commits"]) or "no git commit"
    if state["dirty"]:
        line = (f"> **Made with uncommitted changes** (on {commits}): this report cannot be reproduced from a "
                "commit. Provenance: [provenance.json](provenance.json).")
    else:
        line = f"> Made from commit {commits} (no uncommitted changes). Provenance: [provenance.json](provenance.json)."
    title, _, rest = report.partition("\n")
    return f"{title}\n\n{line}\n{rest}"


def publish(folder: Path, target: Path | None = None, allow_dirty: bool = False) -> Path:
    """Copy the finished result in ``folder`` to ``target`` (default: the folder its config declares).

    The new set is assembled in a folder beside ``target`` and swapped in by one rename
    (:func:`swap_in`): a publication cut short at any point leaves the complete old set or the complete
    new one.  One publisher per target at a time: a second is refused while the first works.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise PublishError(f"no result folder at {folder}")
    if target is None:
        declared = folder_target(folder)
        if not declared:
            raise PublishError(f"{folder} declares no publish folder: name one with --to DIR")
        target = Path(declared)
    shown, target = Path(target), Path(os.path.abspath(target))
    records, record = git_records(folder)
    state = source_state(records)
    if not allow_dirty:
        refuse_dirty(state, str(folder))
    files = sources(folder)
    check_sources(folder, record, files)
    check_target(target)
    try:
        with runlock.FolderLock(target.parent, lock_name=_lock_name(target)):
            _remove_leftovers(target)
            kept = _kept_files(target)
            staging = Path(tempfile.mkdtemp(prefix=f".{target.name}{STAGING}", dir=target.parent))
            os.chmod(staging, 0o777 & ~_umask())
            try:
                _assemble(staging, folder, files, kept, state, record, allow_dirty)
                testhook.reached("publish:staged")
                swap_in(staging, target)
                testhook.reached("publish:swapped")
            finally:
                shutil.rmtree(staging, ignore_errors=True)  # after the swap: the old set
    except runlock.FolderBusy as busy:
        raise PublishError(f"{shown} is being published by another process (pid {busy.pid}); "
                           "try again when it is done") from None
    except infolder.LinkRefused as err:
        raise PublishError(str(err)) from None
    return shown


STAGING = ".new-"  # .<target>.new-XXXX beside the target: a publication being assembled (or its old set)


def _lock_name(target: Path) -> str:
    return f".{target.name}.publish.lock"


def _umask() -> int:
    return 0o666 ^ runfiles.file_mode()


def check_sources(folder: Path, record: dict | None, files: dict[str, Path]) -> None:
    """Raise :class:`PublishError` unless the result's files are those its provenance's manifest lists
    (for a sweep: every finished job's), and every file to publish is one of them (a sweep's own report,
    tables and figures are made from its jobs' files by the sweep report)."""
    if record is None:
        for job in runfiles.SweepFolder(Path(folder)).jobs().values():
            if job.provenance.exists() and (problem := provenance.manifest_mismatch(
                    job.root, runfiles.read_json(job.provenance))):
                raise PublishError(f"not published: {problem}")
        return
    if problem := provenance.manifest_mismatch(folder, record):
        raise PublishError(f"not published: {problem}")
    if unlisted := sorted(set(files) - set(record[provenance.MANIFEST])):
        raise PublishError(f"not published: {folder}: {', '.join(unlisted[:3])} not in the manifest of its "
                           "provenance.json (added after the run?)")


def _kept_files(target: Path) -> dict[str, Path]:
    """Files in the old ``target`` that publishing does not manage (kept as they are); a link refused."""
    if not target.exists() and not target.is_symlink():
        return {}
    if target.is_symlink() or not target.is_dir():
        raise PublishError(f"the publish folder {target} is {'a symbolic link' if target.is_symlink() else 'not a folder'}")
    kept = {}
    for root, dirs, names in os.walk(target):
        for name in [*dirs, *names]:
            path = Path(root) / name
            if path.is_symlink():
                raise infolder.LinkRefused(path, target)
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        for name in names:
            rel = (Path(root) / name).relative_to(target).as_posix()
            if not (name.startswith(".") or rel == runfiles.PROVENANCE or rel in PUBLISHED_FILES
                    or fnmatch.fnmatch(rel, f"{runfiles.FIGURES}/{FIGURE_GLOB}")
                    or any(fnmatch.fnmatch(rel, f"{runfiles.REPLAYS}/*/{n}") for n in REPLAY_FILES)
                    or fnmatch.fnmatch(rel, f"{runfiles.GAINS}/*.yaml")):
                kept[rel] = Path(root) / name
    return kept


def _assemble(staging: Path, folder: Path, files: dict[str, Path], kept: dict[str, Path], state: dict[str, Any],
              record: dict | None, allow_dirty: bool) -> None:
    """The complete new set in ``staging``: the files kept, the result's, then ``provenance.json``."""
    for name, source in {**kept, **files}.items():
        if name == runfiles.REPORT and name in files:
            runfiles.write_text(staging / name, stamp(source.read_text(encoding="utf-8"), state))
        else:
            runfiles.copy_file(source, staging / name)
    runfiles.write_json(staging / runfiles.PROVENANCE, {
        "published_from": published_from(folder),
        "published_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "git": state, "allow_dirty": allow_dirty, "files": sorted(files),
        provenance.MANIFEST: provenance.manifest(staging),
        "source_provenance": record})


def swap_in(new: Path, target: Path) -> None:
    """Put the folder ``new`` at ``target`` by rename; the old ``target``, if any, ends at ``new``.

    On Linux one ``renameat2(RENAME_EXCHANGE)`` swaps the two atomically.  Elsewhere (or on a file
    system without it) the old folder is renamed aside first; a publication killed between the two
    renames leaves the old set complete beside the target, put back by the next publisher
    (:func:`_remove_leftovers`)."""
    if not target.exists():
        os.rename(new, target)
        return
    if _exchange(new, target):
        return
    aside = target.parent / f".{target.name}{ASIDE}"
    os.rename(target, aside)
    os.rename(new, target)
    os.rename(aside, new)


ASIDE = ".old"  # .<target>.old: the old set, renamed aside for the instant of a swap without RENAME_EXCHANGE
_RENAME_EXCHANGE, _AT_FDCWD = 2, -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the paths ``a`` and ``b`` atomically; False where the system cannot."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove_leftovers(target: Path) -> None:
    """What a publication cut short left beside ``target``: its old set put back if the target is missing,
    half-assembled folders removed."""
    aside = target.parent / f".{target.name}{ASIDE}"
    if aside.is_dir() and not aside.is_symlink() and not target.exists():
        os.rename(aside, target)
    for path in target.parent.glob(f".{target.name}{STAGING}*"):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
    if aside.is_dir() and not aside.is_symlink():
        shutil.rmtree(aside, ignore_errors=True)


def published_from(folder: Path) -> str:
    """The result folder's name, which its run printed: not its path, which names the machine and a
    folder (``experiments/runs/``) that is never committed; the commit and the command that made it
    are in the source's provenance."""
    return Path(folder).resolve().name


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlab.publish``: parse the command line, publish, one line out; the exit status (2: refused)."""
    parser = argparse.ArgumentParser(prog="python -m flexlab.publish", description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a finished run, comparison, Monte Carlo or sweep folder")
    parser.add_argument("--to", type=Path, default=None, help="publish here instead of the declared folder")
    parser.add_argument("--allow-dirty", action="store_true",
                        help="publish a result of uncommitted code (marked as such in the report)")
    args = parser.parse_args(argv)
    try:
        target = publish(args.run_dir, args.to, allow_dirty=args.allow_dirty)
    except PublishError as err:
        print(f"flexlab.publish: {err}", file=sys.stderr)
        return 2
    print(f"flexlab.publish: {args.run_dir} -> {target}")
    return 0

