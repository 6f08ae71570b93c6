"""Publishing: copy a finished result's report, claims, tables and figures to its committed folder.

A run writes only into its own folder.  The committed reports under
``reports/`` change only when asked: ``run.publish=true`` (the job publishes
itself once its result is complete) or ``python -m flexlab.publish RUN_DIR``
for a finished run, certificate, comparison, Monte Carlo or sweep folder.  The
target is the folder the result's config declares — ``run.publish_dir``,
``comparison.publish_dir`` for a comparison, the sweep callback's
``publish_dir`` for a sweep — or ``--to DIR``.

A published folder says where it came from: ``provenance.json`` (source
folder, git commit(s), dirty flag, the source's own provenance) and a line
under the report's title.  Results of uncommitted code are refused unless
``--allow-dirty``, and then marked as such at the top of the report.  The
copy is locked against a concurrent publisher, its old ``provenance.json`` is
removed first and the new one written last, so a publication cut short never
looks complete.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path
from typing import Any, Mapping

from flexlab.runs import provenance, runfiles, runlock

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
        changed = provenance.changed_files() or []
        listed = f" ({len(changed)} changed: {', '.join(changed[:3])}{', ...' if len(changed) > 3 else ''})" \
            if changed else ""
        raise PublishError(f"run.publish=true refused: the source tree{listed} is not a clean git commit; "
                           "commit first, or run without run.publish and use "
                           "`python -m flexlab.publish RUN_DIR --allow-dirty`")


def check_target(target: Path) -> None:
    """Raise :class:`PublishError` naming ``target`` unless files can be written there."""
    try:
        runfiles.check_writable(target)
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
    """Copy the finished result in ``folder`` to ``target`` (default: the folder its config declares)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PublishError(f"no result folder at {folder}")
    if target is None:
        declared = folder_target(folder)
        if not declared:
            raise PublishError(f"{folder} declares no publish folder: name one with --to DIR")
        target = Path(declared)
    target = Path(target)
    records, record = git_records(folder)
    state = source_state(records)
    if not allow_dirty:
        refuse_dirty(state, str(folder))
    check_target(target)
    files = sources(folder)
    with runlock.FolderLock(target).acquire(wait=True):
        runfiles.remove_stale_tmp(target)
        marker = target / runfiles.PROVENANCE
        marker.unlink(missing_ok=True)
        for name, source in files.items():
            if name == runfiles.REPORT:
                runfiles.write_text(target / name, stamp(source.read_text(encoding="utf-8"), state))
            else:
                runfiles.copy_file(source, target / name)
        _remove_unpublished(target, set(files))
        runfiles.write_json(marker, {
            "published_from": str(folder.resolve()),
            "published_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "git": state, "allow_dirty": allow_dirty, "files": sorted(files),
            "source_provenance": record})
    return target


def _remove_unpublished(target: Path, published: set[str]) -> None:
    """Drop files an earlier publication left that this one does not have (e.g. a figure no longer made)."""
    old = [target / n for n in PUBLISHED_FILES] + list((target / runfiles.FIGURES).glob(FIGURE_GLOB)) \
        + [p for name in REPLAY_FILES for p in (target / runfiles.REPLAYS).glob(f"*/{name}")] \
        + list((target / runfiles.GAINS).glob("*.yaml"))
    for path in old:
        if path.relative_to(target).as_posix() not in published:
            path.unlink(missing_ok=True)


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

