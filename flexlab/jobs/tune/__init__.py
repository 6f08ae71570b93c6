"""The tuning job (``tune`` set): search a controller's gains for the best tracking within an effort budget.

:mod:`~flexlab.jobs.tune.search` runs the Optuna search (resumable, one built loop for every trial);
:mod:`~flexlab.jobs.tune.report` writes the trials, the tuned controller option and the report.
"""

from __future__ import annotations

from flexlab.jobs.base import Job, JobKind, say


def run_tuning(job: Job) -> str:
    """Search (or resume) the gains and write the job folder; ``no feasible trial`` if none kept the budget."""
    # pandas, optuna, matplotlib: only a tuning job pays for them, not every python -m flexlab
    from flexlab.jobs.tune import report, search

    tuning = search.run(job.cfg, job.folder)
    report.write(tuning, job.folder, overrides=job.overrides)
    say(f"{job.cfg.run.name}: {search.summary_line(tuning)}")
    return "ok" if tuning.best is not None else "no feasible trial"


KIND = JobKind("tune", run_tuning, section="tune")
