"""The falsification job (``falsify`` set): search a box of inputs for counterexamples to a spec.

:mod:`~flexlab.jobs.falsify.space` declares the box, :mod:`~flexlab.jobs.falsify.samplers` proposes its
points, :mod:`~flexlab.jobs.falsify.search` simulates them on the batch engine and minimises the spec's
robustness, :mod:`~flexlab.jobs.falsify.replay` reruns the least-robust points as single runs and
:mod:`~flexlab.jobs.falsify.report` writes the tables, the figure and the report (docs/falsification.md).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from flexlab.jobs.base import Job, JobKind, say
from flexlab.runs import runfiles


def loop_jobs(job: Job) -> dict[str, tuple[Job, "search.Prepared"]]:
    """The job's loops, each as a job of its own: the configured one (labelled by its controller's name) and
    every ``falsify.loops`` entry, its overrides after the job's; each composed and prepared (its specs and
    box checked against its loop, what the search then runs on) before any simulation."""
    from flexlab.jobs.falsify import search  # (as in run_falsify)

    jobs = {job.cfg.controller.name: job}
    for label, extra in job.cfg.falsify.loops.items():
        overrides = [*job.overrides, *extra]
        jobs[label] = dataclasses.replace(job, cfg=job.compose(overrides), overrides=overrides)
    return {label: (each, search.prepare(each.cfg)) for label, each in jobs.items()}


def run_falsify(job: Job) -> str:
    """Run every search on every loop, replay the counterexamples, write the job folder; its summary in one line."""
    from flexlab.jobs.falsify import replay, report, search  # matplotlib, optuna: only this job pays for them
    from flexlab.jobs.falsify.journal import Journal  # (as above: the search is imported with it)

    prepared = loop_jobs(job)
    jobs = {label: each for label, (each, _) in prepared.items()}
    results, replays = {}, []
    for k, (label, (each, ready)) in enumerate(prepared.items()):
        journal = Journal(Path(job.folder), each.cfg, "" if k == 0 else label)
        try:
            results[label] = search.run(each.cfg, journal=journal, label=label, prepared=ready)
        finally:
            journal.close()
    for label, each in jobs.items():
        replays += replay.run(each, results[label], prefix="" if len(jobs) == 1 else f"{label}_")
    result = search.Result.merged(results)
    report.write(job.cfg, result, replays, runfiles.RunFolder(Path(job.folder)), job.overrides)
    for k, (label, each) in enumerate(jobs.items()):  # complete: searches.csv holds what a report needs
        Journal.remove(Path(job.folder), "" if k == 0 else label)
    fragile = [r.folder for r in replays if r.fragile]
    say(f"{job.cfg.run.name}: {result.summary()}" + (f"; fragile: {', '.join(fragile)}" if fragile else ""))
    return "ok"


KIND = JobKind("falsify", run_falsify, section="falsify",
               seeds=lambda cfg: {"falsify.seed": cfg.falsify.seed})
