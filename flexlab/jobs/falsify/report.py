"""What a falsification job writes: every search, the ARCH-style table, the convergence figure, the replays.

``searches.csv``: one row per search (spec, radius, method, repetition: simulations run, simulations to
the first falsification, least robustness and where).  ``falsification.csv``: per (spec, radius, method)
over the repetitions, the falsification rate, the mean and median simulations to falsify (over the
falsified repetitions) and the least robustness.  ``figures/robustness.png``: the least robustness found
against simulations run, per method.  ``report.md`` says all of it, with each replay's command.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.falsify.replay import Replay
from flexlab.jobs.falsify.search import Result
from flexlab.report.markdown import table as md_table
from flexlab.report.run_report import config_yaml, configuration_section
from flexlab.runs import runfiles

FIGURE = "robustness.png"
SEARCHES, TABLE = runfiles.SEARCHES, runfiles.FALSIFICATION


def search_rows(result: Result) -> pd.DataFrame:
    """One row per search: what it searched, its simulations, when it falsified, its least robustness and where."""
    rows = []
    for s in result.searches:
        rows.append({"loop": s.loop, "spec": s.spec, "radius": np.nan if s.radius is None else s.radius,
                     "method": s.method, "repetition": s.repetition, "simulations": s.simulations,
                     "to_falsify": np.nan if s.to_falsify is None else s.to_falsify, "best_rho": s.best_rho,
                     **{f"at_{d}": float(v) for d, v in zip(s.dims, s.points[s.best])}, "wall_s": s.wall_s})
    return pd.DataFrame(rows)


def arch_table(searches: pd.DataFrame) -> pd.DataFrame:
    """Per (loop, spec, radius, method): repetitions, falsification rate, mean and median simulations to
    falsify, least ρ."""
    rows = []
    keys = ["loop", "spec", searches["radius"].fillna(-1.0), "method"]
    for (loop, spec, radius, method), g in searches.groupby(keys, sort=False):
        hit = g["to_falsify"].dropna()
        rows.append({"loop": loop, "spec": spec, "radius": np.nan if radius < 0 else radius, "method": method,
                     "repetitions": len(g), "falsification_rate": len(hit) / len(g),
                     "mean_sims_to_falsify": float(hit.mean()) if len(hit) else np.nan,
                     "median_sims_to_falsify": float(hit.median()) if len(hit) else np.nan,
                     "best_rho": float(g["best_rho"].min()), "simulations": int(g["simulations"].sum())})
    return pd.DataFrame(rows)


def first_falsified(table: pd.DataFrame) -> pd.DataFrame:
    """Per (spec, radius), each loop's best method (the highest falsification rate, then the fewest mean
    simulations to falsify) and the loop whose claim its best method falsified first: the highest rate,
    then the fewest simulations (every loop tied with it; "none" when no loop's was falsified)."""
    rows = []
    keys = ["spec", table["radius"].fillna(-1.0)]
    for (spec, radius), g in table.groupby(keys, sort=False):
        best = g.assign(_miss=g["mean_sims_to_falsify"].fillna(np.inf)).sort_values(
            ["falsification_rate", "_miss"], ascending=[False, True], kind="stable").drop_duplicates("loop")
        row = {"spec": spec, "radius": np.nan if radius < 0 else radius}
        for loop in dict.fromkeys(g["loop"]):
            b = best[best["loop"] == loop].iloc[0]
            row[loop] = (f"{b['falsification_rate']:.2g} in {_num(b['mean_sims_to_falsify'])} ({b['method']})"
                         if b["falsification_rate"] > 0 else
                         f"not falsified, least ρ {float(g.loc[g['loop'] == loop, 'best_rho'].min()):.4g}")
        top = best.iloc[0]
        tied = best[(best["falsification_rate"] == top["falsification_rate"]) & (best["_miss"] == top["_miss"])]
        row["falsified first"] = ", ".join(tied["loop"]) if top["falsification_rate"] > 0 else "none"
        rows.append(row)
    return pd.DataFrame(rows)


def figure(result: Result):
    """Least robustness so far against simulations, per method (median over repetitions; thin: each one)."""
    import matplotlib  # only a falsification job's report draws

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # (as above)

    panels = list(dict.fromkeys((s.spec, s.radius) for s in result.searches))
    loops = result.loops
    methods = list(dict.fromkeys(s.method for s in result.searches))
    fig, axes = plt.subplots(len(loops), len(panels), figsize=(4.2 * len(panels), 3.4 * len(loops)), squeeze=False)
    for row, loop in zip(axes, loops):
        for ax, (spec, radius) in zip(row, panels):
            for k, method in enumerate(methods):
                runs = [s.best_so_far() for s in result.searches
                        if (s.loop, s.spec, s.radius, s.method) == (loop, spec, radius, method)]
                colour = f"C{k}"
                for r in runs:
                    ax.step(np.arange(1, len(r) + 1), np.maximum(r, -1e6), where="post", color=colour, alpha=0.25,
                            lw=0.7)
                n = max(len(r) for r in runs)
                padded = np.array([np.pad(r, (0, n - len(r)), mode="edge") for r in runs])
                ax.step(np.arange(1, n + 1), np.maximum(np.median(padded, axis=0), -1e6), where="post", color=colour,
                        lw=1.6, label=method)
            ax.axhline(0, color="k", lw=0.8)
            ax.set_yscale("symlog", linthresh=1e-2)
            title = spec if len(spec) <= 24 else spec[:21] + "..."
            ax.set(xlabel="simulations", ylabel="least robustness so far",
                   title=(f"{loop}: " if len(loops) > 1 else "") + title
                   + ("" if radius is None else f", r = {radius:g}"))
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig, plt


def _first_section(table: pd.DataFrame) -> list[str]:
    first = first_falsified(table)
    cols = list(first.columns)
    return ["", "## Which scheme's claim is falsified first", "",
            "The same searches (box, methods, budget, seeds) on every loop. Per spec and radius, each loop's best "
            "method: its falsification rate in its mean simulations to falsify, or the least robustness any method "
            "reached when none falsified; `falsified first`: the loop with the highest rate, then the fewest "
            "simulations (several: a tie).", "",
            md_table(cols, [tuple(_num(v) if isinstance(v, float) else v for v in r)
                            for r in first.itertuples(index=False)])]


def _num(x) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def write(cfg: FlexlabConfig, result: Result, replays: list[Replay], run: runfiles.RunFolder,
          overrides: Sequence[str] = ()) -> None:
    """Write the tables, the figure, metrics (with every replay), config and report into ``run``."""
    searches = search_rows(result)
    table = arch_table(searches)
    runfiles.write_csv(run.root / SEARCHES, searches)
    runfiles.write_csv(run.root / TABLE, table)
    fig, plt = figure(result)
    runfiles.write_figure(run.figures / FIGURE, fig)
    plt.close(fig)
    metrics = {"status": "ok", "message": "", "searches": len(result.searches), "simulations": result.simulations,
               "simulations_per_s": result.simulations / result.wall_s if result.wall_s else None,
               "falsified_searches": int(searches["to_falsify"].notna().sum()),
               "best_rho": {spec: float(g["best_rho"].min()) for spec, g in searches.groupby("spec", sort=False)},
               "rho_at_start": result.at_start,
               "replays": [{"folder": r.folder, "command": r.command, "rho_search": r.search.best_rho, "rho": r.rho,
                            "crosscheck": r.crosscheck, "rho_crosscheck": r.rho_crosscheck, "fragile": r.fragile}
                           for r in replays]}
    runfiles.write_json(run.metrics, metrics)
    runfiles.write_json(run.claims, [])
    runfiles.write_text(run.config, config_yaml(cfg))
    runfiles.write_text(run.report, report(cfg, result, searches, table, replays, overrides))


def report(cfg, result: Result, searches: pd.DataFrame, table: pd.DataFrame, replays: list[Replay],
           overrides) -> str:
    """The falsification report: specs, box, the per-method table, the figure, the replays, timing, config."""
    f = cfg.falsify
    dims = result.searches[0].dims if result.searches else []
    lines = [f"# flexlab falsification: {cfg.run.name}", "",
             f"`{cfg.controller.name}` on `{cfg.plant.name}`, scenario `{cfg.scenario.name}`, T = {cfg.sim.T:g} s "
             f"on the {cfg.sim.dt:g}-s grid, simulated by `{result.engine}` (rtol {cfg.sim.rtol:g})."
             + ("" if not f.loops else " The same searches on the loops " + ", ".join(
                 f"`{label}` ({' '.join(f'`{o}`' for o in extra)})" for label, extra in f.loops.items())
                + " (section *Which scheme's claim is falsified first*)."),
             "", "Each search minimises a spec's robustness over the box below with at most "
             f"{f.budget} simulations ({f.batch} a round), {f.repetitions} repetitions per method "
             f"(repetition i seeded [{f.seed}, i]), stopping "
             f"{'at the first round with robustness < 0' if f.stop == 'first' else 'at the budget'}. "
             + (f"The last {f.refine} simulations of each budget refine locally: CMA-ES from the least robust "
                f"point the method found, step {f.refine_sigma:g} of each side of the box. " if f.refine else "") +
             "A repetition is falsified when a simulation's robustness is < 0 (robustness on the output grid: "
             "a peak between two samples is not seen, so a grid value is optimistic by at most the signal's "
             "change over one step).",
             "", "## Specs", "", "`at the configured start`: the spec's robustness on the run from the configured "
             "state and parameters (the centre of the radii's boxes); < 0 there, every search is falsified at once.", "",
             md_table(["spec", "formula", "at the configured start"],
                      [(k, f"`{v}`", _num(result.at_start.get(k))) for k, v in result.formulas.items()]),
             "", "## Search box", ""]
    box = []
    if f.radii:
        where = "x(0) and x̂(0)" if f.box == "plant_and_observer" else "x(0)"
        box.append(f"{where} within |· − start|∞ ≤ r of the configured start, r in {list(f.radii)}")
    for key, what in (("scale", "true plant parameter = nominal × scale"), ("disturbance", "disturbance"),
                      ("reference", "reference")):
        for name, (lo, hi) in sorted(getattr(f, key).items()):
            box.append(f"{key}.{name} in [{lo:g}, {hi:g}] ({what})")
    if f.noise_seed:
        box.append(f"noise.seed in {f.noise_seed[0]} .. {f.noise_seed[1]} (the measurement noise's seed)")
    lines += [f"- {b}" for b in box] + ["", f"Dimensions: {', '.join(dims)}."]
    several = len(result.loops) > 1
    cols = [*(["loop"] if several else []), "spec", "radius", "method", "repetitions", "falsification_rate",
            "mean_sims_to_falsify", "median_sims_to_falsify", "best_rho", "simulations"]
    lines += ["", "## Falsification per method", "",
              "Falsification rate: falsified repetitions / repetitions; simulations to falsify: up to and including "
              "the first with robustness < 0, over the falsified repetitions (— when none was); best_rho: the least "
              "robustness over every repetition. Uniform random search is the Monte Carlo job's sampler on the same "
              "box and budget.", "",
              md_table(cols, table[cols].itertuples(index=False)),
              "", f"Every search is a row of `{SEARCHES}` (with its least-robust point); this table is `{TABLE}`.",
              *(_first_section(table) if several else []),
              "", f"![robustness]({runfiles.FIGURES}/{FIGURE})"]
    if replays:
        lines += ["", "## Counterexamples replayed", "",
                  "Per spec and radius, the least-robust point found, rerun as a single run (its folder has its "
                  "report) by the command below; `rho` is the replay's robustness, `rho_search` the search's."
                  + (f" `{replays[0].crosscheck}` replays each at tolerances 100 x tighter: *fragile* when the sign "
                     "changes." if replays[0].crosscheck else ""), ""]
        rows = [(*([r.search.loop] if several else []),
                 r.search.spec if len(r.search.spec) <= 24 else r.search.spec[:21] + "...",
                 _num(r.search.radius), r.search.method, _num(r.search.best_rho), _num(r.rho),
                 _num(r.rho_crosscheck), {None: "—", True: "**fragile**", False: "no"}[r.fragile],
                 f"[{r.folder}]({r.folder}/report.md)") for r in replays]
        lines += [md_table([*(["loop"] if several else []), "spec", "radius", "method", "rho_search", "rho",
                            "rho_crosscheck", "fragile", "folder"], rows)]
        for r in replays:
            lines += ["", f"`{r.folder}`:", "", "```", r.command, "```"]
    lines += ["", f"{result.simulations} simulations in {result.wall_s:.1f} s "
              f"({result.simulations / result.wall_s:.0f} per second), the batch engine built in {result.build_s:.1f} s.",
              "", configuration_section(cfg, overrides)]
    return "\n".join(lines)
