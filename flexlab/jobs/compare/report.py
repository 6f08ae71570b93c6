"""A comparison's folder: each variant's run folder, the summary, the figures and the report.

Each variant's folder is a complete run folder (``provenance.json`` last, its overrides the job's and the
variant's), so ``flexlab.load``, ``python -m flexlab.rerender`` and ``python -m flexlab.runs`` read it as
they read a run.

Overlays of the tracking error and of u for every variant, the robustness
plot (final-window max |s1| against the mismatch, per parameter), and one
report: metrics table, claims P6–P8 with their numbers, law sizes, grid.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexlab.claims import floor as accuracy  # noqa: E402
from flexlab.jobs.compare.comparison import Comparison, summary  # noqa: E402
from flexlab.jobs.run import simulate  # noqa: E402
from flexlab.report.claims_report import verdict_cell  # noqa: E402
from flexlab.report.markdown import fmt, table  # noqa: E402
from flexlab.report.run_report import configuration_section  # noqa: E402
from flexlab.runs import jobstate, runfiles  # noqa: E402

_METRIC_COLUMNS = [
    ("status", "status"),
    ("max_abs_s1_final", "final max |s1| [rad]"),
    ("rms_s1_final", "final RMS s1 [rad]"),
    ("max_abs_u", "max |u| [N m]"),
    ("control_energy", "∫u² dt [N² m² s]"),
    ("est_e1_final", "final max |position error| of its estimator"),
    ("est_e2_final", "final max |velocity error| of its estimator"),
]


def _overlay(comparison, signals, ylabel, title, lower):
    """Two panels: the signals of every variant (top) and ``lower`` = (transform, ylabel, t_from, yscale).

    ``signals(result, layout)`` gives (name, values) per output or input of the variant."""
    transform, lower_label, t_from, yscale = lower
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.6))
    for label, o in comparison.outcomes.items():
        t = o.result.t
        parts = signals(o.result, o.loop.layout)
        for name, v in parts:
            shown = label if len(parts) == 1 else f"{label} {name}"
            top.plot(t, v, lw=1.3, label=shown)
            keep = t >= t_from
            bottom.plot(t[keep], transform(v[keep]), lw=1.3, label=shown)
    top.set(ylabel=ylabel, title=title)
    bottom.set(xlabel="time t [s]", ylabel=lower_label, yscale=yscale)
    for ax in (top, bottom):
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def tracking_error_overlay(comparison):
    """Every variant's tracking error s1 = y − yr over the run (top) and its magnitude on a log axis (bottom)."""
    def s1(result, layout):
        return [(y, result.signals[y] - result.signals[r]) for y, r in zip(layout.outputs, layout.references)]

    return _overlay(comparison, s1, "s1 = y − yr [rad]", "Tracking error, all controllers",
                    (np.abs, "|s1| [rad] (log)", 0.0, "log"))


def control_overlay(comparison):
    """Every variant's control input over the run (top) and after the first second's transient (bottom)."""
    def u(result, layout):
        return [(name, result.signals[name]) for name in layout.inputs]

    return _overlay(comparison, u, "u [N m]", "Control input, all controllers",
                    (lambda v: v, "u [N m], t ≥ 1 s", 1.0, "linear"))


def robustness_figure(comparison):
    """Final-window max |s1| against the mismatch of each parameter, one line per variant; × where a run did not finish."""
    params = list(dict.fromkeys(r["param"] for r in comparison.robustness))
    fig, axes = plt.subplots(1, len(params), figsize=(5.2 * len(params), 3.8), squeeze=False, sharey=True)
    tol = comparison.settings.tracking_tolerance
    for ax, param in zip(axes[0], params):
        for label in comparison.outcomes:
            rows = [r for r in comparison.robustness if r["param"] == param and r["label"] == label]
            m = np.array([100 * r["mismatch"] for r in rows])
            v = np.array([np.nan if r["max_abs_s1_final"] is None else r["max_abs_s1_final"] for r in rows], float)
            line, = ax.plot(m, v, "o-", lw=1.3, ms=4, label=label)
            lost = np.array([r["status"] != "ok" for r in rows])
            if lost.any():
                ax.plot(m[lost], np.full(lost.sum(), 1.0), "x", color=line.get_color(), ms=9, mew=2)
        ax.axhline(tol, color="k", ls="--", lw=1, label=f"tolerance {tol:g} rad")
        ax.set(xlabel=f"true {param} − nominal [% of nominal]", title=f"mismatch in {param}", yscale="log")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("final-window max |s1| [rad]\n(× at 1: diverged/failed)")
    axes[0][-1].legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def figures(comparison) -> dict:
    """The comparison's figures by file name."""
    return {"tracking_error.png": tracking_error_overlay(comparison),
            "control_input.png": control_overlay(comparison),
            "robustness.png": robustness_figure(comparison)}


def close(figs) -> None:
    """Free the figures once written (matplotlib keeps every open figure)."""
    for fig in figs.values():
        plt.close(fig)


def _claims_table(claims) -> str:
    return table(["claim", "verdict", "threshold", "measured"],
                 [(c.id, verdict_cell(c, f"**{c.verdict.value}**"), c.threshold, c.detail) for c in claims])


def crosscheck_section(comparison) -> list[str]:
    """Each variant against its repetition by a second integrator, and P7 judged again on those runs."""
    checks = {label: o.crosscheck for label, o in comparison.outcomes.items() if o.crosscheck is not None}
    if not checks:
        return []
    cc = next(iter(checks.values()))
    p7 = [c for c in comparison.claims if c.crosscheck is not None]
    lines = ["", "## Cross-check", "",
             f"Every variant repeated by `{cc.integrator}` at 100 x tighter tolerances (rtol {cc.rtol:g}, atol "
             f"{cc.atol:g}) against {cc.reference}; a metric agrees within {cc.threshold:g} relative or "
             f"{cc.floor:g} absolute. P7 is judged again on the repeated runs"
             + (f": fragile {', '.join(c.id for c in p7 if c.fragile) or 'none'}, unconfirmed "
                f"{', '.join(c.id for c in p7 if c.unconfirmed) or 'none'}." if p7 else ".")
             + " The robustness grid (P8) is not repeated.", "",
             table(["variant", "second run", "metrics that disagree", "fragile claims", "unconfirmed claims"],
                   [(label, c.status, ", ".join(c.disagreeing) or "none", ", ".join(c.fragile) or "none",
                     ", ".join(c.unconfirmed) or "none") for label, c in checks.items()])]
    return lines


def _sizes_table(comparison) -> str:
    steps = list(dict.fromkeys(s.step for sizes in comparison.sizes.values() for s in sizes))
    header = ["step"] + [f"{label}: ops / marginal / raw ops / nodes" for label in comparison.sizes]
    rows = []
    for step in steps:
        row = [step]
        for sizes in comparison.sizes.values():
            s = next((x for x in sizes if x.step == step), None)
            row.append("—" if s is None else f"{s.ops} / {s.marginal_ops} / {s.raw_ops} / {s.nodes}")
        rows.append(row)
    return table(header, rows)


def _grid_table(comparison) -> str:
    labels = list(comparison.outcomes)
    keys = list(dict.fromkeys((r["param"], r["mismatch"]) for r in comparison.robustness))
    rows = []
    for param, m in keys:
        row = [param, f"{m:+.0%}"]
        for label in labels:
            r = next(r for r in comparison.robustness if (r["label"], r["param"], r["mismatch"]) == (label, param, m))
            v = r["max_abs_s1_final"]
            row.append(fmt(v) if r["status"] == "ok"
                       else f"{r['status']} at {fmt(r['t_stop'])} s (max |s1| {fmt(r['max_abs_s1'])} before)")
        rows.append(row)
    return table(["param", "true − nominal"] + labels, rows)


def notes(comparison, metrics: dict[str, dict]) -> list[str]:
    """Caveats a reader needs, derived from what was run and measured."""
    out = []
    state = [label for label, o in comparison.outcomes.items() if o.loop.layout.estimator is None]
    if state:
        out.append(f"{', '.join(state)}: the controller uses the full true state; the other variants see only y "
                   "(through the Luenberger observer or the ESO).")
    floors = comparison.floors()
    tiny = [f"{label} ({', '.join(k for k in accuracy.FLOORED if accuracy.below(m.get(k), floors[label][k]))})"
            for label, m in metrics.items() if any(accuracy.below(m.get(k), floors[label][k]) for k in accuracy.FLOORED)]
    source = ("the difference from its cross-check run" if all(o.crosscheck is not None for o in comparison.outcomes.values())
              else "its tolerances (no cross-check ran)")
    out.append(f"Every error is shown against its accuracy floor ({accuracy.FACTOR:g} × what the integrator may "
               f"have got wrong, from {source}): a number below it is written `< floor` and is never ranked; P7 "
               "decided by such numbers is inconclusive" + (f". Below the floor: {'; '.join(tiny)}." if tiny else "."))
    lost = sorted({f"{r['label']} at {r['param']} {r['mismatch']:+.0%}" for r in comparison.robustness
                   if r["status"] != "ok"})
    if lost:
        out.append("runs that did not finish (diverged: a state beyond its sim.divergence_bounds or non-finite; "
                   f"failed: the solver gave up): {', '.join(lost)}; the grid table gives max |s1| before the stop.")
    out.append("P7 judges tracking only (final-window max and RMS of s1); effort (max |u|, ∫u² dt) is listed "
               "with the winner of each metric, not folded into the verdict.")
    return out


def markdown(comparison, figure_names: Iterable[str], overrides: Iterable[str] = (),
             figure_dir: str = "figures") -> str:
    """The comparison report."""
    first = next(iter(comparison.outcomes.values())).cfg
    T, window = first.sim.T, first.metrics.final_window_s
    lines = [f"# flexlab comparison: {first.run.name}", "",
             f"Plant `{first.plant.name}` ({first.plant.source or 'no source given'}), reference "
             f"`{first.reference.kind}`, scenario `{first.scenario.name}`, T = {T:g} s, final window t ∈ [{T - window:g}, {T:g}] s on the "
             f"{first.sim.dt:g}-s grid, integrator {first.sim.integrator} rtol {first.sim.rtol:g}. "
             f"The claims speak about `{comparison.claimed}`.", "", "## Variants", ""]
    lines += [table(["label", "controller", "overrides"],
                    [(label, o.loop.system.controller.describe(), " ".join(f"`{x}`" for x in v.overrides) or "—")
                     for (label, o), v in zip(comparison.outcomes.items(), comparison.settings.variants)])]
    metrics, floors = comparison.variant_metrics(), comparison.floors()
    rows = [[label] + [accuracy.shown(m.get(k), floors[label].get(k), fmt) if k in accuracy.FLOORED else m.get(k)
                       for k, _ in _METRIC_COLUMNS] for label, m in metrics.items()]
    lines += ["", "## Metrics", "", "Tracking error s1 = y − yr with the true y; \"its estimator\": the state "
              "estimate the controller uses (Luenberger x̂, or the ESO's ẑ1, ẑ2; — for state feedback).", "",
              table(["variant"] + [h for _, h in _METRIC_COLUMNS], rows)]
    lines += ["", "## Claims", "", _claims_table(comparison.claims)]
    lines += crosscheck_section(comparison)
    lines += ["", "## Reading the numbers", ""] + [f"- {note}" for note in notes(comparison, metrics)]
    lines += ["", "## P6: size of each step's law", "",
              "CasADi SX graph of each law as a function of (t, closed-loop state), every number folded in: "
              "`ops` = operations of the law alone after common-subexpression elimination, `marginal` = "
              "operations the step adds to the steps before it, `raw ops` = operations of the graph as "
              "built (before elimination), `nodes` = graph nodes after elimination.", "", _sizes_table(comparison)]
    lines += ["", "## P8: robustness to model mismatch", "",
              f"The true parameter is set to nominal · (1 + m); observer and controllers keep the nominal "
              f"model. Entries: final-window max |s1| [rad]; tolerance {comparison.settings.tracking_tolerance:g} rad.",
              "", _grid_table(comparison)]
    lines += ["", "## Figures", ""] + [f"![{n}]({figure_dir}/{n})" for n in figure_names]
    lines += ["", "## Timing", "", table(["stage", "seconds"], comparison.timings.items())]
    lines += ["", configuration_section(first, overrides, title=f"Configuration of variant `{comparison.claimed}` "
                                                               "(the others differ by their overrides above)")]
    return "\n".join(lines)


def write(comparison: Comparison, folder: Path, overrides: Sequence[str] = ()) -> runfiles.ComparisonFolder:
    """Variant run folders, the summary JSON, the figures and the comparison report."""
    out = runfiles.ComparisonFolder(Path(folder))
    for variant in comparison.settings.variants:
        outcome, root = comparison.outcomes[variant.label], out.variant(variant.label).root
        mine = outcome.overrides or [*overrides, *variant.overrides]
        jobstate.begin(root)
        simulate.write(outcome, root, overrides=mine)
        jobstate.record_provenance(root, outcome.cfg, complete=True, status=outcome.metrics["status"],
                                   wall_time_s=sum(outcome.timings.values()), overrides=mine)
    runfiles.write_json(out.summary, summary(comparison))
    drawn = figures(comparison)
    for name, fig in drawn.items():
        runfiles.write_figure(out.figures / name, fig)
    close(drawn)
    runfiles.write_text(out.report, markdown(comparison, list(drawn), overrides))
    return out


__all__ = ["close", "figures", "markdown", "write"]
