"""A sweep folder -> one table, a row per job: overridden values, metrics, claim verdicts, status.

Everything is read from the job folders (through :mod:`flexlab.runs.runfiles`),
never from memory, so the same table comes out after the sweep (the Hydra
callback), on demand (``python -m flexlab.rerender``) and after a resume.  No
job is dropped: a job that was killed has status ``incomplete``, a planned job
with no folder ``missing``, and a folder whose recorded config hash is not the
one the sweep now defines for that job ``stale`` (its numbers answer another
question, so none are shown); all of them still count.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from flexlab.claims import floor as accuracy
from flexlab.claims.crosscheck import CrossCheck
from flexlab.config.schema import SimConfig
from flexlab.jobs.sweep.plan import planned_overrides
from flexlab.runs import jobstate, runfiles, runlock
from flexlab.runs.provenance import TIMING_KEYS

CLAIM_PREFIX = "claim:"
META_COLUMNS = ("job", "status", "message")
NOT_PLOTTED = ("t_stop", "t_end")  # null / the horizon for every completed run, by definition
PROVENANCE_COLUMNS = ("config_hash", "wall_time_s", "git_commit", "git_dirty", "job_dir")
# With sim.crosscheck: the job's fragile and unconfirmed claims and disagreeing metrics (comma-separated; "" none).
CROSSCHECK_COLUMNS = ("crosscheck_fragile", "crosscheck_unconfirmed", "crosscheck_disagreeing")
# The accuracy floor of each floored metric (flexlab.claims.floor): "floor:max_abs_s1_final", ...
FLOOR_PREFIX = "floor:"
FLOOR_COLUMNS = tuple(f"{FLOOR_PREFIX}{m}" for m in accuracy.FLOORED)


@dataclass
class SweepTable:
    """The per-job table and what the report needs to know about its columns."""

    frame: pd.DataFrame
    swept: list[str]  # override keys whose values differ between jobs
    fixed: dict[str, Any]  # override keys with one value for every job
    metrics: list[str]  # metric columns, in first-seen order
    claims: list[str]  # claim columns ("claim:<id>")
    planned: int | None  # number of jobs the sweep defines (None: sweeper unknown)
    notes: list[str] = field(default_factory=list)


def override_key(override: str) -> str:
    """``+experiment=paper`` -> ``experiment``; ``controller.tau2=0.01`` -> ``controller.tau2``."""
    return override.split("=", 1)[0].lstrip("+~")


def override_value(override: str) -> Any:
    """The override's value as YAML reads it (numbers as numbers); lists stay as their text."""
    text = override.split("=", 1)[1] if "=" in override else ""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (int, float, bool, str)) or value is None else text


def read_claims(path: Path) -> dict[str, str]:
    """Claim id -> verdict from ``claims.json``: a list of claims, {"claims": [...]}, or {id: claim}."""
    if not Path(path).exists():
        return {}
    data = runfiles.read_json(path)
    if isinstance(data, dict) and isinstance(data.get("claims"), list):
        data = data["claims"]
    if isinstance(data, dict):
        data = [{"id": k, **(v if isinstance(v, dict) else {"verdict": v})} for k, v in data.items()]
    return {str(c["id"]): str(c.get("verdict")) for c in data if isinstance(c, dict) and "id" in c}


def claim_detail(path: Path, claim_id: str) -> str | None:
    """The ``detail`` line of one claim in ``claims.json`` (None: no such file or claim)."""
    if not Path(path).exists():
        return None
    data = runfiles.read_json(path)
    if isinstance(data, dict):
        data = data.get("claims", [{"id": k, **v} for k, v in data.items() if isinstance(v, dict)])
    return next((str(c.get("detail", "")) for c in data if isinstance(c, dict) and c.get("id") == claim_id), None)


UNCHECKED = object()  # no expected config hash: the sweep's jobs are not known


def job_row(num: int, run: runfiles.RunFolder | None, overrides: list[str],
            expected: str | None | object = UNCHECKED) -> dict[str, Any]:
    """One job's row; its metrics are read only if the job recorded an outcome for the ``expected`` config hash."""
    row: dict[str, Any] = {"job": num}
    row.update({override_key(o): override_value(o) for o in overrides})
    if run is None:
        return {**row, "status": jobstate.MISSING, "message": "planned but never started"}
    row["job_dir"] = str(run.root)
    record = _read(run.provenance)
    if record is None:
        pid = runlock.holder(run.root)
        message = (f"being written by another process (pid {pid})" if pid else
                   "no provenance.json: the job did not finish")
        return {**row, "status": jobstate.INCOMPLETE, "message": message}
    if is_stale(record, expected):
        recorded = " ".join(record.get("overrides") or [])
        return {**row, "status": jobstate.STALE,
                "message": f"the folder holds the result of another configuration (config hash "
                           f"{record.get('config_hash')}, not {expected}; run with: {recorded}); "
                           "rerunning the sweep recomputes it"}
    metrics = _read(run.metrics) or {}
    row.update({k: v for k, v in metrics.items() if k not in row})
    row["status"] = metrics.get("status", record.get("status"))
    row.update({f"{CLAIM_PREFIX}{k}": v for k, v in read_claims(run.claims).items()})
    checked = _read(run.crosscheck)
    row.update({f"{FLOOR_PREFIX}{k}": v for k, v in job_floors(run, checked).items() if k in metrics})
    if checked is not None:
        row.update({column: ", ".join(checked.get(key) or []) for column, key in
                    zip(CROSSCHECK_COLUMNS, ("fragile_claims", "unconfirmed_claims", "disagreeing_metrics"))})
    git = record.get("git") or {}
    row.update(config_hash=record.get("config_hash"), wall_time_s=record.get("wall_time_s"),
               git_commit=git.get("commit"), git_dirty=git.get("dirty"))
    return row


def job_floors(run: runfiles.RunFolder, checked: dict | None) -> dict[str, float]:
    """The job's accuracy floors (:func:`flexlab.claims.floor.floors`): from its cross-check when it ran one,
    else from the tolerances in its ``config.yaml`` (none when that is missing)."""
    sim = (runfiles.read_yaml(run.config) or {}).get("sim") if run.config.exists() else None
    if not isinstance(sim, dict) or not all(isinstance(sim.get(k), (int, float)) for k in ("rtol", "atol")):
        return {}
    record = CrossCheck.from_dict(checked) if checked and checked.get("metrics") else None
    return accuracy.floors(SimConfig(rtol=float(sim["rtol"]), atol=float(sim["atol"])), record)


def is_stale(record: dict | None, expected: str | None | object) -> bool:
    """Does a job's provenance record another config hash than the sweep now defines for the job?"""
    return record is not None and expected is not UNCHECKED and record.get("config_hash") != expected


def _read(path: Path) -> dict | None:
    try:
        return runfiles.read_json(path) if Path(path).exists() else None
    except (OSError, ValueError):
        return None


def _job_overrides(run: runfiles.RunFolder, planned: list[str] | None) -> list[str]:
    if run.hydra_overrides.exists():
        return [str(o) for o in runfiles.read_yaml(run.hydra_overrides)]
    return list(planned or [])


def sweep_table(sweep_dir: Path, expected: dict[int, str | None] | None = None) -> SweepTable:
    """Read every job of the sweep in ``sweep_dir`` into one table.

    ``expected``: job number -> the config hash the sweep defines for it now
    (:func:`flexlab.jobs.sweep.plan.expected_hashes`); a job folder recording
    another hash is ``stale``.  None: not checked.
    """
    folder = runfiles.SweepFolder(Path(sweep_dir))
    if not folder.root.is_dir():
        raise FileNotFoundError(f"no sweep folder at {folder.root}")
    plan = planned_overrides(folder.multirun)
    found = folder.jobs()
    numbers = sorted(set(found) | set(range(len(plan or []))))
    if not numbers:
        raise FileNotFoundError(f"{folder.root} holds no job folders (0/, 1/, ...) and no multirun.yaml")
    notes = []
    if plan is not None and (extra := [n for n in found if n >= len(plan)]):
        notes.append(f"job folders {extra} are beyond the {len(plan)} jobs this sweep defines "
                     "(left from an earlier, larger sweep in the same folder); they are listed too")
    rows = []
    for n in numbers:
        planned = plan[n] if plan is not None and n < len(plan) else None
        run = found.get(n)
        wanted = expected.get(n, UNCHECKED) if expected is not None else UNCHECKED
        # A stale folder's own overrides are another job's: the row shows what this job is.
        own = run is not None and not (planned is not None and is_stale(_read(run.provenance), wanted))
        rows.append(job_row(n, run, _job_overrides(run, planned) if own else planned or [], wanted))
    frame = pd.DataFrame(rows)
    override_keys = _override_keys(plan, found)
    swept = [k for k in override_keys if frame[k].astype(str).nunique(dropna=False) > 1]
    fixed = {k: frame[k].dropna().iloc[0] if frame[k].notna().any() else None
             for k in override_keys if k not in swept}
    claims = [c for c in frame.columns if c.startswith(CLAIM_PREFIX)]
    metrics = [c for c in frame.columns
               if c not in (*META_COLUMNS, *PROVENANCE_COLUMNS, *CROSSCHECK_COLUMNS, *FLOOR_COLUMNS, *override_keys,
                            *claims)]
    columns = ["job", *swept, "status", *metrics, *claims, *CROSSCHECK_COLUMNS, *FLOOR_COLUMNS, "message", *fixed,
               *PROVENANCE_COLUMNS]
    frame = frame.reindex(columns=list(dict.fromkeys(c for c in columns if c in frame.columns)))
    return SweepTable(frame=frame, swept=swept, fixed=fixed, metrics=metrics, claims=claims,
                      planned=None if plan is None else len(plan), notes=notes)


def _override_keys(plan, found) -> list[str]:
    """Every override key of any job, in the order the overrides were given."""
    keys: list[str] = []
    for overrides in [*(plan or []), *(_job_overrides(r, None) for r in found.values())]:
        keys += [override_key(o) for o in overrides]
    return list(dict.fromkeys(keys))


def numeric_metrics(table: SweepTable) -> list[str]:
    """Metric columns holding numbers that differ between jobs (timing excluded: it measures the machine)."""
    out = []
    for c in table.metrics:
        if c in TIMING_KEYS or c in NOT_PLOTTED or table.frame[c].map(lambda v: isinstance(v, str)).any():
            continue
        values = pd.to_numeric(table.frame[c], errors="coerce")
        if values.notna().any() and values.nunique(dropna=False) > 1:
            out.append(c)
    return out


def is_number(value: Any) -> bool:
    """A finite real number, numpy scalars included, booleans not."""
    return (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
            and math.isfinite(value))
