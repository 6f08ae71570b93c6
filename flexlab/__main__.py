"""``python -m flexlab``: compose the config with Hydra, run the job it asks for, write its folder.

The config chooses the kind of job (:data:`flexlab.jobs.kinds.JOB_KINDS`: a comparison, a fair
comparison, a tuning search, an observer certificate, a Monte Carlo study or, by default, one
simulation); this module only composes, validates and hands the job to its kind.  In a multirun
(``-m``) every job is guarded: a job whose folder already holds a complete result for the same
config hash is skipped (resume), and a job that is invalid or raises writes its status and message
instead of stopping the sweep.  A job writes only into its own folder, which it holds alone
(:mod:`flexlab.runs.runguard` for a run, :func:`flexlab.runs.jobstate.claimed` for a sweep's job);
with ``run.publish=true`` a single run then publishes its result (:mod:`flexlab.runs.publish`).
Jobs of a multirun never publish (they would overwrite each other); the sweep's report is written,
and published when asked, by :mod:`flexlab.jobs.sweep.callback`.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import sys
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.plugins import Plugins
from hydra.errors import HydraException
from hydra.types import RunMode
from omegaconf import DictConfig

import flexlab.config as flexlab_config
from flexlab.config.errors import one_line
from flexlab.config.schema import FlexlabConfig
from flexlab.jobs import usage
from flexlab.jobs.base import Job
from flexlab.jobs.kinds import kind_of
from flexlab.registry import PluginError, load_plugins
from flexlab.report import figure_process
from flexlab.runs import infolder, jobstate, publish, runfiles, runguard
from flexlab.sim.cache import CacheError
from flexlab.system import resolve


def register_sweep_plugins() -> None:
    """Register the default sweeper and launcher (``hydra_plugins.flexlab_launch``) with Hydra, which does not
    see them in an editable install.  After Hydra's own scan: it executes the core plugin modules again, and
    the classes must derive from the basic sweeper it then holds."""
    plugins = Plugins.instance()
    # Imported after Hydra's scan (Plugins.instance()), whose basic sweeper our classes must derive from.
    from hydra_plugins.flexlab_launch import LocalLauncher, PlannedSweeper
    from hydra_plugins.flexlab_launch.ray_launcher import RayLauncher  # the same, and it imports Ray only when used

    for plugin in (PlannedSweeper, LocalLauncher, RayLauncher):
        plugins.register(plugin)


try:
    load_plugins()  # user plants and controllers, here and in every sweep worker that imports this module
except PluginError as _err:  # the environment names a module that is not there (or raises): one line, exit 2
    print(f"flexlab: {_err}", file=sys.stderr)
    sys.exit(2)
register_sweep_plugins()
# Every line out at once: a sweep worker (a loky process) may be ended without flushing a buffered stdout,
# which lost the last job's "-> folder" line under load.
sys.stdout.reconfigure(line_buffering=True)


def compose_typed(overrides) -> FlexlabConfig:
    """A validated config composed with ``overrides`` inside the running Hydra app (jobs that compose others).

    The command line's ``hydra.searchpath`` comes along: Hydra keeps it among its own overrides, not the
    task's, and without it a variant could not name an option or experiment of the user's config folders.
    """
    searchpath = [o for o in HydraConfig.get().overrides.hydra if o.lstrip("+").split("=", 1)[0] == "hydra.searchpath"]
    return flexlab_config.to_typed(hydra.compose("config", overrides=[*searchpath, *overrides]))


# An absolute folder: conf/ of the source tree, or flexlab.conf of an installed wheel (flexlab.config.location).
@hydra.main(config_path=str(flexlab_config.CONF_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """The Hydra task: run the composed job in its folder (a sweep's job only once its folder's lock is held)."""
    hydra_cfg = HydraConfig.get()
    folder = Path(hydra_cfg.runtime.output_dir)
    overrides = list(hydra_cfg.overrides.task)
    if hydra_cfg.mode != RunMode.MULTIRUN:  # the run guard callback already holds the run folder
        run_job(cfg, folder, overrides, sweeping=False)
        return
    with jobstate.claimed(folder) as ours:  # a concurrent resume of the same sweep may be writing it
        if ours:
            run_job(cfg, folder, overrides, sweeping=True)


def run_job(cfg: DictConfig, folder: Path, overrides: list[str], sweeping: bool) -> None:
    """Validate, skip (resume) or run one job through its kind and record its outcome in ``folder``."""
    start = time.perf_counter()
    typed = None
    try:
        typed = flexlab_config.to_typed(cfg)
        kind = kind_of(typed)
        if kind.checks_parts:
            resolve(typed)
        if sweeping and typed.run.resume and jobstate.already_done(folder, typed):
            print(f"flexlab: {typed.run.name}: complete result for this config already in {folder}, skipped")
            return
        jobstate.begin(folder)
        fork = kind.draws_forked_figures(typed, sweeping)
        if not fork:
            figure_process.release()  # forked by cli() in case this job drew a run's figures: it draws none
        status = kind.run(Job(typed, overrides, folder, compose_typed, fork_figures=fork))
    except (flexlab_config.ConfigError, HydraException) as err:  # the config, or one the job composed (a variant), is invalid
        line = one_line(err)
        if line is None:  # a Hydra error that is not about a configuration
            raise
        print(f"flexlab: invalid configuration: {line}", file=sys.stderr)
        if not sweeping:
            runguard.refused(folder)
            sys.exit(2)
        jobstate.record_failure(folder, jobstate.INVALID, line, overrides=overrides)
        return
    except Exception as err:  # noqa: BLE001 - a sweep records the failure and goes on
        if not sweeping and isinstance(err, (CacheError, infolder.LinkRefused)):  # the environment's fault
            print(f"flexlab: {err}", file=sys.stderr)
            runguard.refused(folder)
            sys.exit(2)
        if (full := jobstate.disk_full(err)) is not None:  # the job folder's disk: the environment's fault
            end_helpers()
            runfiles.remove_stale_tmp(folder)  # what they were writing: no writer of this folder is left
            line = jobstate.record_full_disk(folder, full, sweeping, cfg=typed,
                                             wall_time_s=time.perf_counter() - start, overrides=overrides)
            print(f"flexlab: {line}", file=sys.stderr)
            if not sweeping:
                sys.exit(2)
            return
        if not sweeping or typed is None:
            raise
        message = jobstate.exception_message(err)
        print(f"flexlab: {typed.run.name}: job raised {message}", file=sys.stderr)
        jobstate.record_failure(folder, jobstate.ERROR, message, cfg=typed, wall_time_s=time.perf_counter() - start,
                                overrides=overrides)
        return
    jobstate.record_provenance(folder, typed, complete=True, status=status, seeds=kind.seeds(typed),
                               wall_time_s=time.perf_counter() - start, overrides=overrides, kind=kind.name)
    print(f"flexlab: {typed.run.name} -> {folder}")
    if typed.run.publish and not sweeping:
        try:
            print(f"flexlab: published -> {publish.publish(folder, Path(publish.declared_target(cfg)))}")
        except publish.PublishError as err:
            print(f"flexlab: not published: {err}", file=sys.stderr)
            runguard.refused(folder)  # the result stays: only the lock and an empty log go
            sys.exit(2)


def end_helpers() -> None:
    """End the processes this job forked (the figures' drawer), so that none is left writing its folder."""
    for child in multiprocessing.active_children():
        child.terminate()
        child.join()


def entry() -> None:
    """``--help`` / ``-h``: flexlab's own page (every option, described; :mod:`flexlab.jobs.usage`); else Hydra's entry.

    Hydra's completion script completes the program that printed it, and from ``python -m flexlab``
    it takes ``-m`` for a script's name: installing it that way is refused, pointing to ``flexlab``."""
    args = sys.argv[1:]
    if "--help" in args or "-h" in args:
        print(usage.text(args), end="")
        return
    if {"-sc", "--shell-completion"} & set(args) and sys.argv[0].endswith(".py"):
        for asked in (a for a in args if a.startswith(("install=", "uninstall="))):
            print(f'flexlab: shell completion is for the flexlab command, not python -m flexlab: '
                  f'eval "$(flexlab --shell-completion {asked})"', file=sys.stderr)
            sys.exit(2)
    main()


NOT_ONE_RUN = {"-m", "--multirun", "-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info",
               "-sc", "--shell-completion"}


def cli() -> None:
    """``python -m flexlab`` and the ``flexlab`` command: Hydra's entry, every configuration error one line, exit 2.

    Hydra prints composition errors over several lines; here Hydra re-raises them
    (``HYDRA_FULL_ERROR``) and they are said in one line that names the key and what
    is allowed.  A user who sets HYDRA_FULL_ERROR gets Hydra's full trace instead.

    A command line that runs one job forks the process that will draw its figures first
    (:func:`flexlab.report.figure_process.stand_by`): matplotlib is imported there while Hydra
    composes here.  A job that draws no run figures lets it go at the end.
    """
    if not NOT_ONE_RUN & set(sys.argv[1:]):
        figure_process.stand_by()
    try:
        _entry_with_one_line_errors()
    finally:
        figure_process.release()
        # The objects alive now live until the process ends: the collections of the interpreter's
        # shutdown need not walk them (cvxpy's, scipy's and matplotlib's objects: many, and all long-lived).
        gc.freeze()


def _entry_with_one_line_errors() -> None:
    if "HYDRA_FULL_ERROR" in os.environ:
        entry()
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        entry()
    except Exception as err:  # noqa: BLE001 - configuration errors become one line, the rest propagate
        if (full := jobstate.disk_full(err)) is not None:  # Hydra's own files (a sweep's multirun.yaml)
            where = f" {full.filename}" if full.filename else ""
            print(f"flexlab: cannot write{where}: {os.strerror(full.errno).lower()}; free some space there",
                  file=sys.stderr)
            sys.exit(2)
        line = one_line(err)
        if line is None:
            raise
        print(f"flexlab: invalid configuration: {line}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    runguard.register_resolver()  # the default run folder names use it (conf/config.yaml)
    cli()
