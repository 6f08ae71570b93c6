"""flexlab's Ray launcher: every job of a sweep one Ray task running Hydra's ``run_job``, locally or on a cluster.

``hydra/launcher=ray_local`` starts a local Ray instance for the sweep; ``hydra/launcher=ray_cluster``
joins a running cluster (``hydra.launcher.ray.init.address=HOST:6379``, or ``auto``).  The keys are
those of Hydra's own Ray launcher (hydra-ray-launcher, whose last release pins cloudpickle<3 and so
cannot be installed beside joblib>=1.6): ``ray.init`` holds the keyword arguments of ``ray.init``,
``ray.remote`` those of ``ray.remote`` for every job's task (``num_cpus: 1``: one job per CPU).

As under :class:`~hydra_plugins.flexlab_launch.LocalLauncher` and Hydra's launchers, job ``n`` of
the sweep runs ``run_job`` with ``hydra.job.num = n`` and ``hydra.job.id = <job name>_<n>`` and
writes into ``<hydra.sweep.dir>/<n>``; jobs whose folder already holds a complete result are not
sent, and when none is left Ray is not even started (a resume of a complete sweep).  Each job is
composed here, in the submitting process (as Hydra's Ray launcher does), so a cluster's workers need
flexlab installed but not this machine's config folders; the sweep folder is made absolute, so
workers that start in another folder (a cluster's, started by ``ray start``) write into the same one
on a shared file system.  A job whose Ray task does not finish (its worker died) is recorded in its
folder as failed, as a job that raised is, and the sweep goes on.

Ray missing, or nothing answering at the address, is a one-line error (exit status 2) before any
job starts or any folder is made (:mod:`flexlab.jobs.montecarlo.ray_backend`, which the Monte Carlo
job's Ray backend shares).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any, Sequence

from hydra.core.hydra_config import HydraConfig
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

from flexlab.jobs.montecarlo import ray_backend
from flexlab.runs import jobstate
from hydra_plugins.flexlab_launch import SkipsCompleteJobs

log = logging.getLogger(__name__)
LAUNCHER_GROUP = "hydra/launcher"
ADDRESS_KEY = "hydra.launcher.ray.init.address"


def _run_job(hydra_context: HydraContext, sweep_config: DictConfig, task_function: TaskFunction,
             singleton_state: dict[Any, Any]) -> JobReturn:
    """One job in a Ray worker, as in Hydra's launchers: its global state, then ``run_job``.

    The user's plants and controllers are imported first, as ``python -m flexlab`` imports them: a
    task function of ``__main__`` reaches the worker by value, without its module's imports."""
    from flexlab.registry import load_plugins

    load_plugins()
    setup_globals()
    Singleton.set_state(singleton_state)
    HydraConfig.instance().set_config(sweep_config)
    return run_job(hydra_context=hydra_context, task_function=task_function, config=sweep_config,
                   job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")


class RayLauncher(SkipsCompleteJobs, Launcher):
    """Sends each pending job of a sweep to Ray as one task (``ray.remote`` options from ``ray.remote``)."""

    def __init__(self, ray: DictConfig) -> None:
        self.ray_cfg = ray
        self.planned = {}
        self.config: DictConfig | None = None
        self.hydra_context: HydraContext | None = None
        self.task_function: TaskFunction | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.hydra_context, self.task_function = config, hydra_context, task_function
        choice = OmegaConf.select(config, "hydra.runtime.choices", default={}).get(LAUNCHER_GROUP, "ray")
        self._ray = ray_backend.import_ray(LAUNCHER_GROUP, choice)  # both refused before the sweep's folder is made
        ray_backend.check_address(ADDRESS_KEY, OmegaConf.select(self.ray_cfg, "init.address", default=None))

    def _dispatch(self, pending: list[tuple[int, Sequence[str]]]) -> list[JobReturn]:
        ray = self._ray
        init = OmegaConf.to_container(self.ray_cfg.get("init") or {}, resolve=True)
        if not ray.is_initialized():
            ray_backend.start(ray, ADDRESS_KEY, init.pop("address", None), **init)
        setup_globals()
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        sweep_dir = Path(str(self.config.hydra.sweep.dir)).absolute()
        sweep_dir.mkdir(parents=True, exist_ok=True)
        log.info(f"Ray Launcher is launching {len(pending)} jobs, sweep output dir: {sweep_dir}")
        remote = OmegaConf.to_container(self.ray_cfg.get("remote") or {}, resolve=True)
        task = ray.remote(**remote)(_run_job) if remote else ray.remote(_run_job)
        context, function, state = (ray.put(x) for x in (self.hydra_context, self.task_function,
                                                           Singleton.get_state()))  # sent once, not per job
        refs = []
        for num, overrides in pending:
            log.info(f"\t#{num} : {' '.join(filter_overrides(overrides))}")
            refs.append(task.remote(context, self._job_config(num, overrides, sweep_dir), function, state))
        return [self._result(ref, num, overrides) for ref, (num, overrides) in zip(refs, pending)]

    def _job_config(self, num: int, overrides: Sequence[str], sweep_dir: Path) -> DictConfig:
        """Job ``num``'s config, as Hydra's joblib launcher composes it in its worker (same id and number)."""
        config = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
        with open_dict(config):
            config.hydra.job.id = f"{config.hydra.job.name}_{num}"
            config.hydra.job.num = num
            config.hydra.sweep.dir = str(sweep_dir)
        return config

    def _result(self, ref, num: int, overrides: Sequence[str]) -> JobReturn:
        """The job's JobReturn.  A task Ray could not finish (its worker died: a crash, the memory
        monitor) is recorded in the job's folder as a job that raised is (status ``error``, not
        complete, so a resume runs it again), and the sweep goes on to its report."""
        try:
            return self._ray.get(ref)
        except self._ray.exceptions.RayError as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else ""
            message = f"its Ray task did not finish: {type(err).__name__}: {first}"
            folder = Path(str(self.config.hydra.sweep.dir)).absolute() / str(num)
            print(f"flexlab: {self.config.run.name}: job {num} ({' '.join(filter_overrides(overrides))}): {message}",
                  file=sys.stderr)
            jobstate.record_failure(folder, jobstate.ERROR, message, overrides=list(overrides))
            return JobReturn(overrides=list(overrides), working_dir=str(folder),
                             task_name=str(self.config.hydra.job.name), status=JobStatus.COMPLETED, _return_value=None)
