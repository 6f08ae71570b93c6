"""``python -m flexlab.rerender DIR``: (re)write the report of a run or a sweep from its folder's files.

A run folder (``config.yaml``, ``timeseries.parquet``, ...): its figures and
``report.md`` are drawn again from the files (read back and checked by
``flexlab.load``), figures included even if the run was made with
``run.figures=false``; ``--csv`` also writes ``timeseries.csv``; ``--out DIR``
draws into another folder (a run folder that cannot be written: read-only).  A sweep
folder (``multirun.yaml`` and its jobs): its comparison report, table and
figures, jobs ranked by ``--primary`` within ``--budget`` (default: the sweep's own
``hydra.callbacks.sweep_report.budget``).  A comparison folder (``comparison.json``): every variant's run
folder as a run, then the comparison's figures and report from the variants and ``comparison.json``
(a comparison per scenario: each scenario's; the overview across scenarios is left as the job wrote it).
Anything else, or a metric no job
reports, is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

import pandas as pd

from flexlab.jobs.compare import readback as compare_readback
from flexlab.jobs.run import simulate
from flexlab.jobs.run.readback import KIND_WORDS, LoadError, load, write_csv
from flexlab.jobs.sweep.aggregate import sweep_table
from flexlab.jobs.sweep.report import PRIMARY_METRIC, write_sweep_report
from flexlab.registry import PluginError
from flexlab.runs import infolder, jobstate, provenance, publish, runfiles, runguard, runlock

RERENDERED = ("Re-rendered from this folder's files by `python -m flexlab.rerender`; the timing table holds what "
              "the files record (the simulation's and the whole job's wall time).")


class Refused(Exception):
    """Bad input: the message is the one line printed."""


def rerender_run(folder: Path, csv: bool, out: Path | None = None) -> list[Path]:
    """Draw a run's figures and report again from its files; the files written.

    ``out``: into that folder instead, made a complete run folder of its own (the run's files copied,
    the report and figures drawn there, its manifest recorded), the run's folder left untouched."""
    try:
        outcome = load(folder)
    except LoadError as err:
        raise Refused(str(err)) from None
    dest = folder if out is None else out
    try:
        with runlock.FolderLock(dest):
            runfiles.remove_stale_tmp(dest)
            if out is not None:
                _copy_run(runfiles.RunFolder(folder), runfiles.RunFolder(out))
            names = simulate.render(outcome, dest, outcome.overrides, figures=True, note=RERENDERED)
            written = [runfiles.RunFolder(dest).report, *(runfiles.RunFolder(dest).figures / n for n in names)]
            if csv:
                written.append(write_csv(outcome, dest))
            jobstate.refresh_manifest(dest)
    except runlock.FolderBusy as busy:
        raise Refused(f"{busy}; try again when it is done") from None
    except infolder.LinkRefused as err:
        raise Refused(str(err)) from None
    except OSError as err:
        if err.errno not in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise
        hint = "; render it into another folder with --out DIR" if out is None else ""
        raise Refused(f"cannot write {dest}: {err.strerror or err}{hint}") from None
    return written


def rerender_comparison(folder: Path) -> list[Path]:
    """Re-render every variant of the comparison in ``folder``, then each comparison's figures and report."""
    from flexlab.jobs.compare import report  # matplotlib: only a comparison's re-rendering pays for it

    try:
        with runlock.FolderLock(folder):
            return _rerender_comparison(folder, report)
    except runlock.FolderBusy as busy:
        raise Refused(f"{busy}; try again when it is done") from None


def _rerender_comparison(folder: Path, report) -> list[Path]:
    written = [path for variant in compare_readback.variant_folders(folder) for path in rerender_run(variant, False)]
    overrides = _recorded_overrides(folder)
    for root in compare_readback.comparison_folders(folder):
        try:
            compared = compare_readback.load_comparison(root)
        except LoadError as err:
            raise Refused(str(err)) from None
        files = runfiles.ComparisonFolder(root)
        drawn = report.figures(compared)
        written += [runfiles.write_figure(files.figures / name, fig) for name, fig in drawn.items()]
        report.close(drawn)
        text = report.markdown(compared, list(drawn), overrides)
        title, _, rest = text.partition("\n")
        written.append(runfiles.write_text(files.report, f"{title}\n\n> {RERENDERED}\n{rest}"))
    return written


def _recorded_overrides(folder: Path) -> list[str]:
    """The overrides the job's ``provenance.json`` recorded (none if it has none)."""
    record = runfiles.RunFolder(folder).provenance
    return list(runfiles.read_json(record).get("overrides") or []) if record.exists() else []


def _copy_run(source: runfiles.RunFolder, dest: runfiles.RunFolder) -> None:
    """The run's own files (all its manifest lists but the report and figures, drawn again), then its provenance."""
    record = runfiles.read_json(source.provenance)
    for name in record.get(provenance.MANIFEST) or {}:
        if name != runfiles.REPORT and not name.startswith(f"{runfiles.FIGURES}/"):
            runfiles.copy_file(source.root / name, dest.root / name)
    runfiles.copy_file(source.provenance, dest.provenance)


def recorded_budget(sweep_dir: Path) -> float | None:
    """The budget the sweep was reported with (``hydra.callbacks.sweep_report.budget`` in its multirun.yaml)."""
    folder = runfiles.SweepFolder(sweep_dir)
    tree = runfiles.read_yaml(folder.multirun) if folder.multirun.exists() else None
    for key in ("hydra", "callbacks", "sweep_report", "budget"):
        tree = tree.get(key) if isinstance(tree, dict) else None
    return float(tree) if isinstance(tree, (int, float)) and not isinstance(tree, bool) else None


def check_primary(sweep_dir: Path, primary: str) -> None:
    """Refuse a ranking metric that no job of the sweep reports as a number."""
    table = sweep_table(sweep_dir)
    numeric = [m for m in table.metrics if pd.to_numeric(table.frame[m], errors="coerce").notna().any()]
    if primary not in numeric:
        raise Refused(f"--primary {primary}: no job of {sweep_dir} reports this metric; "
                      f"the metrics are: {', '.join(numeric) or '(none: no job finished)'}")


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlab.rerender``: re-render the folder the command line names; the exit status (2: refused)."""
    parser = argparse.ArgumentParser(prog="python -m flexlab.rerender", description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a run folder, a multirun folder (multirun.yaml, 0/, 1/, ...) or a comparison folder")
    parser.add_argument("--primary", default=None,
                        help=f"sweeps: the metric to rank jobs by, smaller is better (default {PRIMARY_METRIC})")
    parser.add_argument("--maximize", action="store_true", help="sweeps: larger primary metric is better")
    parser.add_argument("--budget", type=float, default=None,
                        help="sweeps: rank only the jobs with max |u| within this budget (default: the sweep's "
                             "hydra.callbacks.sweep_report.budget; none: jobs ordered at unequal effort)")
    parser.add_argument("--csv", action="store_true", help=f"runs: also write {runfiles.TIMESERIES_CSV}")
    parser.add_argument("--out", type=Path, default=None,
                        help="runs: render into this folder (a complete copy of the run), the run's own untouched")
    parser.add_argument("--publish", type=Path, default=None,
                        help="then publish the report to this folder (as python -m flexlab.publish DIR --to TARGET)")
    args = parser.parse_args(argv)
    folder = args.folder
    kind = runfiles.folder_kind(folder)
    try:
        if kind == runfiles.RUN:
            if args.primary is not None or args.maximize or args.budget is not None:
                raise Refused(f"{folder} is a run folder: --primary, --maximize and --budget rank the jobs of a sweep")
            if args.out is not None and runguard.in_source_tree(args.out):  # as a run's folder is refused there
                raise Refused(f"--out {args.out} is inside the source tree {provenance.SOURCE_ROOT} and not ignored "
                              "by git: render into a folder of its own (e.g. under experiments/, which git ignores)")
            for path in rerender_run(folder, args.csv, args.out):
                print(f"flexlab.rerender: {path}")
        elif kind == runfiles.SWEEP:
            if args.out is not None:
                raise Refused(f"{folder} is a sweep folder: --out renders a run elsewhere (give a job folder)")
            if args.csv:
                raise Refused(f"{folder} is a sweep folder: --csv writes a run's time series "
                              f"(the sweep's table is {runfiles.SUMMARY_CSV}; give a job folder, e.g. {folder / '0'})")
            if args.primary is not None:
                check_primary(folder, args.primary)
            if args.budget is not None and not args.budget > 0:
                raise Refused(f"--budget must be > 0 (a max |u| in the input's unit), not {args.budget:g}")
            try:
                budget = args.budget if args.budget is not None else recorded_budget(folder)
                written = write_sweep_report(folder, args.primary or PRIMARY_METRIC, maximize=args.maximize,
                                             budget=budget)
            except infolder.LinkRefused as err:
                raise Refused(str(err)) from None
            except OSError as err:
                if err.errno not in (errno.EROFS, errno.EACCES, errno.EPERM):
                    raise
                raise Refused(f"cannot write {folder}: {err.strerror or err}") from None
            print(f"flexlab.rerender: {written.report}")
        elif kind == runfiles.COMPARISON_JOB:
            if args.primary is not None or args.maximize or args.csv or args.budget is not None:
                raise Refused(f"{folder} is a comparison folder: --primary, --maximize, --budget and --csv are for sweeps "
                              "and runs (give a variant folder for --csv)")
            for path in rerender_comparison(folder):
                print(f"flexlab.rerender: {path}")
        else:
            if not folder.is_dir():
                raise Refused(f"no such folder: {folder}")
            what = KIND_WORDS.get(kind) or ("neither a run folder (config.yaml, timeseries.parquet) nor a sweep "
                                            "folder (multirun.yaml, 0/, 1/, ...)")
            raise Refused(f"{folder} is {what}; python -m flexlab.rerender re-renders runs, sweeps and comparisons")
    except (Refused, FileNotFoundError, PluginError) as err:
        print(f"flexlab.rerender: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a full disk: the environment's fault, said in one line (each file is atomic)
        if (full := jobstate.disk_full(err)) is None:
            raise
        print(f"flexlab.rerender: cannot write {folder}: {os.strerror(full.errno).lower()}; free some space there",
              file=sys.stderr)
        return 2
    if args.publish is not None:
        try:
            print(f"flexlab.rerender: published -> {publish.publish(folder, args.publish)}")
        except publish.PublishError as err:
            print(f"flexlab.rerender: not published: {err}", file=sys.stderr)
            return 2
    return 0

