"""The Monte Carlo job (``montecarlo`` set): N seeded simulations of one closed loop, streamed into a table.

:mod:`~flexlab.jobs.montecarlo.samples` draws the initial states and parameters,
:mod:`~flexlab.jobs.montecarlo.runner` simulates them in worker processes (or on Ray,
:mod:`~flexlab.jobs.montecarlo.ray_backend`) and :mod:`~flexlab.jobs.montecarlo.summary` judges the
semiglobal claim and writes the tables and the report.
"""

from __future__ import annotations

from flexlab.jobs.base import Job, JobKind, say


def run_montecarlo(job: Job) -> str:
    """Simulate every sample, write the job folder, its summary in one line."""
    from flexlab.jobs.montecarlo import runner  # joblib, tqdm: only a Monte Carlo job pays for them

    say(f"{job.cfg.run.name}: {runner.run_and_write(job.cfg, job.folder, overrides=job.overrides)}")
    return "ok"


KIND = JobKind("montecarlo", run_montecarlo, section="montecarlo",
               seeds=lambda cfg: {"montecarlo.seed": cfg.montecarlo.seed})
