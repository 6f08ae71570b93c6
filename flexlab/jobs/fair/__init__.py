"""The fair comparison job (``fair`` set): every controller tuned under one effort budget, then compared.

:mod:`~flexlab.jobs.fair.equal_effort` composes the cases, tunes every variant at every budget and
judges P7 at equal effort; :mod:`~flexlab.jobs.fair.report` writes the comparisons, the searches,
the tuned gains files and the report.
"""

from __future__ import annotations

from flexlab.jobs.base import Job, JobKind, say


def run_fair(job: Job) -> str:
    """Tune and compare every case at every budget, write the job folder, one line per P7 at equal effort."""
    # pandas, optuna, matplotlib: only a fair comparison pays for them, not every python -m flexlab
    from flexlab.jobs.fair import equal_effort, report

    result = equal_effort.run(job.cfg.fair, job.compose, job.folder, job.overrides, log=say)
    report.write(result, job.folder, job.overrides)
    for case in result.cases:
        for outcome in case.budgets:
            for claim in outcome.equal_effort:
                say(f"{case.case.spec.label} {claim.id} {claim.verdict.value}")
    return "ok"


KIND = JobKind("fair", run_fair, section="fair")
