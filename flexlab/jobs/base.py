"""What a job kind is: a name, the config key that selects it, the function that runs it.

``python -m flexlab`` composes and validates the config, picks the first kind in
:data:`flexlab.jobs.kinds.JOB_KINDS` that the config selects, and hands that kind a :class:`Job`.
Everything a kind does differently lives behind its :attr:`JobKind.run`; the rest of a job's life
(the run guard, resume, failures recorded, provenance written last, publishing) is the same for
every kind and stays in ``flexlab.__main__``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from flexlab.config.schema import FlexlabConfig

Compose = Callable[[Sequence[str]], FlexlabConfig]


def say(line: str) -> None:
    """One line of a job's console output, as every job prints it."""
    print(f"flexlab: {line}")


@dataclass(frozen=True)
class Job:
    """One job as its kind receives it: plain values, nothing of Hydra but the ``compose`` it is lent.

    ``compose(overrides)`` composes and validates another config inside the running application, with
    the command line's search path (a comparison composes its variants, a fair comparison its cases).
    ``fork_figures``: a single run draws its figures in the process forked ahead of it.
    """

    cfg: FlexlabConfig
    overrides: list[str]
    folder: Path
    compose: Compose
    fork_figures: bool = False


@dataclass(frozen=True)
class JobKind:
    """A kind of job, as the table of kinds declares it.

    ``section`` is the dotted config key that selects the kind: the kind is chosen when that key is set
    (not null), or, with ``value``, when it equals ``value``; a kind without a section is the default,
    chosen when no other kind is.  ``run(job)`` runs the job, writes its folder, prints its summary
    lines and returns the status its provenance records (``ok``, or a run's ``diverged``...).
    ``forks_figures``: the kind draws one run's figures in a forked process, so ``python -m flexlab``
    keeps the figure process it forked ahead (a sweep's jobs never do: the launcher keeps every core
    busy).  ``checks_parts``: the config's own plant, controller and reference are checked to fit
    before the job starts (a comparison checks each variant instead).  ``seeds(cfg)``: the seeds the
    provenance records.
    """

    name: str
    run: Callable[[Job], str]
    section: str | None = None
    value: Any = None
    forks_figures: bool = False
    checks_parts: bool = True
    seeds: Callable[[FlexlabConfig], dict[str, Any]] = field(default=lambda cfg: {})

    def selects(self, cfg: FlexlabConfig) -> bool:
        """Does ``cfg`` ask for this kind of job?"""
        if self.section is None:
            return True
        node: Any = cfg
        for part in self.section.split("."):
            node = getattr(node, part, None)
        return node is not None if self.value is None else node == self.value

    def draws_forked_figures(self, cfg: FlexlabConfig, sweeping: bool) -> bool:
        """Does this job draw one run's figures in the process ``python -m flexlab`` forked ahead?"""
        return self.forks_figures and cfg.run.figures and not sweeping
