"""One simulation, end to end, with plain values: config -> loop -> result -> metrics -> claims -> files.

Nothing here knows about Hydra; ``__main__`` composes the config and hands
it over, tests call :func:`execute` and :func:`write` directly, and
:mod:`flexlab.api` (``flexlab.run``) hands a :class:`RunOutcome` to notebooks
and scripts.  :func:`render` draws the figures and the report from an outcome
alone, so a run read back from its folder (:mod:`flexlab.jobs.run.readback`)
is re-rendered by the same code.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from flexlab.claims import Claim, judge_run
from flexlab.claims.crosscheck import CrossCheck, compare, crosscheck_sim
from flexlab.claims.user_specs import compile_user_specs
from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.phases import phase
from flexlab.metrics import compute_metrics
from flexlab.report import outcome_summary
from flexlab.report.claims_report import crosscheck_section, observer_section, verdict_table
from flexlab.report.figure_process import FigureProcess
from flexlab.report.run_report import config_yaml, run_report
from flexlab.runs import jobstate, runfiles, runlock
from flexlab.sim import ClosedLoop, SimResult, build_closed_loop
from flexlab.sim.integrate import Simulator

if TYPE_CHECKING:
    import matplotlib.pyplot as plt
    import pandas as pd


@dataclass(repr=False)
class RunOutcome:
    """One simulated run: config, loop, result, metrics and judged claims (``flexlab.run`` / ``flexlab.load``).

    In a notebook it shows its status, headline metrics and verdicts (:mod:`flexlab.report.outcome_summary`);
    :meth:`plot` draws the run's figures.
    """

    cfg: FlexlabConfig
    loop: ClosedLoop
    result: SimResult
    metrics: dict
    timings: dict[str, float] = field(default_factory=dict)
    claims: list[Claim] = field(default_factory=list)
    overrides: list[str] = field(default_factory=list)  # what the config was composed with (for the report)
    crosscheck: CrossCheck | None = None  # with sim.crosscheck
    figures: FigureProcess | None = None  # being drawn while the claims were judged (execute(figures_to=...))

    @property
    def frame(self) -> pd.DataFrame:
        """The time series: ``t`` and every logged signal, as ``timeseries.parquet`` holds it."""
        return self.result.frame()

    def __repr__(self) -> str:
        return outcome_summary.short_repr("RunOutcome", self.cfg.run.name, self.metrics["status"], self.metrics,
                                          self.claims)

    def _repr_markdown_(self) -> str:
        return outcome_summary.markdown(f"flexlab run {self.cfg.run.name}", self.metrics["status"], self.metrics,
                                        self.claims)

    def _repr_html_(self) -> str:
        return outcome_summary.as_html(f"flexlab run {self.cfg.run.name}", self.metrics["status"], self.metrics,
                                       self.claims)

    def plot(self) -> dict[str, plt.Figure]:
        """The run's figures (the ones its folder's ``figures/`` holds), by file name, as matplotlib figures."""
        from flexlab.report import figures as figs  # matplotlib: only a caller that draws pays for it

        builders = figs.run_figures(self.result, self.loop.layout, self.cfg.metrics.final_window_s, self.cfg.sim.T,
                                    self.cfg.claims.tracking_tol)
        return {name: build() for name, build in builders.items()}

    def write(self, folder: Path) -> runfiles.RunFolder:
        """Write a complete run folder, as ``python -m flexlab`` leaves it (see :func:`write_complete`)."""
        return write_complete(self, Path(folder))


def execute(cfg: FlexlabConfig, figures_to: Path | None = None) -> RunOutcome:
    """Build the closed loop, simulate it, measure it and judge the paper's claims.

    ``figures_to`` (a run folder's figure folder, with ``run.figures``): the figures are drawn there
    by a forked process while the claims are judged (:mod:`flexlab.report.figure_process`);
    :func:`write` waits for them.
    """
    talk = cfg.run.progress
    start = time.perf_counter()
    with phase("building and compiling the closed loop", talk):
        loop = build_closed_loop(cfg)
        compile_user_specs(cfg, loop.signal_names)  # a spec over a signal the loop does not log: refused before the run
        simulator = Simulator(loop, cfg.sim)
    built = time.perf_counter()
    with phase(f"simulating {cfg.sim.T:g} s ({cfg.sim.integrator})", talk):
        result = simulator.run()
        metrics = compute_metrics(result, cfg, loop.layout)
    timings = {"symbolic build + integrator setup": built - start, "simulation": result.wall_time_s}
    judged = time.perf_counter()
    figures = (FigureProcess(result, loop.layout, cfg.metrics.final_window_s, cfg.sim.T,
                             cfg.claims.tracking_tol, figures_to)
               if figures_to is not None and cfg.run.figures else None)
    with phase("judging the claims", talk):
        claims = judge_run(cfg, loop, result, metrics)
    timings["claims"] = time.perf_counter() - judged
    checked = None
    if cfg.sim.crosscheck is not None:
        start = time.perf_counter()
        with phase(f"cross-checking with {cfg.sim.crosscheck}", talk):
            checked, claims = cross_check(cfg, loop, metrics, claims)
        timings[f"cross-check ({checked.integrator}, rtol {checked.rtol:g}) + its claims"] = time.perf_counter() - start
    return RunOutcome(cfg, loop, result, metrics, timings, claims, crosscheck=checked, figures=figures)


def cross_check(cfg: FlexlabConfig, loop: ClosedLoop, metrics: dict,
                claims: list[Claim]) -> tuple[CrossCheck, list[Claim]]:
    """The run again with ``sim.crosscheck`` at 100 x tighter tolerances, its claims judged, both compared."""
    second_cfg = dataclasses.replace(cfg, sim=crosscheck_sim(cfg.sim))
    result = Simulator(loop, second_cfg.sim).run()
    second = compute_metrics(result, second_cfg, loop.layout)
    return compare(cfg, loop.layout, metrics, second, claims, judge_run(second_cfg, loop, result, second),
                   result.status.value)




def write(outcome: RunOutcome, folder: Path, overrides: Sequence[str] = (),
          fork_figures: bool = False) -> runfiles.RunFolder:
    """Write table, metrics, figures and report into ``folder``.

    ``fork_figures``: draw half the figures in a forked process (see :func:`flexlab.report.figures.write_figures`).
    """
    run = runfiles.RunFolder(Path(folder))
    runfiles.write_parquet(run.timeseries, outcome.result.frame())
    runfiles.write_json(run.metrics, outcome.metrics)
    runfiles.write_json(run.claims, [c.to_dict() for c in outcome.claims])
    if outcome.crosscheck is not None:
        runfiles.write_json(run.crosscheck, outcome.crosscheck.to_dict())
    runfiles.write_text(run.config, config_yaml(outcome.cfg))
    render(outcome, run.root, overrides, fork_figures=fork_figures, figures=outcome.cfg.run.figures)
    return run


def render(outcome: RunOutcome, folder: Path, overrides: Sequence[str] = (), fork_figures: bool = False,
           figures: bool = True, note: str = "") -> list[str]:
    """Draw the figures (with ``figures``) and write ``report.md`` into ``folder``; the figures' names.

    Figures a forked process has been drawing since the simulation (``execute(figures_to=...)``) are
    waited for instead.  ``note``: a line under the report's opening (e.g. that it was re-rendered
    from the folder's files).
    """
    run = runfiles.RunFolder(Path(folder))
    cfg = outcome.cfg
    names: list[str] = []
    if figures and outcome.figures is not None:  # drawn since the simulation, by a forked process
        with phase("drawing the figures", cfg.run.progress):
            names = outcome.figures.finish()
        outcome.timings["figures (forked, during the claims)"] = time.perf_counter() - outcome.figures.started
    elif figures:
        from flexlab.report import figures as figs  # matplotlib: only a run that draws pays for it

        start = time.perf_counter()
        with phase("drawing the figures", cfg.run.progress):
            names = figs.write_figures(figs.run_figures(outcome.result, outcome.loop.layout, cfg.metrics.final_window_s,
                                                        cfg.sim.T, cfg.claims.tracking_tol), run.figures,
                                       fork=fork_figures)
        outcome.timings["figures"] = time.perf_counter() - start
    verdicts = verdict_table(outcome.claims) if outcome.claims else ""
    report = run_report(cfg, outcome.metrics, names, outcome.timings, overrides, verdicts=verdicts,
                        sections=crosscheck_section(outcome.crosscheck) + observer_section(outcome.claims),
                        system=outcome.loop.system)
    if note:
        title, _, rest = report.partition("\n")
        report = f"{title}\n\n> {note}\n{rest}"
    runfiles.write_text(run.report, report)
    return names


def write_complete(outcome: RunOutcome, folder: Path) -> runfiles.RunFolder:
    """:func:`write`, then ``provenance.json`` (written last: the folder is complete), holding the folder's lock.

    Raises :class:`flexlab.runs.runlock.FolderBusy` if another process is writing the folder.
    """
    folder = Path(folder)
    with runlock.FolderLock(folder):
        runfiles.remove_stale_tmp(folder)
        jobstate.begin(folder)
        run = write(outcome, folder, overrides=outcome.overrides)
        jobstate.record_provenance(folder, outcome.cfg, complete=True, status=outcome.metrics["status"],
                                   wall_time_s=sum(outcome.timings.values()), overrides=outcome.overrides,
                                   kind="simulate")
    return run
