"""A fair comparison's folder: each comparison and search, the tuned gains files, the figures and the report
(budgets, searches, tuned gains, P7 at equal effort)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from flexlab.jobs.compare import report as compare_report  # noqa: E402
from flexlab.jobs.fair.equal_effort import FairComparison, budget_label, gains_file, summary  # noqa: E402
from flexlab.jobs.tune import report as tune_report  # noqa: E402
from flexlab.claims import floor as accuracy  # noqa: E402
from flexlab.jobs.tune import search as tune  # noqa: E402
from flexlab.jobs.tune.search import search_space  # noqa: E402
from flexlab.report.markdown import fmt, table  # noqa: E402
from flexlab.runs import runfiles  # noqa: E402

OBJECTIVE, EFFORT = "max_abs_s1_final", "max_abs_u"


def tradeoff(case) -> plt.Figure:
    """One panel per budget: every controller's finished trials (filled: within budget), its choice (star)."""
    fig, axes = plt.subplots(1, len(case.budgets), figsize=(6.2 * len(case.budgets), 4.4), squeeze=False,
                             sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, outcome in zip(axes[0], case.budgets):
        for k, (label, tuning) in enumerate(outcome.tunings.items()):
            colour = colours[k % len(colours)]
            done = [r for r in tuning.rows if r["status"] == "ok" and math.isfinite(r["objective"])]
            inside = [r for r in done if r["feasible"]]
            over = [r for r in done if not r["feasible"]]
            ax.scatter([r[EFFORT] for r in inside], [r[OBJECTIVE] for r in inside], s=16, color=colour,
                       label=f"{label} ({len(inside)} within, {len(over)} over, "
                             f"{len(tuning.rows) - len(done)} lost)")
            ax.scatter([r[EFFORT] for r in over], [r[OBJECTIVE] for r in over], s=16, facecolors="none",
                       edgecolors=colour)
            if tuning.best is not None:
                ax.plot(tuning.best[EFFORT], tuning.best[OBJECTIVE], "*", ms=15, color=colour, mec="k")
        ax.axvline(outcome.budget, color="k", ls="--", lw=1)
        ax.set(xscale="log", yscale="log", xlabel="max |u| over the run [N m]",
               title=f"{case.case.spec.label}: budget max |u| ≤ {outcome.budget:g}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    axes[0][0].set_ylabel("final-window max |s1| [rad]\n(hollow: over budget; ★ chosen)")
    fig.tight_layout()
    return fig


def convergence(case) -> plt.Figure:
    """One panel per budget: every variant's best-so-far curve for each seed (the searches' evidence)."""
    fig, axes = plt.subplots(1, len(case.budgets), figsize=(6.2 * len(case.budgets), 4.2), squeeze=False,
                             sharey=True)
    for ax, outcome in zip(axes[0], case.budgets):
        for label, tuning in outcome.tunings.items():
            if tuning.best is not None:
                tune_report.convergence_figure(tuning, ax=ax, label=label)
        ax.set_title(f"{case.case.spec.label}: best so far, max |u| ≤ {outcome.budget:g}")
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return fig


def figures(fair) -> dict:
    """One trade-off and one convergence figure per case, by file name."""
    out = {}
    for case in fair.cases:
        out[f"tradeoff_{case.case.spec.label}.png"] = tradeoff(case)
        out[f"convergence_{case.case.spec.label}.png"] = convergence(case)
    return out


def close(figs) -> None:
    """Free the figures once written (matplotlib keeps every open figure)."""
    for fig in figs.values():
        plt.close(fig)


def _verdict(claim) -> str:
    return f"**{claim.verdict.value}**"


def _p7_rows(case) -> list[list[str]]:
    """Per baseline: P7 at the options' gains, then at equal effort for each budget."""
    options = {c.statement.rsplit(" vs ", 1)[-1]: c for c in case.options.claims if c.id.startswith("P7")}
    rows = []
    for label, claim in options.items():
        row = [label, f"{_verdict(claim)}: {_tracking(claim)}"]
        for outcome in case.budgets:
            equal = next(c for c in outcome.equal_effort if c.statement.split(" vs ", 1)[1].startswith(label))
            row.append(f"{_verdict(equal)}: {_tracking(equal)}")
        rows.append(row)
    return rows


def _tracking(claim) -> str:
    """'0.108 vs 9.2e-10' from a P7 claim's value (final-window max |s1|, ours vs theirs), or its detail."""
    value = claim.value or {}
    s1 = value.get(OBJECTIVE) if isinstance(value, dict) else None
    if not s1:
        return claim.detail
    u = value.get(EFFORT, {})
    open_search = "" if value.get("converged", True) else " (rests on a not-converged search)"
    return (f"max |s1| {accuracy.shown(s1['ours'], s1.get('floor_ours'), fmt)} vs "
            f"{accuracy.shown(s1['baseline'], s1.get('floor_baseline'), fmt)}; max |u| {fmt(u.get('ours'))} vs "
            f"{fmt(u.get('baseline'))}{open_search}")


def _gains_rows(case) -> list[list[str]]:
    rows = []
    for outcome in case.budgets:
        for label, tuning in outcome.tunings.items():
            feasible = sum(r["feasible"] for r in tuning.rows)
            lost = sum(r["status"] != "ok" for r in tuning.rows)
            if tuning.best is None:
                rows.append([fmt(outcome.budget), label, "— (none within budget)", "—", "—", "—",
                             f"{feasible}", f"{lost}"])
                continue
            gains = ", ".join(f"{k} = {v:.4g}" for k, v in tuning.best_gains().items()) + \
                (" (from the **CMA-ES refinement**)" if tuning.best.get("refined") else "")
            rows.append([fmt(outcome.budget), label, gains, tune.objective_text(tuning),
                         f"{fmt(tuning.best[EFFORT])} ({100 * tuning.best[EFFORT] / outcome.budget:.0f} % of the budget)",
                         _evidence(tuning), f"{feasible}", f"{lost}"])
    return rows


def _evidence(tuning) -> str:
    """The seeds' spread of the best and the convergence mark, in a cell."""
    spread = tuning.spread()
    marks = ", ".join(f"seed {s.seed} not converged" for s in tuning.searches if not s.converged)
    if spread is None:
        text = "not every seed found gains within the budget"
    elif spread["below_floor"]:
        text = f"every seed below the trials' floor {fmt(tuning.trial_floor)}"
    else:
        text = f"{fmt(spread['min'])} – {fmt(spread['max'])}"
    restarts = sum(s.restarts for s in tuning.searches)
    return text + (f"; **{marks}**" if marks else "; converged") + (f"; {restarts} restart(s)" if restarts else "")


def _options_rows(case) -> list[list[str]]:
    floors = case.options.floors()
    return [[label, m["status"], accuracy.shown(m[OBJECTIVE], floors[label][OBJECTIVE], fmt), fmt(m[EFFORT])]
            for label, m in case.options.variant_metrics().items()]


def _search_rows(case) -> list[list[str]]:
    rows = []
    for label, cfg in case.case.variants.items():
        space = search_space(cfg)
        rows.append([label, cfg.controller.name, "; ".join(
            f"{k} ∈ [{fmt(r.low)}, {fmt(r.high)}]{' log' if r.log else ''}" for k, r in space.items())])
    return rows


def _claims_rows(case) -> list[list[str]]:
    rows = [["options' gains", c.id, _verdict(c), c.detail] for c in case.options.claims if c.id in ("P6", "P8")]
    for outcome in case.budgets:
        if outcome.comparison is None:
            rows.append([f"tuned, max |u| ≤ {fmt(outcome.budget)}", "P8", "**not applicable**",
                         "no comparison at this budget (the claimed variant or all baselines found no gains within it)"])
            continue
        rows += [[f"tuned, max |u| ≤ {fmt(outcome.budget)}", c.id, _verdict(c), c.detail]
                 for c in outcome.comparison.claims if c.id == "P8"]
    return rows


def markdown(fair, figure_names: Iterable[str], overrides: Iterable[str] = ()) -> str:
    """The fair comparison's report: per case the search spaces, tuned gains, P7 at equal effort, P6 and P8."""
    s = fair.settings
    lines = ["# flexlab fair comparison", "",
             "Every controller of each comparison is tuned for its own gains under the **same effort budget** "
             f"(max |u| over the whole run) and the **same search effort** ({s.trials} trials of Optuna's TPE for each "
             f"of {s.seeds} seeds from {s.seed}, {s.startup_trials} random start-up trials, trial 0 at the option's "
             "own gains, then the smaller budgets' best"
             + (f"; then {s.refine_trials} trials of a CMA-ES refinement from each seed's best within the budget, "
                "`fair.refine_trials`" if s.refine_trials else "") + "), on "
             "the same plant, reference and horizon; then the tuned controllers are compared with the metrics, "
             "P6–P8 of `+experiment=baselines`. **P7 at equal effort** is judged beside P7 at the options' gains. "
             "The objective is the final-window max |s1|; a trial over the budget, or one that does not finish, "
             "is never chosen.", "",
             f"Overrides of every case: {' '.join(f'`{o}`' for o in s.overrides) or '—'}; of this job: "
             f"{' '.join(f'`{o}`' for o in overrides) or '—'}.", ""]
    for case in fair.cases:
        spec, base = case.case.spec, case.case.base
        lines += [f"## {spec.label}: plant `{base.plant.name}` (`+experiment={spec.experiment}`)", "",
                  f"Budgets max |u| ≤ {', '.join(fmt(b) for b in spec.budgets)}; reference `{base.reference.kind}`, "
                  f"scenario `{base.scenario.name}`, T = {base.sim.T:g} s, final window {base.metrics.final_window_s:g} s, "
                  f"sim.integrator {base.sim.integrator} rtol {base.sim.rtol:g}.", "", "### Search spaces", "",
                  table(["variant", "controller", "gains searched"], _search_rows(case)), "",
                  "### At the options' gains", "",
                  table(["variant", "status", "final max |s1| [rad]", "max |u|"], _options_rows(case)), "",
                  "### Tuned gains", "",
                  f"Each variant's best over {s.seeds} seeds × {s.trials} trials; a larger budget's searches start "
                  "from every smaller budget's best gains (so they never do worse). The objective is shown against "
                  "its accuracy floor (`< floor`: below what the integrator resolves); the spread column gives "
                  "the best of each seed's search, and a search whose best still improved by more than "
                  f"{100 * s.converged_tol:g} % over its last quarter is marked not converged.", "",
                  table(["budget", "variant", "tuned gains", "final max |s1| [rad]", "max |u| used",
                         "best over the seeds (spread), convergence", "trials within budget", "trials lost"],
                        _gains_rows(case)), "",
                  "### P7: at the options' gains and at equal effort", "",
                  table(["baseline", "P7, options' gains", *(f"P7 at equal effort, max |u| ≤ {fmt(b.budget)}"
                                                               for b in case.budgets)], _p7_rows(case)), "",
                  "### P6, P8", "", table(["gains", "claim", "verdict", "measured"], _claims_rows(case)), "",
                  f"In the job folder: the comparison reports `{spec.label}/options/report.md`, "
                  + ", ".join(f"`{spec.label}/budget_{b.budget:g}/comparison/report.md`" for b in case.budgets
                              if b.comparison is not None)
                  + f"; each search: `{spec.label}/budget_<B>/tuning/<variant>/report.md`; the tuned gains: "
                  f"`gains/{spec.label}_budget_<B>.yaml`.", ""]
    lines += ["## Reading the numbers", "",
              "- The budget bounds max |u| over the whole run, so the start-up transient counts: a controller "
              "whose peak is its first sample is tuned against that peak.",
              "- State-feedback backstepping measures the whole true state; every other variant sees only y.",
              "- P7 judges tracking only; the effort of each tuned controller is listed, and is within the budget "
              "by construction.",
              "- A search is a finite sample: with more trials a controller may do better; the number of trials "
              "within budget and lost (diverged/failed) says how hard its space was.",
              "- An error below its accuracy floor (written `< floor`: 10 × the difference from the run repeated "
              "at 100 × tighter tolerances when `sim.crosscheck` is set, else 10 × the tolerances) is of the order "
              "of the integrator's own error: two such values are a tie whatever their digits, a P7 they decide is "
              "inconclusive, and a search chose among them the one with the least effort.", ""]
    lines += ["## Figures", ""] + [f"![{n}](figures/{n})" for n in figure_names]
    lines += ["", "## Timing", "", table(["stage", "seconds"], fair.timings.items())]
    return "\n".join(lines)


def write(fair: FairComparison, folder: Path, overrides: Sequence[str] = ()) -> Path:
    """Each comparison folder, each search's folder, the gains files, the figures and report.md."""
    folder = Path(folder)
    for case in fair.cases:
        compare_report.write(case.options, folder / case.case.spec.label / "options")
        for outcome in case.budgets:
            where = folder / case.case.spec.label / budget_label(outcome.budget)
            for label, tuning in outcome.tunings.items():
                tune_report.write(tuning, where / "tuning" / label)
            if outcome.comparison is not None:
                compare_report.write(outcome.comparison, where / "comparison")
            runfiles.write_text(folder / "gains" / f"{case.case.spec.label}_{budget_label(outcome.budget)}.yaml",
                                f"# Tuned gains by variant label ({case.case.spec.experiment}, max |u| <= "
                                f"{outcome.budget:g}); use with comparison.tuned_gains=<this file>\n"
                                + yaml.safe_dump(gains_file(case, outcome), sort_keys=False))
    drawn = figures(fair)
    for name, fig in drawn.items():
        runfiles.write_figure(folder / "figures" / name, fig)
    close(drawn)
    runfiles.write_json(folder / "fair.json", summary(fair))
    return runfiles.write_text(folder / "report.md", markdown(fair, list(drawn), overrides))


__all__ = ["close", "figures", "markdown", "write"]
