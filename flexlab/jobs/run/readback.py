"""A finished run read back from its folder (``flexlab.load``), checked to be what it says.

A folder is read back only if it is what it says: a finished run
(``provenance.json`` marks it complete) whose files are those its provenance's
manifest lists (names and sha256), whose ``config.yaml`` has the config hash
the provenance recorded, whose time series holds the signals of the loop that
config builds, and whose ``metrics.json`` is what those signals give.  The
loop is rebuilt from the config rather than stored: it is the code's own
reading of the config (no second description to keep in step), and building
it is cheap (symbolic, no compilation).  A failed check raises
:class:`LoadError`, one line naming the file.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from flexlab.claims import Claim
from flexlab.claims.crosscheck import CrossCheck
from flexlab.config import ConfigError
from flexlab.config.readback import read_config
from flexlab.jobs.run.simulate import RunOutcome
from flexlab.metrics import compute_metrics
from flexlab.registry import load_plugins
from flexlab.runs import runfiles
from flexlab.runs.provenance import comparable, config_hash, manifest_mismatch
from flexlab.sim import build_closed_loop
from flexlab.sim.result import SimResult, Status

KIND_WORDS = {runfiles.SWEEP: "a sweep folder (its jobs are run folders: load one of them, 0/, 1/, ...)",
              runfiles.COMPARISON_JOB: "a comparison job's folder (each variant is a run folder under variants/)",
              runfiles.MONTECARLO_JOB: "a Monte Carlo job's folder (its table is samples.parquet)",
              runfiles.CERTIFICATE: "an observer certificate's folder (claims without a simulation)"}


class LoadError(ValueError):
    """A folder that is not a finished run, or whose files disagree; the message names the file."""


def load(run_dir: runfiles.RunFolder | Path | str) -> RunOutcome:
    """The finished run in ``run_dir`` (a path, or the folder ``outcome.write`` returned), read back from its
    files and checked (see the module's docstring)."""
    folder = run_dir.root if isinstance(run_dir, runfiles.RunFolder) else Path(run_dir)
    kind = runfiles.folder_kind(folder)
    if kind != runfiles.RUN:
        what = KIND_WORDS.get(kind, f"not a run folder (no {runfiles.CONFIG} with {runfiles.TIMESERIES})"
                              if folder.is_dir() else "not a folder")
        raise LoadError(f"{folder} is {what}")
    files = runfiles.RunFolder(folder)
    for path in (files.metrics, files.claims, files.provenance):
        if not path.exists():
            raise LoadError(f"{folder}: no {path.name}: the run did not finish")
    record = runfiles.read_json(files.provenance)
    if not record.get("complete"):
        raise LoadError(f"{files.provenance}: the run did not complete (status {record.get('status')!r})")
    if problem := manifest_mismatch(folder, record, digests=False):
        raise LoadError(problem)
    load_plugins()
    try:
        cfg = read_config(files.config)
    except ConfigError as err:
        raise LoadError(f"{files.config}: {err}") from None
    if (found := config_hash(cfg)) != record.get("config_hash"):
        raise LoadError(f"{files.config} is not the config this run recorded: its hash is {found}, "
                        f"{files.provenance.name} says {record.get('config_hash')} (edited after the run?)")
    loop = build_closed_loop(cfg)
    frame = pd.read_parquet(files.timeseries)
    if missing := [name for name in ["t", *loop.signal_names] if name not in frame.columns]:
        raise LoadError(f"{files.timeseries} lacks {missing}, signals of the loop its config builds "
                        "(written by another flexlab version?)")
    metrics = runfiles.read_json(files.metrics)
    result = _result(frame, loop, metrics)
    _check_metrics(files, result, cfg, loop, metrics)
    claims = [Claim.from_dict(c) for c in runfiles.read_json(files.claims)]
    checked = CrossCheck.from_dict(runfiles.read_json(files.crosscheck)) if files.crosscheck.exists() else None
    if problem := manifest_mismatch(folder, record):  # last: the checks above say more about what differs
        raise LoadError(problem)
    timings = {"simulation (metrics.json)": metrics.get("sim_wall_time_s") or 0.0,
               "whole job (provenance.json)": record.get("wall_time_s") or 0.0}
    return RunOutcome(cfg, loop, result, metrics, timings, claims, overrides=list(record.get("overrides") or []),
                      crosscheck=checked)


def _result(frame: pd.DataFrame, loop, metrics: dict) -> SimResult:
    """The SimResult the table came from; ``states`` holds the states the table logs (weight vectors are
    logged as their norms), ``signals`` every logged signal."""
    logged = [name for name in loop.state_names if name in frame.columns]
    return SimResult(t=frame["t"].to_numpy(), states=frame[logged].to_numpy(), state_names=logged,
                     signals={name: frame[name].to_numpy() for name in frame.columns if name != "t"},
                     status=Status(metrics["status"]), message=metrics.get("message") or "",
                     t_stop=metrics.get("t_stop"), wall_time_s=metrics.get("sim_wall_time_s") or 0.0)


def _check_metrics(files: runfiles.RunFolder, result, cfg, loop, metrics: dict) -> None:
    """``metrics.json`` must be what the time series gives (a table and metrics of the same run)."""
    again = runfiles.jsonable(comparable(compute_metrics(result, cfg, loop.layout)))
    for key, value in comparable(metrics).items():
        mine = again.get(key)
        same = (value == mine) or (isinstance(value, float) and isinstance(mine, float)
                                   and math.isclose(value, mine, rel_tol=1e-12, abs_tol=1e-300))
        if not same:
            raise LoadError(f"{files.metrics}: {key} = {value!r}, but {files.timeseries.name} gives {mine!r} "
                            "(the files are not of the same run)")


def write_csv(outcome: RunOutcome, folder: Path | str) -> Path:
    """The time series as CSV (``timeseries.csv``) in ``folder``, beside its parquet copy."""
    return runfiles.write_csv(runfiles.RunFolder(Path(folder)).timeseries_csv, outcome.frame)
