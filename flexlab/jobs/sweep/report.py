"""The comparison report of a sweep: summary table (parquet + CSV), figures, ``report.md``.

Generated from the sweep folder alone, after every multirun (the Hydra
callback) and on demand (``python -m flexlab.rerender <sweep_dir>``).  Best and
worst configurations are ranked by the primary metric among the completed
jobs (smaller is better, or larger with ``maximize``); every other job is
counted and listed with its status and message.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pandas as pd

from flexlab.jobs.sweep import figures as sweep_figs, labels, plan
from flexlab.jobs.sweep.aggregate import CLAIM_PREFIX, SweepTable, claim_detail, numeric_metrics, sweep_table
from flexlab.report.figures import write_figures
from flexlab.report.markdown import fmt, table as md_table
from flexlab.runs import runfiles, runlock

PRIMARY_METRIC = "max_abs_s1_final"
RANKED = 3  # best and worst configurations shown
BOUNDED_CLAIM = "P3"  # all closed-loop signals bounded: a complete run that fails it is not a bounded run
DETAIL_CHARS = 240  # of a claim's detail shown in a table cell (the whole line is in the job's claims.json)


def write_sweep_report(sweep_dir: Path, primary: str = PRIMARY_METRIC, title: str | None = None,
                       maximize: bool = False, expected: dict[int, str | None] | None = None) -> runfiles.SweepFolder:
    """Read the sweep, write its table, figures and report.

    ``expected``: each job's config hash as the sweep defines it now (default:
    composed from the folder's ``multirun.yaml``), to tell stale job folders.
    The sweep folder is locked while the report is written (two resumes of one
    sweep may end at the same time).
    """
    folder = runfiles.SweepFolder(Path(sweep_dir))
    if not folder.root.is_dir():
        raise FileNotFoundError(f"no sweep folder at {folder.root}")
    with runlock.FolderLock(folder.root).acquire(wait=True):
        runfiles.remove_stale_tmp(folder.root)
        _write_report(folder, primary, title, maximize, plan.expected_hashes(folder.root) if expected is None
                      else expected)
    return folder


def _write_report(folder: runfiles.SweepFolder, primary: str, title: str | None, maximize: bool,
                  expected: dict[int, str | None] | None) -> None:
    table = sweep_table(folder.root, expected)
    _write_table(table.frame, folder)
    metrics = numeric_metrics(table)
    jobs = folder.jobs()
    finished = [jobs[n].root for n, status in zip(table.frame["job"], table.frame["status"])
                if status == "ok" and n in jobs]  # their loop gives the figures' units
    # Half of them drawn in a forked process (a figure is slow to lay out; the submitting process has the machine).
    figures = write_figures(sweep_figs.sweep_figures(table, metrics, primary, labels.loop_units(finished)),
                            folder.figures, fork=True)
    runfiles.write_text(folder.report, sweep_report(table, primary, figures, title or _title(folder),
                                                    maximize, unbounded=unbounded_jobs(folder, table)))


def unbounded_jobs(folder: runfiles.SweepFolder, table: SweepTable) -> dict[int, str]:
    """Job -> why, for the complete (``ok``) jobs whose P3 fails: the claim's detail from their claims.json."""
    column = f"{CLAIM_PREFIX}{BOUNDED_CLAIM}"
    if column not in table.frame.columns:
        return {}
    jobs = folder.jobs()
    failing = table.frame[(table.frame["status"] == "ok") & (table.frame[column] == "fails")]
    out = {}
    for num in failing["job"]:
        detail = claim_detail(jobs[num].claims, BOUNDED_CLAIM) if num in jobs else None
        out[int(num)] = _short(detail or "", f"{num}/{runfiles.CLAIMS}")
    return out


def _short(detail: str, where: str) -> str:
    """A claim's detail cut at a comma near ``DETAIL_CHARS``, saying where the rest is."""
    if len(detail) <= DETAIL_CHARS:
        return detail
    return detail[:DETAIL_CHARS].rsplit(", ", 1)[0] + f", … (all in {where})"


def _title(folder: runfiles.SweepFolder) -> str:
    """The sweep's run.name from Hydra's multirun.yaml, else the folder's name."""
    if folder.multirun.exists():
        name = (runfiles.read_yaml(folder.multirun).get("run") or {}).get("name")
        if isinstance(name, str) and "${" not in name:
            return name
    return folder.root.name


def _write_table(frame: pd.DataFrame, folder: runfiles.SweepFolder) -> None:
    # Columns mixing numbers and text (a value, or a list as text) are stored as text in parquet.
    stored = frame.copy()
    for c in stored.columns:
        kinds = {type(v) for v in stored[c].dropna()}
        if len(kinds) > 1 and not kinds <= {int, float}:
            stored[c] = stored[c].map(lambda v: None if v is None or v != v else str(v))
    runfiles.write_parquet(folder.summary_parquet, stored)
    runfiles.write_csv(folder.summary_csv, frame)


def ranked(table: SweepTable, primary: str, maximize: bool = False) -> pd.DataFrame:
    """Completed jobs that have the primary metric, best first."""
    frame = table.frame
    if primary not in frame.columns:
        return frame.iloc[:0]
    values = pd.to_numeric(frame[primary], errors="coerce").where(frame["status"] == "ok")
    if maximize:
        values = -values
    return frame.assign(_v=values).dropna(subset=["_v"]).sort_values(["_v", "job"]).drop(columns="_v")


VERDICTS = ("holds", "fails", "inconclusive", "not applicable")


def verdict_counts(table: SweepTable) -> list[tuple]:
    """(claim, holds, fails, inconclusive, not applicable, no verdict) per claim column."""
    out = []
    for c in table.claims:
        counts = Counter(v for v in table.frame[c] if isinstance(v, str))
        missing = int(table.frame[c].map(lambda v: not isinstance(v, str)).sum())
        out.append((c[len(CLAIM_PREFIX):], *(counts.get(v, 0) for v in VERDICTS), missing))
    return out


def sweep_report(table: SweepTable, primary: str, figures: list[str], title: str, maximize: bool = False,
                 unbounded: dict[int, str] | None = None) -> str:
    """The markdown text of the comparison report; ``unbounded``: job -> P3's detail, for the complete
    jobs whose P3 fails (:func:`unbounded_jobs`)."""
    unbounded = unbounded or {}
    frame = table.frame
    statuses = Counter(frame["status"].astype(str))
    lines = [f"# flexlab sweep: {title}", ""]
    planned = f" of the {table.planned} the sweep defines" if table.planned is not None else ""
    lines += [f"{len(frame)} jobs{planned}: " + ", ".join(f"{n} {s}" for s, n in sorted(statuses.items())) + "."]
    if table.swept:
        lines += ["", "Swept: " + ", ".join(f"`{p}` ∈ {{{', '.join(map(str, _unique(frame[p])))}}}"
                                          for p in table.swept) + "."]
    if table.fixed:
        lines += ["", "Same in every job: " + " ".join(f"`{k}={v}`" for k, v in table.fixed.items())]
    lines += ["", f"Primary metric: `{primary}` ({'larger' if maximize else 'smaller'} is better)."]
    lines += [f"- {n}" for n in table.notes]

    order = ranked(table, primary, maximize)
    key_cols = ["job", *table.swept, "status", primary]
    if primary not in frame.columns:
        lines += ["", f"No job reports `{primary}`: rank by another metric with `--primary`."]
    elif len(order) <= 2 * RANKED:
        lines += ["", "## Ranking", "", f"Completed jobs by `{primary}`, best first:", "",
                  md_table(key_cols, order[key_cols].itertuples(index=False))]
    else:
        lines += ["", "## Best and worst configurations", "", f"Best {RANKED} by `{primary}`:", "",
                  md_table(key_cols, order.head(RANKED)[key_cols].itertuples(index=False)),
                  "", f"Worst {RANKED} completed jobs by `{primary}`:", "",
                  md_table(key_cols, order.tail(RANKED).iloc[::-1][key_cols].itertuples(index=False))]
    cols = ["job", *table.swept, "status", "message"]
    bad = frame[(frame["status"].astype(str) != "ok") | frame["job"].isin(list(unbounded))].reindex(columns=cols)
    if len(bad):
        rows = [(*row[:-2], f"ok, {BOUNDED_CLAIM} fails", f"{BOUNDED_CLAIM} fails: {unbounded[row[0]]}")
                if row[0] in unbounded else tuple(row) for row in bad.itertuples(index=False)]
        lines += ["", "## Jobs without a complete, bounded run", "",
                  f"Jobs that did not complete (status other than `ok`), and complete jobs whose {BOUNDED_CLAIM} "
                  "(all closed-loop signals bounded) fails: a signal left its bound (`claims.signal_bounds`).", "",
                  md_table(["job", *table.swept, "status", "why"], rows)]
    if table.claims:
        lines += ["", "## Claim verdicts", "",
                  md_table(["claim", *VERDICTS, "no verdict"], verdict_counts(table))]
    lines += crosscheck_lines(frame)
    metric_cols = [c for c in table.metrics if c not in ("message",)]
    lines += ["", "## Every job", "",
              "The same table is in `summary.csv` and `summary.parquet` beside this report.", "",
              md_table(["job", *table.swept, "status", *metric_cols, *table.claims],
                       frame.reindex(columns=["job", *table.swept, "status", *metric_cols, *table.claims])
                       .itertuples(index=False))]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{n}]({runfiles.FIGURES}/{n})" for n in figures]
    commits = sorted({str(c) for c in frame.get("git_commit", pd.Series(dtype=object)).dropna()})
    dirty = bool(frame.get("git_dirty", pd.Series(dtype=object)).fillna(False).astype(bool).any())
    if commits:
        lines += ["", "## Provenance", "", f"Git commit(s): {', '.join(c[:12] for c in commits)}"
                  + (" (with uncommitted changes in some jobs)" if dirty else "") + "; "
                  f"job wall time total {fmt(float(pd.to_numeric(frame['wall_time_s'], errors='coerce').sum()))} s. "
                  "Per job: config hash, package versions, seeds in `<job>/provenance.json`."]
    return "\n".join(lines) + "\n"


def crosscheck_lines(frame: pd.DataFrame) -> list[str]:
    """How the jobs' verdicts fared when each job was repeated by a second integrator (sim.crosscheck)."""
    if "crosscheck_fragile" not in frame.columns:
        return []
    checked = frame[frame["crosscheck_fragile"].notna()]

    def jobs_with(column: str) -> str:
        hits = checked[checked[column].astype(str) != ""]
        return "none" if hits.empty else "; ".join(f"job {j}: {v}" for j, v in zip(hits["job"], hits[column]))

    return ["", "## Cross-check", "",
            f"{len(checked)} of {len(frame)} jobs were repeated by a second integrator at 100 x tighter "
            f"tolerances (`sim.crosscheck`). Fragile verdicts: {jobs_with('crosscheck_fragile')}. Unconfirmed "
            f"verdicts: {jobs_with('crosscheck_unconfirmed')}. Metrics that disagree: "
            f"{jobs_with('crosscheck_disagreeing')}."]


def _unique(values: pd.Series) -> list:
    return sorted(values.dropna().unique(), key=sweep_figs._sort_key)
