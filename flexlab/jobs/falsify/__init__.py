"""The falsification job (``falsify`` set): search a box of inputs for counterexamples to a spec.

:mod:`~flexlab.jobs.falsify.space` declares the box, :mod:`~flexlab.jobs.falsify.samplers` proposes its
points, :mod:`~flexlab.jobs.falsify.search` simulates them on the batch engine and minimises the spec's
robustness, :mod:`~flexlab.jobs.falsify.replay` reruns the least-robust points as single runs and
:mod:`~flexlab.jobs.falsify.report` writes the tables, the figure and the report (docs/falsification.md).
"""

from __future__ import annotations

from pathlib import Path

from flexlab.jobs.base import Job, JobKind, say
from flexlab.runs import runfiles


def run_falsify(job: Job) -> str:
    """Run every search, replay the counterexamples, write the job folder; its summary in one line."""
    from flexlab.jobs.falsify import replay, report, search  # matplotlib, optuna: only this job pays for them
    from flexlab.jobs.falsify.journal import Journal  # (as above: the search is imported with it)

    journal = Journal(Path(job.folder), job.cfg)
    try:
        result = search.run(job.cfg, journal=journal)
    finally:
        journal.close()
    replays = replay.run(job, result)
    report.write(job.cfg, result, replays, runfiles.RunFolder(Path(job.folder)), job.overrides)
    fragile = [r.folder for r in replays if r.fragile]
    say(f"{job.cfg.run.name}: {result.summary()}" + (f"; fragile: {', '.join(fragile)}" if fragile else ""))
    return "ok"


KIND = JobKind("falsify", run_falsify, section="falsify",
               seeds=lambda cfg: {"falsify.seed": cfg.falsify.seed})
