"""``python -m flexlab``: compose the config with Hydra, run, write the run folder.

A job is one of six kinds, decided by the config: a comparison of controller
variants (``comparison`` set), a fair comparison (``fair`` set: every variant
tuned under one budget, then compared), a tuning search of a controller's gains
(``tune`` set), an observer certificate without simulation (``run.mode: certify``), a
Monte Carlo study (``montecarlo`` set) or one simulation.  In a multirun (``-m``) every job is guarded: a job whose folder
already holds a complete result for the same config hash is skipped (resume),
and a job that is invalid or raises writes its status and message instead of
stopping the sweep.  A job writes only into its own folder, which it holds
alone (:mod:`flexlab.runguard` for a run, :func:`flexlab.sweep.job.claimed` for
a sweep's job); with ``run.publish=true`` a single run then publishes its
result (:mod:`flexlab.publish`).  Jobs of a multirun never publish (they would
overwrite each other); the sweep's report is written, and published when
asked, by :mod:`flexlab.sweep.callback`.
"""

from __future__ import annotations

import functools
import gc
import os
import sys
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from flexlab import compare, pipeline, publish, runfiles, runguard, usage
from flexlab import config as flexlab_config
from flexlab.config.errors import one_line
from flexlab.config.schema import FlexlabConfig
from flexlab.registry import load_plugins
from flexlab.report import figure_process
from flexlab.system import resolve
from flexlab.sweep import job


def register_sweep_plugins() -> None:
    """Register the default sweeper and launcher (``hydra_plugins.flexlab_launch``) with Hydra, which does not
    see them in an editable install.  After Hydra's own scan: it executes the core plugin modules again, and
    the classes must derive from the basic sweeper it then holds."""
    from hydra.core.plugins import Plugins

    plugins = Plugins.instance()
    from hydra_plugins.flexlab_launch import LocalLauncher, PlannedSweeper
    from hydra_plugins.flexlab_launch.ray_launcher import RayLauncher

    for plugin in (PlannedSweeper, LocalLauncher, RayLauncher):
        plugins.register(plugin)


load_plugins()  # user plants and controllers, here and in every sweep worker that imports this module
register_sweep_plugins()
# Every line out at once: a sweep worker (a loky process) may be ended without flushing a buffered stdout,
# which lost the last job's "-> folder" line under load.
sys.stdout.reconfigure(line_buffering=True)


def verdicts(claims) -> str:
    """'P1=fails P2a=fails ...': the claims in one line."""
    return " ".join(f"{c.id}={c.verdict.value}" for c in claims)


def crosscheck_line(cc) -> str:
    """'cross-check bdf rtol 1e-11: metrics disagreeing: none; fragile verdicts: P4'."""
    return (f"cross-check {cc.integrator} rtol {cc.rtol:g}: metrics disagreeing: {', '.join(cc.disagreeing) or 'none'}; "
            f"fragile verdicts: {', '.join(cc.fragile) or 'none'}"
            + (f"; unconfirmed (cross-check {cc.status}): {', '.join(cc.unconfirmed)}" if cc.unconfirmed else ""))


def run_comparison(typed: FlexlabConfig, overrides: list[str], folder: Path) -> str:
    """Compose each variant (this run's overrides + its own + its tuned gains), run them as one job; with
    ``comparison.scenarios``, once per scenario."""
    settings = typed.comparison
    gains = compare.read_tuned_gains(settings)

    def variant_configs(extra: list[str]) -> dict[str, FlexlabConfig]:
        return {v.label: compose_typed([*overrides, *extra, *v.overrides,
                                        *compare.gain_overrides(gains.get(v.label, {}))])
                for v in settings.variants}

    if settings.scenarios:
        configs = {}
        for scenario in settings.scenarios:
            try:
                configs[scenario] = variant_configs([f"scenario={scenario}"])
            except Exception as err:  # noqa: BLE001 - a composition error names the scenario and the key
                line = one_line(err)
                if line is None:
                    raise
                raise flexlab_config.ConfigError("comparison.scenarios", scenario, line) from None
        result = compare.run_scenarios(settings, configs, gains)
        compare.write_scenarios(result, folder, overrides=overrides)
        for scenario, comparison in result.comparisons.items():
            print(f"flexlab: {scenario}: " + " ".join(
                f"{label}={o.metrics['max_abs_s1_final'] if o.metrics['status'] == 'ok' else o.metrics['status']}"
                for label, o in comparison.outcomes.items()))
        return "ok"
    comparison = compare.run(settings, variant_configs([]))
    compare.write(comparison, folder, overrides=overrides)
    for label, o in comparison.outcomes.items():
        m = o.metrics
        print(f"flexlab: {label}: status={m['status']} max|s1|_final={m['max_abs_s1_final']:.4g} "
              f"max|u|={m['max_abs_u']:.4g}")
        if o.crosscheck is not None:
            print(f"flexlab: {label}: {crosscheck_line(o.crosscheck)}")
    for claim in comparison.claims:
        print(f"flexlab: {claim.id} {claim.verdict.value}: {claim.detail}")
    return "ok"


def compose_typed(overrides) -> FlexlabConfig:
    """A validated config composed with ``overrides`` inside the running Hydra app (jobs that compose others).

    The command line's ``hydra.searchpath`` comes along: Hydra keeps it among its own overrides, not the
    task's, and without it a variant could not name an option or experiment of the user's config folders.
    """
    searchpath = [o for o in HydraConfig.get().overrides.hydra if o.lstrip("+").split("=", 1)[0] == "hydra.searchpath"]
    return flexlab_config.to_typed(hydra.compose("config", overrides=[*searchpath, *overrides]))


def run_fair(typed: FlexlabConfig, overrides: list[str], folder: Path) -> str:
    from flexlab import fair

    result = fair.run(typed.fair, compose_typed, folder, overrides, log=lambda line: print(f"flexlab: {line}"))
    fair.write(result, folder, overrides)
    for case in result.cases:
        for outcome in case.budgets:
            for claim in outcome.equal_effort:
                print(f"flexlab: {case.case.spec.label} {claim.id} {claim.verdict.value}")
    return "ok"


def run_tune(typed: FlexlabConfig, overrides: list[str], folder: Path) -> str:
    from flexlab import tune

    tuning = tune.run(typed, folder)
    tune.write(tuning, folder, overrides=overrides)
    print(f"flexlab: {typed.run.name}: {tune.summary_line(tuning)}")
    return "ok" if tuning.best is not None else "no feasible trial"


def run_certificate(typed: FlexlabConfig, overrides: list[str], folder: Path) -> str:
    certified = pipeline.certify(typed)
    pipeline.write_certificate(certified, folder, overrides=overrides)
    print(f"flexlab: {typed.run.name}: {verdicts(certified.claims)}")
    return "ok"


def run_montecarlo(typed: FlexlabConfig, overrides: list[str], folder: Path) -> str:
    from flexlab.montecarlo import runner

    summary = runner.run_and_write(typed, folder, overrides=overrides)
    print(f"flexlab: {typed.run.name}: {summary}")
    return "ok"


def run_simulation(typed: FlexlabConfig, overrides: list[str], folder: Path, fork_figures: bool = False) -> str:
    outcome = pipeline.execute(typed, figures_to=runfiles.RunFolder(folder).figures if fork_figures else None)
    pipeline.write(outcome, folder, overrides=overrides, fork_figures=fork_figures)
    m = outcome.metrics
    print(f"flexlab: {typed.run.name}: status={m['status']} max|s1|_final={m['max_abs_s1_final']:.4g} "
          f"rms(s1)_final={m['rms_s1_final']:.4g} max|u|={m['max_abs_u']:.4g}")
    print(f"flexlab: {typed.run.name}: {verdicts(outcome.claims)}")
    if outcome.crosscheck is not None:
        print(f"flexlab: {typed.run.name}: {crosscheck_line(outcome.crosscheck)}")
    return m["status"]


def job_kind(typed: FlexlabConfig, sweeping: bool = False):
    """The function that runs this config's kind of job.

    A single run draws its figures in a forked process while it judges its claims (the second
    core is idle then); a sweep's jobs do not, since the launcher already keeps every core busy.
    """
    if typed.comparison is not None:
        return run_comparison
    if typed.fair is not None:
        return run_fair
    if typed.tune is not None:
        return run_tune
    if typed.run.mode == "certify":
        return run_certificate
    if typed.montecarlo is not None:
        return run_montecarlo
    return functools.partial(run_simulation, fork_figures=not sweeping)


def forks_run_figures(typed: FlexlabConfig, kind) -> bool:
    """Does this job (``kind``, from :func:`job_kind`) draw one run's figures in a forked process (the one
    cli() forked ahead)?"""
    return typed.run.figures and getattr(kind, "keywords", {}).get("fork_figures", False)


# An absolute folder: conf/ of the source tree, or flexlab.conf of an installed wheel (flexlab.config.location).
@hydra.main(config_path=str(flexlab_config.CONF_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    hydra_cfg = HydraConfig.get()
    folder = Path(hydra_cfg.runtime.output_dir)
    overrides = list(hydra_cfg.overrides.task)
    if hydra_cfg.mode != RunMode.MULTIRUN:  # the run guard callback already holds the run folder
        run_job(cfg, folder, overrides, sweeping=False)
        return
    with job.claimed(folder) as ours:  # a concurrent resume of the same sweep may be writing it
        if ours:
            run_job(cfg, folder, overrides, sweeping=True)


def run_job(cfg: DictConfig, folder: Path, overrides: list[str], sweeping: bool) -> None:
    """Validate, skip (resume) or run one job and record its outcome in ``folder``."""
    start = time.perf_counter()
    try:
        typed = flexlab_config.to_typed(cfg)
        if typed.comparison is None:
            resolve(typed)
    except flexlab_config.ConfigError as err:
        print(f"flexlab: invalid configuration: {err}", file=sys.stderr)
        if not sweeping:
            sys.exit(2)
        job.record_failure(folder, job.INVALID, str(err), overrides=overrides)
        return
    if sweeping and typed.run.resume and job.already_done(folder, typed):
        print(f"flexlab: {typed.run.name}: complete result for this config already in {folder}, skipped")
        return
    job.begin(folder)
    seeds = {"montecarlo.seed": typed.montecarlo.seed} if typed.montecarlo is not None else {}
    kind = job_kind(typed, sweeping)
    if not forks_run_figures(typed, kind):
        figure_process.release()  # forked by cli() in case this job drew a run's figures: it draws none
    try:
        status = kind(typed, overrides, folder)
    except flexlab_config.ConfigError as err:  # a comparison variant that does not validate
        print(f"flexlab: invalid configuration: {err}", file=sys.stderr)
        if not sweeping:
            sys.exit(2)
        job.record_failure(folder, job.INVALID, str(err), overrides=overrides)
        return
    except Exception as err:  # noqa: BLE001 - a sweep records the failure and goes on
        if not sweeping:
            raise
        message = job.exception_message(err)
        print(f"flexlab: {typed.run.name}: job raised {message}", file=sys.stderr)
        job.record_failure(folder, job.ERROR, message, cfg=typed, wall_time_s=time.perf_counter() - start,
                           overrides=overrides)
        return
    job.record_provenance(folder, typed, complete=True, status=status, seeds=seeds,
                          wall_time_s=time.perf_counter() - start, overrides=overrides)
    print(f"flexlab: {typed.run.name} -> {folder}")
    if typed.run.publish and not sweeping:
        try:
            print(f"flexlab: published -> {publish.publish(folder, Path(publish.declared_target(cfg)))}")
        except publish.PublishError as err:
            print(f"flexlab: not published: {err}", file=sys.stderr)
            sys.exit(2)


def entry() -> None:
    """``--help`` / ``-h``: flexlab's own page (every option, described; :mod:`flexlab.usage`); else Hydra's entry.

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
        # shutdown need not walk them (~0.2 s of cvxpy's, scipy's and matplotlib's objects).
        gc.freeze()


def _entry_with_one_line_errors() -> None:
    if "HYDRA_FULL_ERROR" in os.environ:
        entry()
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        entry()
    except Exception as err:  # noqa: BLE001 - configuration errors become one line, the rest propagate
        line = one_line(err)
        if line is None:
            raise
        print(f"flexlab: invalid configuration: {line}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    runguard.register_resolver()  # the default run folder names use it (conf/config.yaml)
    cli()
