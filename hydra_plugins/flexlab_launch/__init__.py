"""How a sweep's jobs reach the workers: composed once in the submitting process, complete ones not sent.

Hydra composes every job of a sweep three times (the sweeper's check of each batch, the launcher's
worker, and flexlab's plan), ~0.1 s each, and a worker pays flexlab's imports before a job can find
that its folder already holds its result.  A resume of a complete 25-job sweep took longer than
running it.  Here (``conf/hydra/sweeper/planned.yaml``, ``conf/hydra/launcher/local.yaml``, the
defaults; Hydra takes sweepers and launchers only from the ``hydra_plugins`` namespace package):

- :class:`PlannedSweeper` is Hydra's basic sweeper (same jobs, same order, same batches) whose check
  of a batch composes the jobs with :class:`flexlab.jobs.sweep.plan.JobComposer` (the defaults once, then
  each job's values) and keeps their config hashes for the launcher;
- :class:`LocalLauncher` is Hydra's joblib launcher (loky processes, its options) that returns at
  once, without a worker, every job whose folder already holds a complete result for its config
  hash, and sends the others as Hydra's launcher does (same job numbers, folders and ``run_job``).
  The workers are loky's reusable executor: started once and kept warm for every job of the sweep.

The Ray launcher (``conf/hydra/launcher/ray_local.yaml``, ``ray_cluster.yaml``) skips the same way
(:class:`SkipsCompleteJobs`); it is :mod:`hydra_plugins.flexlab_launch.ray_launcher`.

A job still checks for its own result when it starts (:func:`flexlab.runs.jobstate.already_done`), as
under the other launchers: the launcher's skip is a shortcut, never the only guard.

Hydra finds plugins by listing the ``hydra_plugins`` folders on ``sys.path``; an editable install
maps this package through an import hook that cannot be listed, so ``python -m flexlab`` also
registers these classes itself (``flexlab.__main__.register_sweep_plugins``).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.utils import JobReturn, JobStatus, filter_overrides
from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher
from omegaconf import DictConfig, OmegaConf

from flexlab.registry.rules import ConfigError
from flexlab.runs import runfiles
from flexlab.jobs.sweep import plan

log = logging.getLogger(__name__)
JOB_SUBDIR = "${hydra.job.num}"  # the sweep folder layout the skip relies on (conf/config.yaml)


class PlannedSweeper(BasicSweeper):
    """Hydra's basic sweeper, each batch composed once (and its hashes handed to a launcher that skips)."""

    def split_arguments(self, overrides, max_batch_size):
        """Hydra's job lists, once the sweep's size is within ``run.time_budget_s`` (listing them takes memory)."""
        plan.check_size(overrides, OmegaConf.select(self.config, "run.time_budget_s", default=None))
        if max_batch_size is not None and (isinstance(max_batch_size, bool) or not isinstance(max_batch_size, int)
                                           or max_batch_size < 1):  # Hydra's own check is a bare assert
            raise ConfigError("hydra.sweeper.max_batch_size", max_batch_size,
                              "must be a whole number of jobs >= 1, or null (every job in one batch)")
        return BasicSweeper.split_arguments(overrides, max_batch_size)

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        jobs = plan.plan_jobs(self.config, batch, strict=True)  # an override that cannot compose raises here
        if isinstance(self.launcher, SkipsCompleteJobs):
            self.launcher.planned = {tuple(job.overrides): job.config_hash for job in jobs}


class SkipsCompleteJobs:
    """A Hydra launcher that returns at once every job whose folder already holds its complete result and
    sends the others (:meth:`_dispatch`, the launcher's own way) under their own job numbers."""

    config: DictConfig
    planned: dict[tuple[str, ...], str | None]  # overrides -> config hash, from PlannedSweeper or composed here

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        numbered = list(enumerate(job_overrides, start=initial_job_idx))
        done = {num for num, overrides in numbered if self._complete(num, overrides)}
        for num in sorted(done):  # the line the job itself would print (flexlab.__main__.run_job)
            print(f"flexlab: {self.config.run.name}: complete result for this config already in "
                  f"{Path(str(self.config.hydra.sweep.dir)) / str(num)}, skipped (not started)")
        pending = [(num, overrides) for num, overrides in numbered if num not in done]
        returns = dict(zip((num for num, _ in pending), self._dispatch(pending))) if pending else {}
        return [returns[num] if num in returns else self._skipped(num, overrides) for num, overrides in numbered]

    def _dispatch(self, pending: list[tuple[int, Sequence[str]]]) -> list[JobReturn]:
        """Run these (job number, overrides) and return their results in the same order."""
        raise NotImplementedError

    def _complete(self, num: int, overrides: Sequence[str]) -> bool:
        from omegaconf import OmegaConf

        if OmegaConf.to_container(self.config.hydra.sweep, resolve=False).get("subdir") != JOB_SUBDIR:
            return False  # another folder layout: each job decides for itself
        key = tuple(overrides)
        if key not in self.planned:
            self.planned.update({tuple(j.overrides): j.config_hash for j in plan.plan_jobs(self.config, [overrides])})
        expected = self.planned[key]
        folder = runfiles.RunFolder(Path(str(self.config.hydra.sweep.dir)) / str(num))
        return expected is not None and folder.complete_hash() == expected

    def _skipped(self, num: int, overrides: Sequence[str]) -> JobReturn:
        folder = Path(str(self.config.hydra.sweep.dir)) / str(num)
        return JobReturn(overrides=list(overrides), working_dir=str(folder), task_name=str(self.config.hydra.job.name),
                         status=JobStatus.COMPLETED, _return_value=None)


class LocalLauncher(SkipsCompleteJobs, JoblibLauncher):
    """Hydra's joblib launcher that does not send jobs whose complete result is already in their folder."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.planned = {}

    def _dispatch(self, pending: list[tuple[int, Sequence[str]]]) -> list[JobReturn]:
        """Hydra's joblib dispatch (``hydra_joblib_launcher._core.launch``) for these job numbers."""
        from hydra.core.singleton import Singleton
        from hydra.core.utils import configure_log, setup_globals
        from hydra_plugins.hydra_joblib_launcher._core import execute_job, process_joblib_cfg
        from joblib import Parallel, delayed

        setup_globals()
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        joblib_cfg = self.joblib
        joblib_cfg["backend"] = "loky"  # as Hydra's launcher: its threading backend is incompatible with Hydra
        process_joblib_cfg(joblib_cfg)
        log.info("Joblib.Parallel({}) is launching {} jobs".format(
            ",".join(f"{k}={v}" for k, v in joblib_cfg.items()), len(pending)))
        for num, overrides in pending:
            log.info(f"\t#{num} : {' '.join(filter_overrides(overrides))}")
        state = Singleton.get_state()
        return list(Parallel(**joblib_cfg)(
            delayed(execute_job)(num, overrides, self.hydra_context, self.config, self.task_function, state)
            for num, overrides in pending))
