"""flexlab from Python: ``flexlab.run(overrides)`` simulates one run, ``flexlab.load(run_dir)`` reads one back.

Both give a :class:`flexlab.jobs.run.simulate.RunOutcome`: ``.frame`` (the time series,
a DataFrame), ``.metrics`` (dict), ``.claims`` (list of
:class:`flexlab.claims.Claim`), ``.cfg`` (the validated config), ``.loop`` (the
closed loop and its layout) and ``.write(folder)`` (a complete run folder, as
``python -m flexlab`` leaves it).  Overrides are the command line's, composed
the same way (``hydra.searchpath=[file://my_conf]`` included).  What ``load``
checks before it trusts a folder is said in :mod:`flexlab.jobs.run.readback`.
"""

from __future__ import annotations

from typing import Sequence

from flexlab.config import ConfigError, compose, to_typed
from flexlab.jobs.kinds import kind_of
from flexlab.jobs.run import SIMULATE, simulate
from flexlab.jobs.run.readback import LoadError, load, write_csv
from flexlab.jobs.run.simulate import RunOutcome
from flexlab.registry import load_plugins


def run(overrides: Sequence[str] = ()) -> RunOutcome:
    """Compose the config from ``overrides`` (as ``python -m flexlab`` would), simulate, measure, judge.

    Raises :class:`flexlab.config.ConfigError` naming the key for an invalid config, and for a
    config that is not one simulation (a comparison, a certificate, a tuning or Monte Carlo job...).
    """
    load_plugins()
    overrides = list(overrides)
    cfg = to_typed(compose(overrides))
    kind = kind_of(cfg)
    if kind is not SIMULATE:
        raise ConfigError(kind.section, "set" if kind.value is None else kind.value,
                          f"flexlab.run simulates one run; run a {kind.name} job with python -m flexlab")
    outcome = simulate.execute(cfg)
    outcome.overrides = overrides
    return outcome


__all__ = ["LoadError", "RunOutcome", "load", "run", "write_csv"]
