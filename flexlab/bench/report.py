"""The benchmark's numbers as a markdown report (also what ``python -m flexlab.bench`` prints)."""

from __future__ import annotations

from flexlab.bench.run import BATCH_ENGINES, COMPILED_INTEGRATORS, TWOLINK
from flexlab.report.markdown import fmt, table

NATIVE_LABELS = {"dopri5": "dopri5 (Dormand–Prince 5(4))", "adams": "adams (CVODE's Adams, functional iteration)",
                 "bdf": "bdf (CVODE's BDF, Newton)"}


def markdown(r: dict) -> str:
    """The benchmark's report from its results (``benchmark.json``)."""
    m, b, f = r["machine"], r["build"], r["flexlab"]
    fast = f["rtol1e-7"]["median_s"]

    def ms(x: float) -> str:
        return f"{x * 1e3:.2f}"

    def row(name: str, entry: dict) -> tuple:
        return (name, ms(entry["median_s"]), ms(entry["cpu_median_s"]), f"{entry['median_s'] / fast:.2f}",
                fmt(entry.get("max_abs_s1_final")), entry["runs"])

    routes = [
        row("flexlab Simulator.run, paper config (CVODES rtol 1e-9), compiled", f["paper"]),
        row("flexlab Simulator.run, CVODES rtol 1e-7, compiled", f["rtol1e-7"]),
        row("flexlab Simulator.run, paper config, CasADi evaluator (no compiler)", f["paper_uncompiled"]),
        row("flexlab Simulator.run, CVODES rtol 1e-7, CasADi evaluator", f["rtol1e-7_uncompiled"]),
        row(f"flexlab rk4 engine, one run + metrics (fixed step {f['rk4']['step_s'] * 1e3:g} ms, compiled)", f["rk4"]),
        *(row(f"flexlab Simulator.run, {NATIVE_LABELS.get(n, n)}, compiled C, {tol}", f[f"{n}_{key}"])
          for n in COMPILED_INTEGRATORS for key, tol in (("paper", "paper config rtol 1e-9"), ("rtol1e-7", "rtol 1e-7"))),
        *(row(f"flexlab {n} C call alone (states on the grid; no signals, no metrics), rtol 1e-7",
              f[f"{n}_rtol1e-7_integrate_only"]) for n in COMPILED_INTEGRATORS),
        row("scipy solve_ivp LSODA rtol 1e-7, NumPy RHS", r["scipy_lsoda"]),
        row("python-control nlsys + input_output_response (LSODA rtol 1e-7)", r["python_control"]),
    ]
    batch = r["batch"]

    def memory(mc: dict) -> str:
        return (f"{mc['runs']} runs, `{mc['engine']}` engine, in a fresh process: peak resident memory "
                f"{mc['peak_rss_mib']:.0f} MiB in all ({mc['peak_rss_before_mib']:.0f} MiB after imports and build, "
                f"before the first run); Python-heap peak during the runs {mc['python_heap_peak_mib']:.1f} MiB; "
                f"{mc['sims_per_s']:.0f} sims/s (with tracemalloc on, which slows the per-run Python); "
                f"{mc['ok']} of {mc['runs']} ok.")
    lines = [
        "# flexlab benchmark" + ("" if r.get("mode", "full") == "full" else
                                 " — quick (smoke) run, not the reported numbers"),
        "",
        _source_line(r.get("git")),
        "",
        f"Command: `{r['command']}`. Machine: {m['cpu']}, {m['cores_available']} cores available, {m['platform']}; "
        f"Python {m['python']}, CasADi {m['casadi']}, scipy {m['scipy']}, python-control {m['control']}. "
        f"Load average (1 min) {m['load_average_at_start']:.2f} at the start, {m['load_average_at_end']:.2f} at the end "
        "(other work on the machine slows every row alike).",
        "",
        "## One paper simulation (20 s, output every 0.01 s), median wall time after the build",
        "",
        table(["route", "wall ms", "CPU ms", "× flexlab CVODES rtol 1e-7", "max abs s1 over [15, 20]", "runs"], routes),
        "",
        "Agreement of final-window max |s1| with the paper config's run (relative): "
        + ", ".join(f"{k} {v:.1e}" for k, v in r["agreement"].items()) + ".",
        "Work per run at rtol 1e-7: " + "; ".join(
            f"{n} {f[n + '_rtol1e-7_integrate_only']['accepted_steps']} steps "
            f"({f[n + '_rtol1e-7_integrate_only']['rejected_steps']} failed attempts), "
            f"{f[n + '_rtol1e-7_integrate_only']['rhs_evaluations']} right-hand-side evaluations"
            for n in COMPILED_INTEGRATORS) + ".  The C-call rows are what the integrator costs; the Simulator.run rows "
        "add every logged signal on the 2001-point grid (the controller evaluated again there) and the result.",
        "",
        "## Build (once per model)",
        "",
        table(["step", "s"], [
            ("symbolic closed loop", f"{b['symbolic_build_s']:.4f}"),
            (f"simulator, cold compile cache (backend {b['backend']})", f"{b['simulator_cold_cache_s']:.3f}"),
            ("  of which C code generation", f"{b['codegen_s']:.3f}"),
            ("  of which C compiler + load", f"{b['compile_and_load_s']:.3f}"),
            (f"simulator, warm cache (hit: {b['warm_cache_hit']})", f"{b['simulator_warm_cache_s']:.3f}"),
            ("simulator, CasADi evaluator (no compilation)", f"{b['simulator_uncompiled_s']:.3f}"),
            ("bdf/adams C library (right-hand side, Jacobian, driver), cold cache",
             f"{b['bdf_library_cold_s']:.3f}"),
        ]),
        "",
        f"## Batch: {batch['rk4']['sims']} sampled plants ({batch['plants']}), {batch['rk4']['workers']} threads",
        "",
        table(["engine", "sims/s", "wall s", "not ok", "build s"], [
            (e, f"{batch[e]['sims_per_s']:.0f}", f"{batch[e]['wall_s']:.2f}", batch[e]["not_ok"], f"{batch[e]['build_s']:.2f}")
            for e in BATCH_ENGINES]),
        "",
        "Against cvodes (paper tolerance) on max|s1| over [15, 20], worst relative difference: "
        + "; ".join(f"{e} {batch[e + '_vs_cvodes_max_rel_diff_max_abs_s1_final']:.1e}" for e in BATCH_ENGINES[:-1])
        + f" (rk4: fixed step {batch['rk4']['step_s'] * 1e3:g} ms; the others at the paper tolerance).",
        "",
        "## Monte Carlo memory: runs streamed, only a running summary kept",
        "",
        "- " + memory(r["monte_carlo"]),
        *(["- " + memory(r["monte_carlo_cvodes"])] if "monte_carlo_cvodes" in r else []),
        *(f"- The Monte Carlo job itself, `{job['command']}`: {job['rows']} rows streamed to samples.parquet "
          f"({job['ok']} ok, {job['bounded']} bounded) in {job['wall_s']:.1f} s ({job['sims_per_s']:.0f} sims/s "
          f"with start-up); peak resident memory of the job and its worker processes together "
          f"{job['peak_tree_rss_mib']:.0f} MiB (sampled every {job['poll_s']:g} s; shared libraries count once "
          "per process, so this overstates the physical memory)."
          for job in ([r["monte_carlo_job"]] if "monte_carlo_job" in r else [])),
        "",
        *_twolink(r.get("twolink")),
        *_sweeps(r.get("sweeps")),
        *_specs(r.get("specs")),
        *_falsify(r.get("falsify")),
        "## `python -m flexlab +experiment=paper`, end to end in a fresh process",
        "",
        "Wall times: " + ", ".join(f"{t:.2f} s" for t in r["cli"]["wall_s"]) + " (start-up, config, build, simulation, "
        "figures, report; the first run on a machine also compiles the model).",
        "",
        "## Targets",
        "",
        table(["target", "measured", "required", "met"],
              [(t["target"], fmt(float(t["measured"])), t["required"], "yes" if t["met"] else "**no**")
               for t in r["targets"]]),
        "",
    ]
    return "\n".join(lines)


def _specs(sp: dict | None) -> list[str]:
    if sp is None:
        return []
    return ["## Claims as specifications: robustness of P3 + P4 + P5", "",
            f"One paper trajectory ({sp['samples']} samples, {sp['signals']} signal rows read by the three formulas): "
            f"{sp['one_from_result_s'] * 1e6:.0f} µs from its SimResult (gathering the rows included), "
            f"{sp['one_from_arrays_s'] * 1e6:.0f} µs from arrays in the formulas' row order (median of {sp['runs']}). "
            f"A batch of {sp['batch']} such trajectories ({sp['batch_bytes'] / 2**20:.0f} MiB of arrays): "
            f"{sp['batch_s'] * 1e3:.0f} ms, {sp['batch_per_trajectory_s'] * 1e6:.0f} µs per trajectory (reading "
            "arrays from memory; a trajectory evaluated as it is simulated is still in cache).", ""]


def _falsify(fa: dict | None) -> list[str]:
    if fa is None:
        return []
    signals = (f" The search's loop logs the {fa['signals_read']} of the loop's {fa['signals_logged']} signals that P3 "
               f"reads (the rest are states); the engine logging every signal (as the Monte Carlo job runs it) does "
               f"{fa['engine_all_signals_sims_per_s']:.0f} per second (ratio {fa['ratio_to_all_signals']:.2f})."
               if "signals_read" in fa else "")
    load = f" Load average (1 min) {fa['load_average']:.2f} at its end." if "load_average" in fa else ""
    return ["## A falsification search on the batch engine", "",
            f"P3 over the r = 0.2 box of the paper loop, {fa['runs']} uniform points in rounds of {fa['round']} "
            f"({fa['integrator']}, {fa['workers']} threads): {fa['sims_per_s']:.0f} simulations per second with the "
            f"robustness of every round, against {fa['engine_sims_per_s']:.0f} per second for the batch engine alone "
            f"on the same loop and points (timed before and after the search, {fa['engine_before_s']:.1f} s and "
            f"{fa['engine_after_s']:.1f} s; ratio {fa['ratio']:.2f}); {fa['wall_s']:.1f} s in all with the build "
            f"({fa['build_s']:.1f} s). Least robustness {fa['best_rho']:.4g}.{signals}{load} The 10 s target for "
            "10,000 simulations needs the engine alone at 1,000 per second on these starts; the engine's own rate "
            f"above bounds what the search can reach.{_falsify_cost(fa)}", ""]


def _falsify_cost(fa: dict) -> str:
    """Why box starts cost what they cost, and the search at looser tolerances."""
    text = ""
    if "steps" in fa:
        st = fa["steps"]
        text += (f" From the configured start the engine takes {st['configured']} steps; from the first "
                 f"{st['box_starts']} starts of the box, median {st['box_median']:.0f} and 90th percentile "
                 f"{st['box_p90']:.0f}.")
        if "rhs_us" in st:
            text += (f" Those are {st['rhs_configured']} and a median {st['rhs_box_median']:.0f} right-hand-side "
                     f"evaluations (DOPRI5 needs {st['dopri5_rhs_box_median']:.0f} from the same starts at the same "
                     f"tolerances). One evaluation costs about {st['rhs_us']:.3f} µs (RK4's time per evaluation "
                     f"on those starts): of the {fa['workers'] / fa['engine_sims_per_s'] * 1e3:.1f} ms per "
                     f"simulation and core the engine takes, the evaluations are about {st['rhs_floor_ms']:.2f} ms "
                     "and the rest is the integrator's own work per step (predicting, solving, testing the error). "
                     f"Even with none of that, the evaluations alone would take "
                     f"{st['rhs_floor_ms'] / st['budget_ms']:.0%} of the {st['budget_ms']:.1f} ms per simulation and "
                     "core that 10,000 simulations in 10 s on these cores leave: the target needs fewer or cheaper "
                     "evaluations, not a faster search.")
    if "loose" in fa:
        lo = fa["loose"]
        text += (f" The same search at `sim.rtol={lo['rtol']:g} sim.atol={lo['atol']:g}`: {lo['wall_s']:.1f} s "
                 f"({lo['sims_per_s']:.0f} per second); every point's robustness moved by at most "
                 f"{lo['max_abs_rho_change']:.2g} and {lo['sign_changes']} changed sign (with `sim.crosscheck`, a "
                 "second integrator replays each counterexample at tolerances 100 x tighter).")
    return text


def _twolink(t: dict | None) -> list[str]:
    if not t:
        return []
    lsoda = t["eso_twolink_scipy_lsoda"]
    rows = [(f"flexlab Simulator.run, {t[c]['integrator']} rtol 1e-7, {TWOLINK[c]} (`controller={c}`, "
             f"{t[c]['states']} states)", f"{t[c]['median_s'] * 1e3:.2f}", f"{t[c]['cpu_median_s'] * 1e3:.2f}",
             fmt(t[c]["max_abs_s1_final"]), t[c]["runs"]) for c in TWOLINK]
    rows.append(("scipy solve_ivp LSODA rtol 1e-7, NumPy arm (closed-form D, C, g) + ESO",
                 f"{lsoda['median_s'] * 1e3:.1f}", f"{lsoda['cpu_median_s'] * 1e3:.1f}", fmt(lsoda["max_abs_s1_final"]),
                 lsoda["runs"]))
    others = "; ".join(f"{c}: " + ", ".join(f"{route} {s * 1e3:.2f} ms" for route, s in t[c]["routes"].items())
                       for c in TWOLINK)
    return ["## The two-link arm (`+experiment=twolink`), fastest route against scipy", "",
            table(["route", "wall ms", "CPU ms", "max abs s1 over [15, 20] (worst joint)", "runs"], rows), "",
            f"Routes tried (median wall): {others}.", "",
            f"The ESO loop by LSODA on the independent NumPy arm (`flexlab/bench/numpy_arm.py`, tested equal to the "
            f"CasADi loop) agrees with flexlab's on final-window max |s1| to {t['eso_agreement']:.1e} (relative); "
            f"LSODA takes {lsoda['median_s'] / t['eso_twolink']['median_s']:.0f} x as long.", ""]


def _sweeps(sw: dict | None) -> list[str]:
    if not sw:
        return []
    clean = sw["git"].get("dirty") is False
    return ["## Sweeps", "",
            f"- `python -m flexlab -m +experiment=ablate_tau` ({sw['ablate_tau_jobs']} jobs, new folder): "
            f"{sw['ablate_tau_s']:.1f} s; the same command again (every job complete): {sw['ablate_tau_resumed_s']:.1f} s"
            + (" (the sweep report, made from the same inputs, was not made again)" if clean else
               " (uncommitted code: the sweep report is made again on every resume)") + ".",
            f"- A {sw['gain_sweep_values']}-value sweep of `controller.c1` (`+experiment=paper sim.T=2`) with an "
            f"empty compile cache: {sw['gain_sweep_s']:.1f} s, {sw['gain_sweep_libraries']} library compiled "
            f"({', '.join(sw['gain_sweep_library_names']) or 'none'}): gains are runtime parameters.", ""]


def _source_line(git: dict | None) -> str:
    """Which code was measured: the commit, and whether it had uncommitted changes."""
    if not git or not git.get("commit"):
        return "Code: not in a git checkout (commit unknown)."
    changes = "with uncommitted changes" if git.get("dirty") is not False else "no uncommitted changes"
    return f"Code: commit `{git['commit'][:12]}` ({changes})."
