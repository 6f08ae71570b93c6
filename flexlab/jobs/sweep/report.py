"""The comparison report of a sweep: summary table (parquet + CSV), figures, ``report.md``.

Generated from the sweep folder alone, after every multirun (the Hydra
callback) and on demand (``python -m flexlab.rerender <sweep_dir>``).  Jobs are
ranked by the primary metric (smaller is better, or larger with ``maximize``)
by the rules of a comparison: only completed jobs; a value below its job's
accuracy floor (:mod:`flexlab.claims.floor`) is written ``< floor`` and never
ranked; and only jobs at equal effort are called best: with a ``budget`` on max
|u| (``hydra.callbacks.sweep_report.budget``) the jobs within it, the others
shown with their effort relative to it; without one the jobs are only ordered,
each beside its effort, and none is called best.  Every other job is counted
and listed with its status and message (a stopped run: the signal group that
crossed its bound).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pandas as pd

from flexlab.claims import floor as accuracy
from flexlab.jobs.sweep import figures as sweep_figs, labels, plan
from flexlab.jobs.sweep.aggregate import (CLAIM_PREFIX, FLOOR_PREFIX, SweepTable, claim_detail, numeric_metrics,
                                          sweep_table)
from flexlab.report.figures import write_figures
from flexlab.report.markdown import fmt, table as md_table
from flexlab.runs import runfiles, runlock

PRIMARY_METRIC = "max_abs_s1_final"
EFFORT = "max_abs_u"  # the effort a comparison's budget bounds (comparison.budget, tune.budget)
BUDGET_KEY = "hydra.callbacks.sweep_report.budget"
RANKED = 3  # best and worst configurations shown
BOUNDED_CLAIM = "P3"  # all closed-loop signals bounded: a complete run that fails it is not a bounded run
DETAIL_CHARS = 240  # of a claim's detail shown in a table cell (the whole line is in the job's claims.json)


def write_sweep_report(sweep_dir: Path, primary: str = PRIMARY_METRIC, title: str | None = None,
                       maximize: bool = False, expected: dict[int, str | None] | None = None,
                       budget: float | None = None) -> runfiles.SweepFolder:
    """Read the sweep, write its table, figures and report; ``budget``: the effort (max |u|) the jobs are
    ranked within (None: ordered only).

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
                      else expected, budget)
    return folder


def _write_report(folder: runfiles.SweepFolder, primary: str, title: str | None, maximize: bool,
                  expected: dict[int, str | None] | None, budget: float | None) -> None:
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
                                                    maximize, unbounded=unbounded_jobs(folder, table), budget=budget))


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


def ranked(table: SweepTable, primary: str, maximize: bool = False, budget: float | None = None) -> pd.DataFrame:
    """Completed jobs that may be ranked by the primary metric, in its order (best first): its value above
    the job's accuracy floor and, with a ``budget``, max |u| within it."""
    frame = table.frame
    if primary not in frame.columns:
        return frame.iloc[:0]
    values = pd.to_numeric(frame[primary], errors="coerce").where(frame["status"] == "ok")
    values = values.where(~below_floor(frame, primary))
    if budget is not None:
        values = values.where(within_budget(frame, budget))
    if maximize:
        values = -values
    return frame.assign(_v=values).dropna(subset=["_v"]).sort_values(["_v", "job"]).drop(columns="_v")


def below_floor(frame: pd.DataFrame, metric: str) -> pd.Series:
    """Per job: is its ``metric`` below the job's accuracy floor (unresolved, so never ranked)?"""
    column = f"{FLOOR_PREFIX}{metric}"
    if metric not in frame.columns or column not in frame.columns:
        return pd.Series(False, index=frame.index)
    return pd.Series([accuracy.below(v, _number(f)) for v, f in zip(frame[metric], frame[column])], index=frame.index)


def within_budget(frame: pd.DataFrame, budget: float) -> pd.Series:
    """Per job: did its max |u| stay within ``budget`` (an unknown effort did not)?"""
    effort = pd.to_numeric(frame[EFFORT], errors="coerce") if EFFORT in frame.columns else \
        pd.Series(float("nan"), index=frame.index)
    return effort.le(budget)


def effort_cell(value, budget: float | None) -> str:
    """A job's max |u|, with ``(2.1× budget)`` when it is beyond the budget."""
    v = _number(value)
    if v is None:
        return "—"
    return fmt(v) + (f" ({v / budget:.3g}× budget)" if budget is not None and v > budget else "")


def metric_cell(row: pd.Series, metric: str) -> str:
    """A metric's value, or ``< floor`` when it is below the job's accuracy floor."""
    return accuracy.shown(row.get(metric), _number(row.get(f"{FLOOR_PREFIX}{metric}")), fmt) \
        if _number(row.get(metric)) is not None else fmt(row.get(metric))


def _number(v) -> float | None:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return None if v != v else v


VERDICTS = ("holds", "fails", "inconclusive", "not applicable")


def verdict_counts(table: SweepTable) -> list[tuple]:
    """(claim, holds, fails, inconclusive, not applicable, no verdict) per claim column."""
    out = []
    for c in table.claims:
        counts = Counter(v for v in table.frame[c] if isinstance(v, str))
        missing = int(table.frame[c].map(lambda v: not isinstance(v, str)).sum())
        out.append((c[len(CLAIM_PREFIX):], *(counts.get(v, 0) for v in VERDICTS), missing))
    return out


def ranking_lines(table: SweepTable, primary: str, maximize: bool, budget: float | None) -> list[str]:
    """The ranking section: with a budget, the best and worst within it and the jobs outside it; without,
    the jobs ordered beside their effort and never called best; and the values below their floor."""
    frame = table.frame
    if primary not in frame.columns:
        return ["", f"No job reports `{primary}`: rank by another metric with `--primary`."]
    order = ranked(table, primary, maximize, budget)
    cols = ["job", *table.swept, "status", primary, EFFORT]

    def rows(part: pd.DataFrame):
        return [(*(r[c] for c in cols[:-2]), metric_cell(r, primary), effort_cell(r.get(EFFORT), budget))
                for _, r in part.reindex(columns=list(dict.fromkeys([*cols, f"{FLOOR_PREFIX}{primary}"]))).iterrows()]

    direction = "largest" if maximize else "smallest"
    if budget is not None:
        head = (f"Completed jobs within the budget max |u| ≤ {budget:g} (`{BUDGET_KEY}`), at equal effort, ranked "
                f"by `{primary}` (values above their accuracy floor only)")
        names = ("## Ranking at equal effort", f"{head}, best first:", f"Best {RANKED} of them:",
                 f"Worst {RANKED} of them:")
    else:
        effort = ("each job's max |u| is beside it" if EFFORT in frame.columns else
                  "the jobs record no max |u|, so their efforts are not known to be equal")
        head = (f"Completed jobs ordered by `{primary}`, {direction} first, **at unequal effort**: {effort}, and "
                f"none is called best (`{BUDGET_KEY}` ranks the jobs within a budget); values above their accuracy "
                "floor only")
        names = (f"## Ordered by `{primary}`", f"{head}:", f"First {RANKED} in that order:", f"Last {RANKED}:")
    lines = ["", names[0], ""]
    if order.empty:
        lines += [f"{head}: none."]
    elif len(order) <= 2 * RANKED:
        lines += [names[1], "", md_table(cols, rows(order))]
    else:
        lines += [f"{head}.", "", names[2], "", md_table(cols, rows(order.head(RANKED))), "", names[3], "",
                  md_table(cols, rows(order.tail(RANKED).iloc[::-1]))]
    done = frame[pd.to_numeric(frame[primary], errors="coerce").notna() & (frame["status"] == "ok")]
    low = done[below_floor(done, primary)]
    outside = done[~below_floor(done, primary) & ~within_budget(done, budget)] if budget is not None else done.iloc[:0]
    if len(low) or len(outside):
        lines += ["", "Not ranked: completed jobs whose value is below its accuracy floor (`< floor`: what the "
                  "integrator resolves, not the system)" + (" or whose max |u| is outside the budget (N× budget)"
                                                             if budget is not None else "") + ":", "",
                  md_table(cols, rows(pd.concat([low, outside]).sort_values("job")))]
    return lines


def sweep_report(table: SweepTable, primary: str, figures: list[str], title: str, maximize: bool = False,
                 unbounded: dict[int, str] | None = None, budget: float | None = None) -> str:
    """The markdown text of the comparison report; ``unbounded``: job -> P3's detail, for the complete
    jobs whose P3 fails (:func:`unbounded_jobs`); ``budget``: the max |u| jobs are ranked within (None: the
    jobs are ordered at unequal effort, none called best)."""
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
    lines += ranking_lines(table, primary, maximize, budget)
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
    shown = frame.copy()
    for c in metric_cols:
        if f"{FLOOR_PREFIX}{c}" in shown.columns:
            shown[c] = [metric_cell(r, c) for _, r in frame.iterrows()]
    lines += ["", "## Every job", "",
              "The same table is in `summary.csv` and `summary.parquet` beside this report (with each job's "
              f"accuracy floors, `{FLOOR_PREFIX}<metric>`); `< floor`: below what the job's integrator resolves.", "",
              md_table(["job", *table.swept, "status", *metric_cols, *table.claims],
                       shown.reindex(columns=["job", *table.swept, "status", *metric_cols, *table.claims])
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
