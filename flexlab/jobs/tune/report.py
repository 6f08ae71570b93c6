"""A tuning job's folder: the trials table, the tuned option, the tracking-vs-effort figure and the report."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from flexlab.jobs.tune.refine import SIGMA0  # noqa: E402
from flexlab.jobs.tune.search import (  # noqa: E402
    EFFORT, OBJECTIVE, STUDY_FILE, TRIALS_CSV, TRIALS_PARQUET, Tuning, option_name, pareto_front, summary_line, tuned_option)
from flexlab.claims import floor as accuracy  # noqa: E402
from flexlab.report.markdown import fmt, table  # noqa: E402
from flexlab.report.run_report import configuration_section  # noqa: E402
from flexlab.runs import runfiles  # noqa: E402


STUDY_LINE = (f"Every trial of every seed is in `{STUDY_FILE}`, Optuna's SQLite storage, beside this report: to browse "
              f"the studies (each trial, its gains, the history), run `optuna-dashboard sqlite:///{STUDY_FILE}` in this "
              "folder (`pip install optuna-dashboard`; flexlab does not need it).")


def tradeoff_figure(tuning, ax=None, label: str | None = None):
    """Every finished trial at (max |u|, final-window max |s1|), the budget, the Pareto front and the choice."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(8.6, 4.6))
    else:
        fig = ax.figure
    rows = tuning.rows
    done = [r for r in rows if r["status"] == "ok" and math.isfinite(r["objective"])]
    for subset, style, name in (([r for r in done if r["feasible"]], dict(marker="o", color="tab:blue"), "within budget"),
                                ([r for r in done if not r["feasible"]], dict(marker="o", color="tab:orange"),
                                 "over budget")):
        if subset:
            ax.scatter([r[EFFORT] for r in subset], [r[OBJECTIVE] for r in subset], s=18, alpha=0.8,
                       label=f"{label + ': ' if label else ''}{name} ({len(subset)})", **style)
    front = pareto_front(rows)
    if front:
        ax.step([r[EFFORT] for r in front], [r[OBJECTIVE] for r in front], where="post", color="k", lw=1.2,
                label="Pareto front (finished trials)")
    lost = [r for r in rows if not (r["status"] == "ok" and math.isfinite(r["objective"]))]
    if lost:
        ax.text(0.01, 0.98, f"{len(lost)} trial(s) did not finish (diverged/failed): not plotted",
                transform=ax.transAxes, va="top", fontsize=8, color="tab:red")
    ax.axvline(tuning.settings.budget, color="tab:red", ls="--", lw=1, label=f"budget {tuning.settings.budget:g}")
    if tuning.best is not None:
        ax.plot(tuning.best[EFFORT], tuning.best[OBJECTIVE], "*", ms=14, color="gold", mec="k", label="chosen")
    ax.set(xscale="log", yscale="log", xlabel="max |u| over the run [N m]",
           ylabel="final-window max |s1| [rad]", title=f"Tracking vs effort: {tuning.cfg.controller.name} on "
           f"{tuning.cfg.plant.name}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    if own:
        fig.tight_layout()
    return fig


def convergence_figure(tuning, ax=None, label: str | None = None):
    """Each seed's best-so-far curve: the best feasible objective after each trial, and the accuracy floor."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(7.0, 4.0))
    else:
        fig = ax.figure
    for search in tuning.searches:
        mark = "" if search.converged else ", not converged"
        ax.step(np.arange(len(search.curve)), search.curve, where="post", lw=1.3,
                label=f"{label + ' ' if label else ''}seed {search.seed}{mark}")
    ax.axhline(tuning.trial_floor, color="k", ls=":", lw=1, label=f"accuracy floor {tuning.trial_floor:.2g}")
    if tuning.settings.refine_trials:
        ax.axvline(tuning.settings.trials - 0.5, color="tab:gray", ls="--", lw=1, label="CMA-ES refinement from here")
    ax.set(yscale="log", xlabel="trial", ylabel="best final-window max |s1| so far [rad]",
           title=f"Best so far: {tuning.cfg.controller.name}, max |u| ≤ {tuning.settings.budget:g}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if own:
        fig.tight_layout()
    return fig


def searches_table(tuning) -> str:
    """One row per seed: its best, the improvement over its last quarter, converged or not, restarts."""
    tol = tuning.settings.converged_tol
    rows = []
    for s in tuning.searches:
        best = "—" if s.best is None else accuracy.shown(s.best["objective"], tuning.trial_floor, fmt)
        improvement = "—" if s.improvement is None else "first feasible in the last quarter" \
            if math.isinf(s.improvement) else f"{100 * s.improvement:.2g} %"
        rows.append((s.seed, sum(r["feasible"] for r in s.rows), best,
                     "—" if s.best is None else fmt(s.best[EFFORT]),
                     "—" if s.best is None else f"{s.best['trial']} ({origin(s.best)})", improvement,
                     "yes" if s.converged else "**not converged**", f"{s.restarts} ({s.interrupted} trials re-run)"))
    return table(["seed", "within budget", "best final max |s1| [rad]", "its max |u|", "best trial",
                  f"best's improvement over the last quarter (converged: ≤ {100 * tol:g} %)", "converged",
                  "restarts"], rows)


def spread_line(tuning) -> str:
    """The spread of the best over the seeds, in words."""
    spread = tuning.spread()
    if spread is None:
        return "Spread of the best over the seeds: not every seed found a trial within the budget."
    if spread["below_floor"]:
        return (f"Every seed's best is below the trials' accuracy floor ({fmt(tuning.trial_floor)} rad): the seeds "
                "agree to what the integrator resolves.")
    return (f"Spread of the best over the seeds: {fmt(spread['min'])} to {fmt(spread['max'])} rad "
            f"({100 * spread['relative']:.3g} % of the lowest).")


def close(fig) -> None:
    """Free the figure once written (matplotlib keeps every open figure)."""
    plt.close(fig)


def search_table(search) -> str:
    """The searched gains and their ranges, as a markdown table."""
    return table(["gain", "low", "high", "scale"],
                 [(f"`controller.{k}`", fmt(r.low), fmt(r.high), "log" if r.log else "linear")
                  for k, r in search.items()])


def trials_table(tuning, limit: int = 10) -> str:
    """The best ``limit`` trials by objective (finished ones first), with gains, status and effort."""
    names = list(tuning.search)
    ordered = sorted(tuning.rows, key=lambda r: (not r["feasible"], np.nan_to_num(r["objective"], nan=np.inf),
                                                 r["trial"]))[:limit]
    return table(["seed", "trial", "from", *names, "status", "within budget", "final max |s1| [rad]", "max |u|"],
                 [(r.get("seed", "—"), r["trial"], origin(r), *(fmt(r[f"controller.{n}"]) for n in names), r["status"],
                   "yes" if r["feasible"] else "no", accuracy.shown(r["objective"], tuning.trial_floor, fmt),
                   fmt(r.get(EFFORT))) for r in ordered])


def origin(row: dict) -> str:
    """Which search proposed a trial: TPE, or the CMA-ES refinement from the best (``tune.refine_trials``)."""
    return "**CMA-ES refinement**" if row.get("refined") else "TPE"


def refine_line(tuning) -> str:
    """The refinement after each seed's TPE trials, in words (empty: none)."""
    s = tuning.settings
    if not s.refine_trials:
        return ""
    return (f" Then {s.refine_trials} trials of a **CMA-ES refinement** per seed (trials {s.trials}–"
            f"{s.trials + s.refine_trials - 1}; `tune.refine_trials`), started at that seed's best trial within the "
            f"budget with a step of {100 * SIGMA0:g} % of each (log-)range; a trial over the budget is penalised.")


def markdown(tuning, overrides: Iterable[str] = (), figure: str = "figures/tradeoff.png") -> str:
    """The tuning report: the search, its outcome, the chosen gains, the best trials, the trade-off figure, timing."""
    cfg, s = tuning.cfg, tuning.settings
    statuses = {}
    for r in tuning.rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    lines = [f"# flexlab tuning: {cfg.controller.name} on {cfg.plant.name}", "",
             f"Minimise the final-window max |s1| (window {cfg.metrics.final_window_s:g} s of T = {cfg.sim.T:g} s) "
             f"subject to max |u| ≤ **{s.budget:g}** over the whole run, with Optuna's TPE sampler "
             f"(seeds {s.seed}–{s.seed + s.seeds - 1}, {s.trials} trials each, {s.startup_trials} random start-up "
             f"trials, then the model;{refine_line(tuning)} trials over the budget are infeasible and ranked behind every feasible one; a "
             f"run that did not finish is a result, infeasible, never chosen; objectives below the trials' accuracy "
             f"floor ({fmt(tuning.trial_floor)} rad, from the tolerances) are equals, and among them the least effort "
             f"is chosen; the chosen objective's floor: {fmt(tuning.floor)} rad, {floor_source(tuning)}). Reference `{cfg.reference.kind}`, scenario `{cfg.scenario.name}`, "
             f"sim.integrator {cfg.sim.integrator} rtol {cfg.sim.rtol:g}.", "",
             f"**Outcome:** {summary_line(tuning)}.", "", "## Search space", "", search_table(tuning.search), "",
             "## Searches", "", f"Each seed's search; trial 0 onwards: {start_line(tuning)}. A search whose best "
             f"still improved by more than {100 * s.converged_tol:g} % over its last quarter of trials is **not "
             "converged**: more trials may find better gains.", "", searches_table(tuning), "", spread_line(tuning),
             "", "![best so far](figures/convergence.png)", "", STUDY_LINE, ""]
    if tuning.best is not None:
        lines += ["## Chosen gains", "", table(["gain", "value"], [(f"`controller.{k}`", f"{v:.6g}")
                                                              for k, v in tuning.best_gains().items()]), "",
                  f"As a controller option: `conf/controller/{option_name(cfg)}.yaml` in this folder; run it with "
                  f"`hydra.searchpath=[file://<this folder>/conf] controller={option_name(cfg)}` and the same plant, "
                  "reference, scenario and sim settings to get these numbers again.", ""]
    else:
        lines += ["## Chosen gains", "", f"None: no trial finished within max |u| ≤ {s.budget:g}.", ""]
    lines += ["## Trials", "", f"{len(tuning.rows)} trials: " + ", ".join(f"{n} {k}" for k, n in statuses.items())
              + f"; {sum(r['feasible'] for r in tuning.rows)} within budget. The best ten (all in `trials.csv`):", "",
              trials_table(tuning), "", "## Tracking vs effort", "", f"![trade-off]({figure})", "",
              "## Timing", "", table(["stage", "seconds"], tuning.timings.items()), "",
              configuration_section(cfg, overrides)]
    return "\n".join(lines)


def floor_source(tuning) -> str:
    """Where the floor came from."""
    c = tuning.confirmed
    if c is None:
        return "from the tolerances"
    return (f"from the chosen gains run again by {c['integrator']} at rtol {c['rtol']:g}: "
            f"{accuracy.shown(c['objective'], None, fmt)} rad")


def start_line(tuning) -> str:
    """What the searches started from, in words."""
    s = tuning.settings
    parts = (["the option's own gains"] if s.start_from_option else []) + \
        ([f"{len(s.start_from)} given start point(s) (smaller budgets' best gains)"] if s.start_from else [])
    return ", then ".join(parts) + ", then the sampler" if parts else "the sampler from the first trial"


def write(tuning: Tuning, folder: Path, overrides=()) -> dict[str, Path]:
    """trials.parquet/csv, the tuned option (if any trial was feasible), the figure and report.md."""
    folder = Path(folder)
    frame = tuning.frame
    written = {"trials": runfiles.write_parquet(folder / TRIALS_PARQUET, frame)}
    runfiles.write_csv(folder / TRIALS_CSV, frame)
    if tuning.best is not None:
        written["option"] = write_option(folder / "conf" / "controller" / f"{option_name(tuning.cfg)}.yaml",
                                         tuned_option(tuning), tuning)
    figure = tradeoff_figure(tuning)
    runfiles.write_figure(folder / "figures" / "tradeoff.png", figure)
    close(figure)
    figure = convergence_figure(tuning)
    runfiles.write_figure(folder / "figures" / "convergence.png", figure)
    close(figure)
    runfiles.write_json(folder / "searches.json", searches_summary(tuning))
    written["report"] = runfiles.write_text(folder / "report.md", markdown(tuning, overrides))
    return written


def searches_summary(tuning) -> dict:
    """Each seed's search as plain data: best, curve, convergence, restarts; the spread; the floor."""
    return {"seeds": [{"seed": s.seed, "best_trial": None if s.best is None else s.best["trial"],
                       "best_refined": None if s.best is None else bool(s.best.get("refined")),
                       "best_objective": None if s.best is None else s.best["objective"], "curve": s.curve,
                       "improvement_last_quarter": s.improvement, "converged": s.converged,
                       "restarts": s.restarts, "interrupted": s.interrupted} for s in tuning.searches],
            "spread": tuning.spread(), "floor": tuning.floor, "trial_floor": tuning.trial_floor, "confirmed": tuning.confirmed,
            "converged": tuning.converged}


def write_option(path: Path, option: dict, tuning: Tuning) -> Path:
    """The tuned gains as a controller option YAML, its header saying how they were found."""
    best = tuning.best
    refined = f" + {tuning.settings.refine_trials} CMA-ES" if tuning.settings.refine_trials else ""
    header = (f"# Tuned by flexlab's tune job: {tuning.settings.trials}{refined} trials (seeds {tuning.settings.seed}-{tuning.settings.seed + tuning.settings.seeds - 1}), budget "
              f"max|u| <= {tuning.settings.budget:g}, on plant '{tuning.cfg.plant.name}', reference "
              f"'{tuning.cfg.reference.kind}', scenario '{tuning.cfg.scenario.name}', sim.integrator "
              f"{tuning.cfg.sim.integrator} rtol {tuning.cfg.sim.rtol:g}.\n"
              f"# Best trial {best['trial']} ({'CMA-ES refinement' if best.get('refined') else 'TPE'}): final-window max|s1| = {best[OBJECTIVE]:.6g} rad, max|u| = "
              f"{best[EFFORT]:.6g}.\n")
    return runfiles.write_text(path, header + yaml.safe_dump(runfiles.jsonable(option), sort_keys=False))


__all__ = ["close", "convergence_figure", "markdown", "searches_summary", "tradeoff_figure", "write"]
