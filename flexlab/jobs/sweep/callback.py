"""The Hydra callback of every multirun: validate all jobs first, write the comparison report last.

Registered in ``conf/config.yaml`` under ``hydra.callbacks.sweep_report``.

- ``on_multirun_start``: every job's configuration is composed (as the
  launcher will) and validated, so a physically invalid value anywhere in the
  grid stops the sweep (exit status 2) before any job runs, naming the jobs
  and the key.  With ``run.publish=true`` in the sweep's config the publish
  folder must be declared, writable, and the source a clean commit.  Hydra
  turns exceptions raised by a callback into warnings, so this exits instead
  of raising.
- ``on_multirun_end`` receives no job results, so the report is built from the
  sweep folder's files (:mod:`flexlab.jobs.sweep.report`), exactly as
  ``python -m flexlab.rerender <sweep_dir>`` would, each job folder checked
  against the config hash the sweep defines for it.  A report that fails
  ends the sweep with exit status 1 and says why; with ``run.publish=true``
  the report is then published to ``publish_dir`` (:mod:`flexlab.runs.publish`).  A resume that
  finds the report made from exactly its inputs (every job complete for the config hash the
  sweep defines, the same ranking options, the same clean commit: ``.report_inputs.json``) does
  not make it again.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from flexlab.config import ConfigError
from flexlab.jobs.sweep import plan
from flexlab.runs import infolder, provenance, publish, runfiles, runguard

SHOWN = 10  # invalid jobs listed in the error
REPORT_INPUTS = ".report_inputs.json"  # what the sweep report in the folder was made from


class SweepReportCallback(Callback):
    """Validate every job before a multirun starts; write (and publish when asked) the sweep report when it ends."""
    def __init__(self, primary_metric: str = "max_abs_s1_final", maximize: bool = False,  # report.PRIMARY_METRIC
                 publish_dir: str | None = None, validate_first: bool = True, budget: float | None = None):
        self.primary_metric, self.maximize, self.publish_dir = primary_metric, maximize, publish_dir
        self.budget = None if budget is None else float(budget)
        self.validate_first = validate_first
        self._jobs: list[plan.PlannedJob] | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Exit 2 naming the invalid jobs before any runs (with ``validate_first``); check publishing is possible."""
        if self.budget is not None and not self.budget > 0:
            runguard.refuse(f"invalid configuration: hydra.callbacks.sweep_report.budget must be > 0 (a max |u|) "
                            f"or null, not {self.budget:g}")
        if self.validate_first:
            try:
                self._jobs = plan.planned_jobs(config)
            except ConfigError as err:  # the sweep as a whole (its size) is refused
                runguard.refuse(f"invalid configuration: {err}")
            if problems := invalid_jobs(self._jobs or []):
                shown = "\n  ".join(problems[:SHOWN])
                more = f"\n  ... and {len(problems) - SHOWN} more" if len(problems) > SHOWN else ""
                print(f"flexlab: invalid configuration in {len(problems)} job(s) of the sweep; no job was started:"
                      f"\n  {shown}{more}\n(hydra.callbacks.sweep_report.validate_first=false runs the valid jobs "
                      "and records the others with status 'invalid')", file=sys.stderr)
                sys.exit(2)
        if publishing(config):
            runguard.publish_allowed(self.publish_dir)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Write the sweep report from the folder's files, unless one made from these very results is there; publish it when asked."""
        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            jobs = self._jobs if self._jobs is not None else plan.planned_jobs(config)
            expected = None if jobs is None else {n: job.config_hash for n, job in enumerate(jobs)}
            inputs, stamp = self.report_inputs(sweep_dir, expected), sweep_dir / REPORT_INPUTS
            if inputs is not None and stamp.exists() and runfiles.read_json(stamp) == inputs:
                print(f"flexlab: sweep report up to date (made from these very results) -> "
                      f"{runfiles.SweepFolder(sweep_dir).report}")
                folder = None
            else:
                from flexlab.jobs.sweep.report import write_sweep_report  # pandas, matplotlib: here, not in every job

                infolder.remove(stamp)
                folder = write_sweep_report(sweep_dir, self.primary_metric, maximize=self.maximize,
                                            expected=expected or {}, budget=self.budget)
                if inputs is not None:
                    runfiles.write_json(stamp, {**inputs, "report_sha256": _sha256(folder.report)})
        except Exception as err:  # noqa: BLE001 - Hydra would print a warning and exit 0
            print(f"flexlab: the sweep report failed ({type(err).__name__}: {err}); the jobs' results are in "
                  f"{sweep_dir}. Regenerate it with `python -m flexlab.rerender {sweep_dir}`", file=sys.stderr)
            sys.exit(1)
        if folder is not None:
            print(f"flexlab: sweep report -> {folder.report}")
        if publishing(config):
            try:
                print(f"flexlab: published -> {publish.publish(sweep_dir, Path(self.publish_dir))}")
            except publish.PublishError as err:
                print(f"flexlab: not published: {err}", file=sys.stderr)
                sys.exit(2)

    def report_inputs(self, sweep_dir: Path, expected: dict[int, str | None] | None) -> dict | None:
        """What the report is made of, when that is fully known: every planned job complete for its
        hash, the ranking options, a clean commit of flexlab (None otherwise: the report is made)."""
        found = runfiles.SweepFolder(sweep_dir).jobs() if expected else {}  # wherever hydra.sweep.subdir put them
        if not expected or any(h is None or n not in found or found[n].complete_hash() != h
                               for n, h in expected.items()):
            return None
        git = provenance.git_state()
        if not git["commit"] or git["dirty"] is not False:
            return None
        report = runfiles.SweepFolder(sweep_dir).report
        return {"jobs": {str(n): h for n, h in expected.items()}, "primary_metric": self.primary_metric,
                "maximize": self.maximize, "budget": self.budget, "commit": git["commit"],
                "report_sha256": _sha256(report) if report.exists() else None}


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def publishing(config: DictConfig) -> bool:
    """Did the sweep ask for its report to be published (``run.publish=true``)?"""
    return bool(OmegaConf.select(config, "run.publish", default=False))


def invalid_jobs(jobs: list[plan.PlannedJob]) -> list[str]:
    """One line per invalid job (job number, overrides, error)."""
    return [f"job {num} ({' '.join(job.overrides)}): {job.error}" for num, job in enumerate(jobs) if job.error]
