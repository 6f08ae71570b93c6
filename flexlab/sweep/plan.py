"""The jobs a sweep defines now: each one's overrides, validated config and config hash.

Composed exactly as the launcher composes them (Hydra's ``load_sweep_config``
on the sweep's config and the job's overrides).  Used before the sweep starts
(every job is validated) and by its report, which compares each job folder's
recorded config hash with the one the sweep defines for that job now: a
folder holding another configuration's result (a different grid run into the
same folder) is ``stale``, not a result of this sweep.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from flexlab import config as flexlab_config
from flexlab import runfiles
from flexlab.config.errors import one_line
from flexlab.provenance import config_hash
from flexlab.system import resolve


@dataclass(frozen=True)
class PlannedJob:
    overrides: list[str]
    config_hash: str | None  # None: the configuration is invalid (see error)
    error: str | None = None  # one line naming the key


@contextmanager
def config_loader() -> Iterator:
    """Hydra's config loader: the running application's (in a callback), else one on flexlab's ``conf/``."""
    if GlobalHydra.instance().is_initialized():
        yield GlobalHydra.instance().config_loader()
        return
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(flexlab_config.CONF_DIR), version_base="1.3"):
        yield GlobalHydra.instance().config_loader()


def planned_jobs(sweep_cfg: DictConfig) -> list[PlannedJob] | None:
    """Every job of the sweep, in Hydra's order (None: another sweeper, whose jobs are not known in advance)."""
    from flexlab.sweep.aggregate import sweep_plan  # pandas: not in the sweep's jobs, which import this module
    plan = sweep_plan(OmegaConf.to_container(sweep_cfg, resolve=False))
    if plan is None:
        return None
    jobs = []
    with config_loader() as loader:
        for overrides in plan:
            try:
                job_cfg = loader.load_sweep_config(sweep_cfg, list(overrides))
                with read_write(job_cfg), open_dict(job_cfg):
                    del job_cfg["hydra"]  # as Hydra does before it calls the task function
                typed = flexlab_config.to_typed(job_cfg)
                if typed.comparison is None:
                    resolve(typed)  # the combination checks a single run makes before any work
                jobs.append(PlannedJob(list(overrides), config_hash(typed)))
            except Exception as err:  # noqa: BLE001 - a configuration error becomes the job's one line
                line = one_line(err)
                if line is None:
                    raise
                jobs.append(PlannedJob(list(overrides), None, line))
    return jobs


def expected_hashes(sweep_dir: Path) -> dict[int, str | None] | None:
    """Job number -> the config hash the sweep in ``sweep_dir`` defines for it (from its ``multirun.yaml``)."""
    multirun = runfiles.SweepFolder(Path(sweep_dir)).multirun
    if not multirun.exists():
        return None
    jobs = planned_jobs(OmegaConf.load(multirun))
    return None if jobs is None else {n: job.config_hash for n, job in enumerate(jobs)}
