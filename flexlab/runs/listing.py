"""The results under a folder, one row each: ``python -m flexlab.runs [FOLDER]`` (default ``experiments/runs``).

Each run, each sweep job, each comparison and its variant runs, each Monte Carlo job and observer
certificate under ``FOLDER`` (told apart by :func:`flexlab.runs.runfiles.folder_kind`; a folder of none
of these kinds is looked into, so ``experiments/`` lists its runs and sweeps) is one row: when it finished,
its name, the overrides it was run with, its status, its headline metrics and its verdicts.  Only files are
read (nothing is rebuilt or checked: ``flexlab.load`` does that for one run), so a listing is quick and
lists unfinished jobs too (status ``incomplete``).  ``--csv`` prints the same rows as CSV.  A missing
folder is one line and exit status 2; a folder holding no result (or no ``experiments/runs`` yet), one line
(``no runs in FOLDER``).
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

from flexlab.runs import runfiles

HEADLINE = ("max_abs_s1_final", "rms_s1_final", "max_abs_u", "fraction_bounded")  # shown when a result has them
COLUMNS = ("time", "folder", "kind", "name", "overrides", "status", *HEADLINE, "verdicts")
INCOMPLETE = "incomplete"  # no provenance.json: killed, or still running (flexlab.runs.jobstate's word)
DEFAULT = Path("experiments/runs")  # where a run goes (conf/config.yaml's hydra.run.dir)
MAX_DEPTH = 3  # folders of no kind looked into: experiments/ -> runs/ -> a run


@dataclass
class Row:
    """One result as the listing shows it."""

    folder: Path
    kind: str
    time: str = ""
    name: str = ""
    overrides: list[str] = field(default_factory=list)
    status: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)

    def values(self, base: Path) -> dict[str, Any]:
        """The row's cells, the folder relative to ``base``."""
        try:
            where = self.folder.relative_to(base).as_posix() or "."
        except ValueError:
            where = str(self.folder)
        return {"time": self.time, "folder": where, "kind": self.kind, "name": self.name,
                "overrides": " ".join(self.overrides), "status": self.status,
                **{k: self.metrics.get(k) for k in HEADLINE},
                "verdicts": " ".join(f"{claim}={verdict}" for claim, verdict in self.verdicts.items())}


def _json(path: Path) -> Any:
    try:
        return runfiles.read_json(path)
    except (OSError, ValueError):
        return None


def read_row(folder: Path, kind: str) -> Row:
    """The row of the result in ``folder`` (of ``kind``), from its files alone."""
    files = runfiles.RunFolder(folder)
    record = _json(files.provenance) or {}
    row = Row(folder, kind)
    finished = record.get("finished_at")
    stamp = datetime.fromisoformat(finished) if finished else datetime.fromtimestamp(folder.stat().st_mtime,
                                                                                      timezone.utc)
    row.time = stamp.astimezone(timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
    config_file = next((p for p in (files.config, folder / ".hydra" / "config.yaml") if p.exists()), None)
    config = runfiles.read_yaml(config_file) if config_file else {}
    row.name = str((config.get("run") or {}).get("name") or "")
    overrides = record.get("overrides")
    if overrides is None and files.hydra_overrides.exists():
        overrides = runfiles.read_yaml(files.hydra_overrides)
    row.overrides = [str(o) for o in overrides or []]
    metrics = _json(files.metrics) or {}
    row.metrics = {k: metrics[k] for k in HEADLINE if isinstance(metrics.get(k), (int, float))}
    if not record:
        row.status = INCOMPLETE
    else:
        row.status = str(record.get("status") or metrics.get("status") or "")
    claims = _json(runfiles.ComparisonFolder(folder).summary if kind == runfiles.COMPARISON_JOB else files.claims)
    if isinstance(claims, dict):  # a comparison's summary holds its claims
        claims = claims.get("claims") or []
    row.verdicts = {str(c["id"]): str(c["verdict"]) for c in claims or [] if isinstance(c, dict) and "id" in c}
    return row


def _variant_folders(folder: Path) -> list[Path]:
    """A comparison's variant run folders in the order it ran them (``variants/<label>``; a comparison per
    scenario: ``scenarios/<name>/variants/<label>``)."""
    files = runfiles.ComparisonFolder(folder)
    summary = _json(files.summary) or {}
    if "scenarios" in summary:
        return [v for name in summary["scenarios"] for v in _variant_folders(folder / "scenarios" / name)]
    found = [files.variant(label).root for label in summary.get("metrics") or {}]
    return [p for p in found if runfiles.folder_kind(p) == runfiles.RUN]


def _with_variants(folder: Path, kind: str) -> Iterator[Row]:
    """The row of ``folder``, then a comparison's variants."""
    yield read_row(folder, kind)
    if kind == runfiles.COMPARISON_JOB:
        for variant in _variant_folders(folder):
            yield read_row(variant, "variant")


def results(folder: Path, depth: int = 0) -> Iterator[Row]:
    """Every result in and under ``folder``, in name order (a folder name starts with its date)."""
    folder = Path(folder)
    kind = runfiles.folder_kind(folder)
    if kind == runfiles.SWEEP:
        for job in runfiles.SweepFolder(folder).jobs().values():  # a job killed early has no kind yet
            yield from _with_variants(job.root, runfiles.folder_kind(job.root) or "sweep job")
        return
    if kind is not None:
        yield from _with_variants(folder, kind)
        return
    if depth < MAX_DEPTH and folder.is_dir():
        for child in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
            yield from results(child, depth + 1)


def as_text(rows: list[Row], base: Path) -> str:
    """The rows as an aligned plain-text table, only the columns some row fills ("not applicable": n/a)."""
    cells = [{k: _cell(v).replace("=not applicable", "=n/a") for k, v in row.values(base).items()} for row in rows]
    shown = [c for c in COLUMNS if any(r[c] for r in cells)]
    widths = {c: max(len(c), *(len(r[c]) for r in cells)) for c in shown}
    lines = ["  ".join(c.ljust(widths[c]) for c in shown).rstrip()]
    lines += ["  ".join(r[c].ljust(widths[c]) for c in shown).rstrip() for r in cells]
    return "\n".join(lines) + "\n"


def as_csv(rows: list[Row], base: Path) -> str:
    """The rows as CSV, every column, numbers at full precision."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if v is None else v for k, v in row.values(base).items()})
    return out.getvalue()


def _cell(value: Any) -> str:
    if value is None:
        return ""
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def main(argv: list[str] | None = None) -> int:
    """``python -m flexlab.runs [FOLDER] [--csv]``: print the table; the exit status (2: no such folder)."""
    parser = argparse.ArgumentParser(prog="python -m flexlab.runs", description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, nargs="?", default=None,
                        help=f"a folder of runs, a sweep or a comparison (default {DEFAULT})")
    parser.add_argument("--csv", action="store_true", help="print CSV instead of a table")
    args = parser.parse_args(argv)
    if args.folder is None:  # the default folder is missing until the first run: not an error
        args.folder = DEFAULT
        if not DEFAULT.exists():
            print(f"flexlab.runs: no runs in {DEFAULT}")
            return 0
    if not args.folder.is_dir():
        print(f"flexlab.runs: no such folder: {args.folder}", file=sys.stderr)
        return 2
    rows = list(results(args.folder))
    if not rows:  # not an error: nothing has been run there yet
        print(f"flexlab.runs: no runs in {args.folder}")
        return 0
    base = args.folder if runfiles.folder_kind(args.folder) is None else args.folder.parent
    sys.stdout.write(as_csv(rows, base) if args.csv else as_text(rows, base))
    return 0
