"""flexlab from Python: ``flexlab.run(overrides)`` runs the job the config asks for, ``flexlab.load(run_dir)``
reads a run back.

One simulation (the default) comes back as a :class:`RunOutcome`; any other job (a comparison, a Monte
Carlo study, a tuning search... chosen by :data:`flexlab.jobs.kinds.JOB_KINDS`, as ``python -m flexlab``
chooses) is run into a folder and comes back as a :class:`flexlab.jobs.job_outcome.JobOutcome`.

Both give a :class:`flexlab.jobs.run.simulate.RunOutcome`: ``.frame`` (the time series,
a DataFrame), ``.metrics`` (dict), ``.claims`` (list of
:class:`flexlab.claims.Claim`), ``.cfg`` (the validated config), ``.loop`` (the
closed loop and its layout) and ``.write(folder)`` (a complete run folder, as
``python -m flexlab`` leaves it).  Overrides are the command line's, composed
the same way (``hydra.searchpath=[file://my_conf]`` included).  What ``load``
checks before it trusts a folder is said in :mod:`flexlab.jobs.run.readback`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from flexlab.config import compose, to_typed
from flexlab.jobs.job_outcome import JobOutcome, run_job
from flexlab.jobs.kinds import kind_of
from flexlab.jobs.run import SIMULATE, simulate
from flexlab.jobs.run.readback import LoadError, load, write_csv
from flexlab.jobs.run.simulate import RunOutcome
from flexlab.registry import load_plugins
from flexlab.runs.naming import new_run_folder
from flexlab.system import resolve


def run(overrides: Sequence[str] = (), folder: Path | str | None = None) -> RunOutcome | JobOutcome:
    """Compose the config from ``overrides`` (as ``python -m flexlab`` would) and run the job it asks for.

    One simulation: simulated, measured and judged in memory (written to ``folder`` when given). Another
    kind of job: run into ``folder`` (default a new ``experiments/runs/<date>_<time>_<name>_<pid>-<id>/``)
    as the command line would run it.  Raises :class:`flexlab.config.ConfigError` naming the key for an
    invalid config.
    """
    load_plugins()
    overrides = list(overrides)
    cfg = to_typed(compose(overrides))
    kind = kind_of(cfg)
    if kind is SIMULATE:
        outcome = simulate.execute(cfg)
        outcome.overrides = overrides
        if folder is not None:
            outcome.write(Path(folder))
        return outcome
    if kind.checks_parts:  # a simulation checks them as it builds its loop; a job before it starts
        resolve(cfg)
    target = Path(folder) if folder is not None else new_run_folder(cfg.run.name, overrides)
    return run_job(kind, cfg, overrides, target, lambda more: to_typed(compose(list(more))))


__all__ = ["JobOutcome", "LoadError", "RunOutcome", "load", "run", "write_csv"]
