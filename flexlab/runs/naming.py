"""The name a default run or sweep folder carries: the experiment, then the options chosen on the command line.

``conf/config.yaml`` names a run folder ``<date>_<time>_<name>_<pid>-<id>`` with ``<name>`` from
``${flexlab.name:${run.name},${hydra:overrides.task}}``: ``run.name`` (the experiment's name), followed
by every plant, scenario, observer, controller and reference option the command line chose with one value
(``+experiment=paper controller=eso scenario=noise`` -> ``paper_noise_eso``).  A group swept over several
values (``controller=eso,nn_dsc``) names the jobs, not the sweep folder, so it is left out.
:func:`new_run_folder` gives the same name to what runs outside Hydra (``flexlab.run``'s jobs, the
comparison of runs).
"""

from __future__ import annotations

import os
import re
import secrets
from datetime import datetime
from pathlib import Path
from typing import Iterable

NAME = "flexlab.name"
GROUPS = ("plant", "scenario", "observer", "controller", "reference")  # in the order they appear in a name
_SWEPT = re.compile(r"[,()\[\]*]")  # a value list, a range(...), choice(...), glob(...)


def folder_name(run_name: str, overrides: Iterable[str]) -> str:
    """``run_name`` followed by the single options the ``overrides`` chose for the groups above."""
    chosen: dict[str, str] = {}
    for override in overrides:
        key, sep, value = str(override).lstrip("+~").partition("=")
        if sep and key in GROUPS and value and not _SWEPT.search(value):
            chosen[key] = value
    parts = [str(run_name)] + [chosen[g] for g in GROUPS if g in chosen and chosen[g] != run_name]
    return re.sub(r"[^A-Za-z0-9_.=-]", "-", "_".join(parts))


RUNS = Path("experiments/runs")  # where conf/config.yaml puts a run (hydra.run.dir), relative to the working folder


def new_run_folder(run_name: str, overrides: Iterable[str] = ()) -> Path:
    """``experiments/runs/<date>_<time>_<name>_<pid>-<4 hex digits>``, as ``hydra.run.dir`` names a run."""
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return RUNS / f"{stamp}_{folder_name(run_name, overrides)}_{os.getpid()}-{secrets.token_hex(2)}"
