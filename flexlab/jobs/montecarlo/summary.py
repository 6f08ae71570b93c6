"""What a Monte Carlo job reports: the fraction of runs that stay bounded, per radius, and P3's verdict.

Read back from the streamed ``samples.parquet`` (one row per simulation), so
the summary is the same whether it is made right after the run or later.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from flexlab.claims.semiglobal import judge_semiglobal, wilson_interval
from flexlab.config.schema import FlexlabConfig
from flexlab.report.markdown import fmt, table as md_table
from flexlab.report.run_report import config_yaml, configuration_section
from flexlab.runs import runfiles

FIGURE = "fraction_bounded.png"


def bounded_means(cfg: FlexlabConfig) -> str:
    """One line saying what 'bounded' meant in this job."""
    parts = ", ".join(f"{group} <= {bound:g}" for group, bound in cfg.claims.signal_bounds.items())
    within = (f"|X| <= {cfg.sim.divergence_bound:g}" if cfg.sim.divergence_bound is not None else
              "its group's bound in `sim.divergence_bounds`, "
              + ", ".join(f"{group} <= {bound:g}" for group, bound in cfg.sim.divergence_bounds.items()))
    return (f"status `ok` (solver finished, every closed-loop state within {within}) "
            f"and every signal within its group's bound, {parts} (`claims.signal_bounds`, "
            "the same check as a single run's P3)")


# Row columns measured per group when the table has no per-signal columns (worst_*): group -> column.
GROUP_SUPS = {"states": "sup_x", "estimates": "sup_xhat", "input": "sup_u"}


def exceeded(row: pd.Series, bounds: dict[str, float]) -> str:
    """Which bound an unbounded run left: 'group: sup|signal| = value > bound', from the row alone.

    Rows record the signal furthest beyond its bound (``worst_*``, :func:`flexlab.claims.run_claims.worst_signal`);
    a table without those columns gives the group from its sup-norm columns.  A run that stopped
    (diverged, failed) with every signal within its bound says so.
    """
    if isinstance(row.get("worst_signal"), str) and row["worst_signal"]:
        sup, bound = float(row["worst_sup"]), float(row["worst_bound"])
        text = f"{row['worst_group']}: sup|{row['worst_signal']}| = {sup:.4g}"
        return f"{text} > {bound:g}" if sup > bound else f"none before the stop (closest: {text} of {bound:g})"
    ratios = {g: float(row[c]) / bounds[g] for g, c in GROUP_SUPS.items()
              if g in bounds and c in row and np.isfinite(row[c])}
    beyond = {g: r for g, r in ratios.items() if r > 1}
    if beyond:
        group = max(beyond, key=beyond.get)
        return f"{group}: sup = {float(row[GROUP_SUPS[group]]):.4g} > {bounds[group]:g}"
    return f"none of {', '.join(ratios) or 'the recorded groups'} (a controller state's group, or the stop)"


def per_radius(samples: pd.DataFrame) -> pd.DataFrame:
    """radius, runs, bounded, fraction, its 95% Wilson interval, status counts, worst sup-norms."""
    rows = []
    for radius, group in samples.groupby(samples["radius"].fillna(-1.0), sort=True):
        n, b = len(group), int(group["bounded"].sum())
        low, high = wilson_interval(b, n)
        rows.append({"radius": np.nan if radius < 0 else float(radius), "runs": n, "bounded": b,
                     "fraction": b / n, "ci95_low": low, "ci95_high": high,
                     "diverged": int((group["status"] == "diverged").sum()),
                     "failed": int((group["status"] == "failed").sum()),
                     "max_sup_x_bounded": float(group.loc[group["bounded"], "sup_x"].max()) if b else np.nan,
                     "max_sup_u_bounded": float(group.loc[group["bounded"], "sup_u"].max()) if b else np.nan})
    return pd.DataFrame(rows)


def _pyplot():
    """matplotlib's pyplot on the Agg backend, imported only by a job that draws (one with radii)."""
    import matplotlib  # slow to import: not in the workers, which import this module

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # (as above)

    return plt


def fraction_figure(table: pd.DataFrame):
    """The fraction of bounded runs against the radius, with its 95% intervals."""
    from flexlab.report.figures import plain_log_ticks  # matplotlib: not in the workers, which import this module

    fig, ax = _pyplot().subplots(figsize=(6.5, 3.6))
    # Error bar lengths; clipped at 0 so an interval end an ulp inside the fraction cannot break the plot.
    err = np.clip(np.vstack([table["fraction"] - table["ci95_low"], table["ci95_high"] - table["fraction"]]), 0, None)
    ax.errorbar(table["radius"], table["fraction"], yerr=err, fmt="o-", capsize=4, label="fraction bounded (95% CI)")
    ax.set(xlabel="box radius r: |x(0) − x0|∞ ≤ r, in each plant state's unit (rad, rad/s)",
           ylabel="fraction of runs bounded", ylim=(-0.05, 1.05),
           title="P3: runs that stay bounded, by initial-condition radius")
    if (table["radius"] > 0).all() and table["radius"].max() / table["radius"].min() >= 10:
        ax.set_xscale("log")
        plain_log_ticks(ax.xaxis)
        radii = sorted(float(r) for r in table["radius"])  # every tested radius labelled, not only the decades
        ax.set_xticks(radii, [f"{r:g}" for r in radii])
        ax.set_xticks([], minor=True)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def write(cfg: FlexlabConfig, run: runfiles.RunFolder, n_rows: int, elapsed_s: float,
          overrides: Sequence[str] = ()) -> str:
    """Write summary, figure, claim, metrics and report of a finished Monte Carlo job; return one line."""
    samples = pd.read_parquet(run.samples)
    table = per_radius(samples)
    runfiles.write_csv(run.radius_summary, table)
    boxed = bool(cfg.montecarlo.radii)
    claims = [judge_semiglobal(table, bounded_means(cfg))] if boxed else []
    runfiles.write_json(run.claims, [c.to_dict() for c in claims])
    bounded = int(samples["bounded"].sum())
    metrics = {"status": "ok", "message": "", "runs": n_rows, "bounded": bounded,
               "fraction_bounded": bounded / n_rows,
               "diverged": int((samples["status"] == "diverged").sum()),
               "failed": int((samples["status"] == "failed").sum()),
               **({f"fraction_bounded_r{r:g}": f for r, f in zip(table["radius"], table["fraction"])} if boxed else {}),
               "max_abs_s1_final_worst_bounded": float(samples.loc[samples["bounded"], "max_abs_s1_final"].max())
               if bounded else None}
    runfiles.write_json(run.metrics, metrics)
    runfiles.write_text(run.config, config_yaml(cfg))
    figures = []
    if boxed:
        fig = fraction_figure(table)
        runfiles.write_figure(run.figures / FIGURE, fig)
        _pyplot().close(fig)
        figures.append(FIGURE)
    runfiles.write_text(run.report, report(cfg, samples, table, claims, metrics, figures, elapsed_s, overrides))
    verdicts = ", ".join(f"{c.id} {c.verdict.value}" for c in claims)
    return f"{n_rows} runs, {bounded} bounded ({bounded / n_rows:.1%})" + (f"; {verdicts}" if verdicts else "")


def report(cfg, samples, table, claims, metrics, figures, elapsed_s, overrides) -> str:
    """The Monte Carlo report: what was drawn, the per-radius table, the claim, the figures, timing and configuration."""
    mc = cfg.montecarlo
    lines = [f"# flexlab Monte Carlo: {cfg.run.name}", ""]
    drawn = []
    if mc.radii:
        where = "x(0) and x̂(0)" if mc.box == "plant_and_observer" else "x(0) (x̂(0) at observer.xhat0)"
        drawn.append(f"{where} uniform in boxes of radius r around the configured start, {mc.samples} per radius")
    if mc.params:
        drawn.append("true " + ", ".join(f"{k} ~ U[{lo:g}, {hi:g}]" for k, (lo, hi) in sorted(mc.params.items()))
                     + " (observer and controller keep the nominal model)")
    lines += [f"{metrics['runs']} simulations of `{cfg.controller.name}` over T = {cfg.sim.T:g} s, seed "
              f"{mc.seed}: " + "; ".join(drawn or ["the configured plant and start"]) + ".",
              "", f"Bounded = {bounded_means(cfg)}.",
              "", f"{metrics['bounded']} of {metrics['runs']} runs bounded ({metrics['fraction_bounded']:.1%}); "
              f"{metrics['diverged']} diverged, {metrics['failed']} solver failures. Wall time {elapsed_s:.1f} s."]
    cols = ["radius", "runs", "bounded", "fraction", "ci95_low", "ci95_high", "diverged", "failed",
            "max_sup_x_bounded", "max_sup_u_bounded"]
    lines += ["", "## Per radius" if mc.radii else "## Summary", "",
              md_table(cols, table[cols].itertuples(index=False)),
              "", "`max_sup_*_bounded`: the largest sup-norm of the plant state / input among the bounded runs.",
              f"Every run is a row of `{runfiles.SAMPLES}`; this table is `{runfiles.RADIUS_SUMMARY}`."]
    if figures:
        lines += [""] + [f"![{n}]({runfiles.FIGURES}/{n})" for n in figures]
    for c in claims:
        lines += ["", f"## Claim {c.id}: **{c.verdict.value}**", "", f"> {c.statement}", "",
                  f"Check: {c.check}.", "", f"Measured: {c.detail}.", "",
                  "Fraction bounded by radius: " + ", ".join(f"r = {r:g}: {fmt(f)}" for r, f in c.value.items())]
    unbounded = samples[~samples["bounded"]].sort_values("sample").head(10)
    if len(unbounded):
        show = ["sample", "radius", *sorted(mc.params), "status", "t_stop"]
        rows = [(*row[show], exceeded(row, cfg.claims.signal_bounds)) for _, row in unbounded.iterrows()]
        lines += ["", "## First unbounded runs", "",
                  "`bound exceeded`: the signal furthest beyond its group's bound (`claims.signal_bounds`), "
                  "its sup-norm over the run and the bound.", "",
                  md_table([*show, "bound exceeded"], rows)]
    lines += ["", configuration_section(cfg, overrides)]
    return "\n".join(lines)
