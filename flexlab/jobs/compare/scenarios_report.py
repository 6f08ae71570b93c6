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


def winners(sc) -> dict[str, dict[str, str | None]]:
    """Per scenario and metric, the variant with the lowest value among finished runs (None: none finished)."""
    out = {}
    for scenario, comparison in sc.comparisons.items():
        metrics = comparison.variant_metrics()
        out[scenario] = {}
        for key in WINNER_METRICS:
            finite = {label: _value(m, key) for label, m in metrics.items() if math.isfinite(_value(m, key))}
            out[scenario][key] = min(finite, key=finite.get) if finite else None
    return out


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


def _cell(metrics: dict, key: str) -> str:
    if metrics.get("status") != "ok":
        return f"{metrics.get('status')} at {fmt(metrics.get('t_stop'))} s"
    return fmt(metrics.get(key))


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


def _winners_section(sc, won: dict[str, dict[str, str | None]]) -> list[str]:
    """Per scenario: the best variant on each metric, and the verdicts of P7 and P8."""
    first = next(iter(sc.comparisons.values()))
    p7_ids = [c for c in first.claims if c.id.startswith("P7")]
    return ["## Who wins where", "",
            "Lowest value among the runs that finished, per scenario; P7 and P8 as in each scenario's comparison.", "",
            table(["scenario", *(f"best {h}" for h in WINNER_METRICS.values()),
                   *(f"{c.id} ({c.statement.rsplit(' vs ', 1)[-1]})" for c in p7_ids), "P8"],
                  [(s, *(won[s][k] or "none finished" for k in WINNER_METRICS),
                    *(_verdict(c) for c in comp.claims if c.id.startswith("P7")),
                    next(f"**{c.verdict.value}**" for c in comp.claims if c.id == "P8"))
                   for s, comp in sc.comparisons.items()]), ""]


def _metric_section(sc, won: dict[str, dict[str, str | None]], key: str, title: str) -> list[str]:
    """One metric, scenario by variant, the best of each scenario in bold."""
    labels = list(next(iter(sc.comparisons.values())).outcomes)
    rows = []
    for s, comp in sc.comparisons.items():
        metrics = comp.variant_metrics()
        rows.append([s, *(("**" + _cell(metrics[label], key) + "**") if won[s][key] == label
                          else _cell(metrics[label], key) for label in labels)])
    return [f"## {title}", "", "Bold: the best in that scenario.", "", table(["scenario", *labels], rows), ""]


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
