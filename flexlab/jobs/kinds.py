"""Every kind of job ``python -m flexlab`` runs, in the order a config's sections choose them.

A config selects the first kind whose section it sets (:meth:`flexlab.jobs.base.JobKind.selects`);
one that sets none is a single simulation.  A new kind is a new slice under ``flexlab/jobs/`` that
declares its ``KIND``, and one line here (docs/extending.md, "Adding a job kind").
"""

from __future__ import annotations

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs import compare, fair, falsify, montecarlo, run, semiglobal, tune
from flexlab.jobs.base import JobKind

JOB_KINDS: tuple[JobKind, ...] = (
    compare.KIND,
    fair.KIND,
    tune.KIND,
    run.CERTIFY,
    montecarlo.KIND,
    falsify.KIND,
    semiglobal.KIND,
    run.SIMULATE,  # the default: selected by every config, so it comes last
)


def kind_of(cfg: FlexlabConfig) -> JobKind:
    """The kind of job ``cfg`` asks for."""
    return next(kind for kind in JOB_KINDS if kind.selects(cfg))
