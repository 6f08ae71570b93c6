"""A job other than one simulation, run from Python (``flexlab.run``), and what it left in its folder.

``flexlab.run`` hands a config that asks for a comparison, a Monte Carlo study, a tuning search, a fair
comparison or an observer certificate to the kind :data:`flexlab.jobs.kinds.JOB_KINDS` chooses, as
``python -m flexlab`` does: the kind writes its folder, then ``provenance.json`` is written last, with the
folder locked throughout.  The :class:`JobOutcome` reads that folder: its report, its claims, a
comparison's variants as runs (``runs``), a Monte Carlo job's table (``samples``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.base import Compose, Job, JobKind
from flexlab.jobs.compare import readback as compare_readback
from flexlab.jobs.run.readback import load
from flexlab.report import outcome_summary
from flexlab.runs import jobstate, runfiles, runlock

if TYPE_CHECKING:
    import pandas as pd

    from flexlab.jobs.run.simulate import RunOutcome


@dataclass(repr=False)
class JobOutcome:
    """A finished job: its kind, folder, status and config; the rest is read from the folder when asked."""

    kind: str
    folder: Path
    status: str
    cfg: FlexlabConfig

    @property
    def report(self) -> str:
        """The job's ``report.md``."""
        return runfiles.RunFolder(self.folder).report.read_text(encoding="utf-8")

    @property
    def metrics(self) -> dict[str, Any]:
        """The job's ``metrics.json`` (a Monte Carlo job's totals); empty for a job that writes none."""
        path = runfiles.RunFolder(self.folder).metrics
        return runfiles.read_json(path) if path.exists() else {}

    @property
    def claims(self) -> list[dict]:
        """The job's judged claims, as their files hold them (a comparison's are in ``comparison.json``)."""
        summary, claims = runfiles.ComparisonFolder(self.folder).summary, runfiles.RunFolder(self.folder).claims
        if summary.exists():
            return list(runfiles.read_json(summary).get("claims") or [])
        return runfiles.read_json(claims) if claims.exists() else []

    @property
    def runs(self) -> dict[str, RunOutcome]:
        """A comparison's variants, each read back as a run (keyed ``<scenario>/<label>`` per scenario)."""
        if not runfiles.ComparisonFolder(self.folder).summary.exists():
            return {}
        return {folder.relative_to(self.folder).as_posix().replace("scenarios/", "").replace("/variants", "")
                .removeprefix("variants/"): load(folder) for folder in compare_readback.variant_folders(self.folder)}

    @property
    def samples(self) -> pd.DataFrame:
        """A Monte Carlo job's table, a row per simulation (``samples.parquet``)."""
        import pandas as pd  # only a Monte Carlo job's reader needs it

        return pd.read_parquet(runfiles.RunFolder(self.folder).samples)

    def _title(self) -> str:
        return f"flexlab {self.kind} job {self.cfg.run.name} ({self.folder})"

    def __repr__(self) -> str:
        return outcome_summary.short_repr(f"JobOutcome[{self.kind}]", str(self.folder), self.status, self.metrics,
                                          self.claims)

    def _repr_markdown_(self) -> str:
        return outcome_summary.markdown(self._title(), self.status, self.metrics, self.claims)

    def _repr_html_(self) -> str:
        return outcome_summary.as_html(self._title(), self.status, self.metrics, self.claims)


def run_job(kind: JobKind, cfg: FlexlabConfig, overrides: list[str], folder: Path, compose: Compose) -> JobOutcome:
    """Run ``cfg``'s job of ``kind`` into ``folder`` (locked meanwhile), provenance last; what it left."""
    folder = Path(folder)
    start = time.perf_counter()
    with runlock.FolderLock(folder):
        runfiles.remove_stale_tmp(folder)
        jobstate.begin(folder)
        status = kind.run(Job(cfg, overrides, folder, compose))
        jobstate.record_provenance(folder, cfg, complete=True, status=status, seeds=kind.seeds(cfg),
                                   wall_time_s=time.perf_counter() - start, overrides=overrides)
    return JobOutcome(kind.name, folder, status, cfg)
