"""The semiglobal job (``semiglobal`` set): per radius, an outer search over the design gains for a setting that
an inner falsification search does not falsify (:mod:`~flexlab.jobs.semiglobal.search`,
:mod:`~flexlab.jobs.semiglobal.report`; docs/falsification.md, "The semiglobal claim")."""

from __future__ import annotations

from pathlib import Path

from flexlab.jobs.base import Job, JobKind, say
from flexlab.runs import runfiles


def run_semiglobal(job: Job) -> str:
    """Search every radius, write the job folder; its summary in one line."""
    from flexlab.jobs.semiglobal import report, search  # optuna, the falsification slice: only this job pays

    result = search.run(job.cfg)
    report.write(job.cfg, result, runfiles.RunFolder(Path(job.folder)), job.overrides)
    say(f"{job.cfg.run.name}: {result.summary()}")
    return "ok"


KIND = JobKind("semiglobal", run_semiglobal, section="semiglobal",
               seeds=lambda cfg: {"semiglobal.seed": cfg.semiglobal.seed})
