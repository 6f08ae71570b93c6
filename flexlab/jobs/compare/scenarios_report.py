"""A comparison across scenarios (``comparison.scenarios``) written out: each scenario's comparison folder,
the summary, the figure and the report of who wins where."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexlab.claims import floor as accuracy  # noqa: E402
from flexlab.jobs.compare import report  # noqa: E402
from flexlab.jobs.compare.comparison import summary  # noqa: E402
from flexlab.jobs.compare.scenarios import ScenarioComparison  # noqa: E402
from flexlab.report.markdown import fmt, table  # noqa: E402
from flexlab.report.run_report import configuration_section  # noqa: E402
from flexlab.runs import runfiles  # noqa: E402

WINNER_METRICS = {"max_abs_s1_final": "final max |s1|", "rms_s1_final": "final RMS s1", "max_abs_u": "max |u|"}


def _value(metrics: dict, key: str) -> float:
    v = metrics.get(key)
    return math.nan if v is None or metrics.get("status") != "ok" else float(v)


def at_equal_effort(sc, comparison) -> dict[str, bool]:
    """Per variant: may it be ranked against the others?  With ``comparison.budget``, only a variant tuned to
    that budget (its gains from ``comparison.tuned_gains``) or whose max |u| stays within it; without, all."""
    budget = sc.settings.budget
    out = {}
    for label, m in comparison.variant_metrics().items():
        effort = _value(m, "max_abs_u")
        out[label] = budget is None or label in sc.gains or (math.isfinite(effort) and effort <= budget)
    return out


def winners(sc) -> dict[str, dict[str, list[str]]]:
    """Per scenario and metric, the best variants among finished runs at equal effort: one name, or several
    when the best is below its accuracy floor and ties with them (empty: none finished)."""
    out = {}
    for scenario, comparison in sc.comparisons.items():
        metrics, floors, equal = comparison.variant_metrics(), comparison.floors(), at_equal_effort(sc, comparison)
        out[scenario] = {}
        for key in WINNER_METRICS:
            finite = {label: _value(m, key) for label, m in metrics.items()
                      if equal[label] and math.isfinite(_value(m, key))}
            if not finite:
                out[scenario][key] = []
                continue
            floor = {label: floors[label].get(key) for label in finite}
            best = min(finite, key=finite.get)
            out[scenario][key] = [best] + [label for label in finite if label != best and
                                           accuracy.compare(finite[label], finite[best], floor[label],
                                                            floor[best]) == "tie"]
    return out


def _effort_mark(sc, comparison, label: str) -> str:
    """`` (41× budget)`` for a variant outside the budget (not tuned to it, max |u| beyond it)."""
    if sc.settings.budget is None or at_equal_effort(sc, comparison)[label]:
        return ""
    effort = _value(comparison.variant_metrics()[label], "max_abs_u")
    return f" ({effort / sc.settings.budget:.3g}× budget)" if math.isfinite(effort) else " (outside the budget)"


def describe(cfg) -> str:
    """The scenario's own settings in one line (``rate_hz=200, counts_per_rev=4096, delay=False``)."""
    tree = dataclasses.asdict(cfg.scenario)
    tree.pop("name", None)

    def flat(node, prefix=""):
        for k, v in node.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}={v}"

    return ", ".join(flat(tree)) or "—"


def figure(sc):
    """Final-window max |s1| per scenario (groups) and variant (bars), log scale; × where a run did not finish."""
    scenarios = list(sc.comparisons)
    labels = list(next(iter(sc.comparisons.values())).outcomes)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.3 * len(scenarios) + 3), 4.4))
    width = 0.8 / len(labels)
    for k, label in enumerate(labels):
        values = [_value(sc.comparisons[s].variant_metrics()[label], "max_abs_s1_final") for s in scenarios]
        x = np.arange(len(scenarios)) + (k - (len(labels) - 1) / 2) * width
        ax.bar(x, [v if math.isfinite(v) else np.nan for v in values], width, label=label)
        lost = [i for i, v in enumerate(values) if not math.isfinite(v)]
        if lost:
            ax.plot(x[lost], np.ones(len(lost)), "x", color="k", ms=8)
    ax.axhline(sc.settings.tracking_tolerance, color="k", ls="--", lw=1,
               label=f"tolerance {sc.settings.tracking_tolerance:g} rad")
    ax.set(yscale="log", ylabel="final-window max |s1| [rad]\n(× at 1: did not finish)",
           xticks=np.arange(len(scenarios)), title="Tracking in each scenario")
    ax.set_xticklabels(scenarios, rotation=20)
    ax.grid(alpha=0.3, which="both", axis="y")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.tight_layout()
    return fig


def close(fig) -> None:
    """Free the figure once written (matplotlib keeps every open figure)."""
    plt.close(fig)


def _cell(metrics: dict, key: str, floor: float | None = None) -> str:
    if metrics.get("status") != "ok":
        return f"{metrics.get('status')} at {fmt(metrics.get('t_stop'))} s"
    return accuracy.shown(metrics.get(key), floor, fmt)


def _verdict(c) -> str:
    """A P7 verdict, marked when the cross-check runs judge it otherwise."""
    return f"**{c.verdict.value}**" + (" (fragile)" if c.fragile else " (unconfirmed)" if c.unconfirmed else "")


def crosscheck_section(sc) -> list[str]:
    """Per scenario: the variants' claims and P7 that a second integrator judges otherwise (sim.crosscheck)."""
    rows = []
    for name, comp in sc.comparisons.items():
        checks = {label: o.crosscheck for label, o in comp.outcomes.items() if o.crosscheck is not None}
        if not checks:
            continue

        def listed(attr: str) -> str:
            found = [f"{label}: {', '.join(getattr(c, attr))}" for label, c in checks.items() if getattr(c, attr)]
            found += [c.id for c in comp.claims if getattr(c, attr)]  # P7 (the comparison's own claims)
            return "; ".join(found) or "none"

        rows.append((name, f"{len(checks)} of {len(comp.outcomes)}", listed("fragile"), listed("unconfirmed")))
    if not rows:
        return []
    return ["## Cross-check", "",
            "Each variant repeated by a second integrator at 100 x tighter tolerances (`sim.crosscheck`), its claims "
            "and P7 judged again; the robustness grids are not repeated.", "",
            table(["scenario", "variants cross-checked", "fragile verdicts", "unconfirmed verdicts"], rows), ""]


METRIC_SECTIONS = (("max_abs_s1_final", "Final-window max |s1| [rad]"), ("rms_s1_final", "Final-window RMS s1 [rad]"),
                   ("max_abs_u", "max |u| over the run [N m]"))


def _opening(sc) -> list[str]:
    """Title, what every scenario shares, and each scenario's own settings."""
    first = next(iter(sc.comparisons.values()))
    cfg = next(iter(first.outcomes.values())).cfg
    options = ", ".join(f"{v.label} `{' '.join(v.overrides)}`" for v in sc.settings.variants)
    gains = (f"tuned gains from `{sc.settings.tuned_gains}` for {', '.join(sc.gains) or 'no variant'}; the others at "
             "their options' gains" if sc.settings.tuned_gains else "every variant at its option's gains")
    gains = f"{gains} (variants: {options})"
    return [f"# flexlab comparison across scenarios: {cfg.run.name}", "",
            f"Plant `{cfg.plant.name}`, reference `{cfg.reference.kind}`, T = {cfg.sim.T:g} s, final window "
            f"{cfg.metrics.final_window_s:g} s, sim.integrator {cfg.sim.integrator} rtol {cfg.sim.rtol:g}; {gains}. "
            f"The claims speak about `{first.claimed}`. Each scenario is a complete comparison (metrics, P6–P8) in "
            "`scenarios/<name>/report.md` of the job folder.", "", "## Scenarios", "",
            table(["scenario", "settings"], [(s, describe(next(iter(c.outcomes.values())).cfg))
                                              for s, c in sc.comparisons.items()]), ""]


def _gains_section(sc) -> list[str]:
    """The tuned gains each variant ran with (nothing when every variant ran at its option's gains)."""
    if not sc.gains:
        return []
    return ["## Tuned gains", "", table(["variant", "gains"], [(label, ", ".join(
        f"`{k}` = {v:.6g}" for k, v in g.items())) for label, g in sc.gains.items()]), ""]


def _names(best: list[str]) -> str:
    if not best:
        return "none finished"
    return best[0] if len(best) == 1 else f"tie below the floor: {', '.join(best)}"


def _winners_section(sc, won: dict[str, dict[str, list[str]]]) -> list[str]:
    """Per scenario: the best variant on each metric at equal effort, and the verdicts of P7 and P8."""
    first = next(iter(sc.comparisons.values()))
    p7_ids = [c for c in first.claims if c.id.startswith("P7")]
    budget = sc.settings.budget
    among = ("among the variants at equal effort: tuned to the budget max |u| ≤ "
             f"{budget:g} (`comparison.budget`) or measured within it; a variant outside it is not ranked"
             if budget is not None else "every variant ranked (no `comparison.budget` given: efforts may differ)")
    return ["## Who wins where", "",
            f"Lowest value among the runs that finished, {among}; a value below its accuracy floor ties with every "
            "value it cannot be told from. P7 and P8 as in each scenario's comparison.", "",
            table(["scenario", *(f"best {h}" for h in WINNER_METRICS.values()),
                   *(f"{c.id} ({c.statement.rsplit(' vs ', 1)[-1]})" for c in p7_ids), "P8"],
                  [(s, *(_names(won[s][k]) for k in WINNER_METRICS),
                    *(_verdict(c) for c in comp.claims if c.id.startswith("P7")),
                    next(f"**{c.verdict.value}**" for c in comp.claims if c.id == "P8"))
                   for s, comp in sc.comparisons.items()]), ""]


def _metric_section(sc, won: dict[str, dict[str, list[str]]], key: str, title: str) -> list[str]:
    """One metric, scenario by variant, the best of each scenario at equal effort in bold, the others marked
    with their effort relative to the budget."""
    labels = list(next(iter(sc.comparisons.values())).outcomes)
    rows = []
    for s, comp in sc.comparisons.items():
        metrics, floors = comp.variant_metrics(), comp.floors()
        cells = []
        for label in labels:
            cell = _cell(metrics[label], key, floors[label].get(key))
            cells.append((f"**{cell}**" if label in won[s][key] else cell) + _effort_mark(sc, comp, label))
        rows.append([s, *cells])
    note = ("Bold: the best in that scenario at equal effort; (N× budget): a variant outside the budget, not ranked."
            if sc.settings.budget is not None else "Bold: the best in that scenario.")
    return [f"## {title}", "", note, "", table(["scenario", *labels], rows), ""]


def markdown(sc, overrides: Iterable[str] = ()) -> str:
    """The report across scenarios: the scenarios, tuned gains, who wins where, each metric per scenario, timing."""
    first = next(iter(sc.comparisons.values()))
    cfg = next(iter(first.outcomes.values())).cfg
    won = winners(sc)
    lines = [*_opening(sc), *_gains_section(sc), *_winners_section(sc, won)]
    for key, title in METRIC_SECTIONS:
        lines += _metric_section(sc, won, key, title)
    lines += crosscheck_section(sc)
    lines += ["## Figure", "", "![scenarios](figures/scenarios.png)", "",
              "## Timing", "", table(["stage", "seconds"], sc.timings.items()), "",
              configuration_section(cfg, overrides, title=f"Configuration of variant `{first.claimed}` in scenario "
                                                          f"`{next(iter(sc.comparisons))}`")]
    return "\n".join(lines)


def write(sc: ScenarioComparison, folder: Path, overrides: Sequence[str] = ()) -> Path:
    """One comparison folder per scenario (``scenarios/<name>/``), the summary JSON, the figure, report.md."""
    folder = Path(folder)
    for scenario, comparison in sc.comparisons.items():
        report.write(comparison, folder / "scenarios" / scenario, overrides)
    runfiles.write_json(folder / runfiles.COMPARISON, {
        "scenarios": {s: summary(c) for s, c in sc.comparisons.items()}, "tuned_gains": sc.gains,
        "winners": winners(sc), "timings_s": sc.timings})
    drawn = figure(sc)
    runfiles.write_figure(folder / "figures" / "scenarios.png", drawn)
    close(drawn)
    return runfiles.write_text(folder / runfiles.REPORT, markdown(sc, overrides))


__all__ = ["close", "describe", "figure", "markdown", "winners", "write"]
