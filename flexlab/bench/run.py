"""The measurements of ``python -m flexlab.bench``: one process, one machine, every route.

Each function measures one thing and returns plain numbers; :func:`benchmark`
runs them all (a progress call as each section completes) and :func:`targets`
compares them with the issue's targets.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np
import pandas as pd

from flexlab.bench.numpy_arm import NumpyArmESO
from flexlab.bench.numpy_loop import NumpyLoop
from flexlab.claims.run_claims import claim_specs, signal_names
from flexlab.config import compose, to_typed
from flexlab.config.schema import FlexlabConfig
from flexlab.metrics import batch_metrics, compute_metrics
from flexlab.registry import INTEGRATORS
from flexlab.runs import provenance
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from flexlab.sim.cache import CACHE_ENV
from flexlab.sim.integrate import Simulator, output_grid

ROOT = Path(__file__).resolve().parents[2]
COMPILED_INTEGRATORS = tuple(INTEGRATORS.compiled())  # every compiled C driver with error control is measured
ALT_RTOL, ALT_ATOL = 1e-7, 1e-9  # the alternatives' tolerances, and flexlab's like-for-like run
LOOSE_RTOL, LOOSE_ATOL = 1e-6, 1e-8  # the falsification search again at tolerances 1000 x looser than the paper's
STEPS_SAMPLE = 100  # box starts whose BDF steps are counted
TARGET_N, TARGET_S = 10_000, 10.0  # the falsification target: this many simulations in this many seconds
# Simulator.run routes: name -> (sim.integrator, tolerances "paper" | "alt", sim.compile).
ROUTES = {"paper": ("cvodes", "paper", "auto"), "rtol1e-7": ("cvodes", "alt", "auto"),
          "paper_uncompiled": ("cvodes", "paper", "never"), "rtol1e-7_uncompiled": ("cvodes", "alt", "never"),
          **{f"{n}_{tol}": (n, t, "auto") for n in COMPILED_INTEGRATORS for tol, t in (("paper", "paper"),
                                                                                  ("rtol1e-7", "alt"))}}
BATCH_ENGINES = ("rk4", *COMPILED_INTEGRATORS, "cvodes")


def paper_config(*overrides: str) -> FlexlabConfig:
    """The typed paper config with extra overrides."""
    return to_typed(compose(["+experiment=paper", *overrides]))


def timed(fn: Callable, repeat: int) -> tuple[float, list[float], object, float]:
    """Median wall time of ``repeat`` calls, all wall times, the last result, median CPU time.

    CPU time (this process) is less sensitive than wall time to other work on the machine.
    """
    times, cpu, out = [], [], None
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(times), times, out, statistics.median(cpu)


def final_max_abs_s1(t: np.ndarray, y: np.ndarray, cfg: FlexlabConfig) -> float:
    """max |y - sin t| over the final window, on the output grid (the headline metric)."""
    r = cfg.reference
    s1 = y - (r.offset + r.amplitude * np.sin(r.omega * t + r.phase))
    return float(np.max(np.abs(s1[t >= cfg.sim.T - cfg.metrics.final_window_s - 1e-12])))


def machine() -> dict:
    """The machine the benchmark ran on: CPU, cores, platform, library versions, load at the start."""
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    import control  # slow to import (matplotlib): only the bench's machine record reads its version
    import scipy  # (as above)
    return {"cpu": cpu, "cores_available": len(os.sched_getaffinity(0)), "platform": platform.platform(),
            "python": platform.python_version(), "casadi": ca.__version__, "scipy": scipy.__version__,
            "control": control.__version__, "numpy": np.__version__,
            "load_average_at_start": os.getloadavg()[0]}


@contextlib.contextmanager
def _compile_cache(folder: str):
    """``$FLEXLAB_CACHE_DIR`` set to ``folder`` for the block (a cold cache), restored after."""
    previous = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = folder
    try:
        yield
    finally:
        if previous is None:
            del os.environ[CACHE_ENV]
        else:
            os.environ[CACHE_ENV] = previous


def build_times(cfg: FlexlabConfig) -> dict:
    """Symbolic build, then the simulator with a cold compile cache and with a warm one."""
    start = time.perf_counter()
    loop = build_closed_loop(cfg)
    symbolic = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as cache, _compile_cache(cache):
        cold = Simulator(loop, cfg.sim)
        warm = Simulator(loop, cfg.sim)
        bdf_cold = Simulator(loop, _with(cfg, integrator="bdf").sim)  # its C library (signals: cached)
    never = Simulator(loop, _with(cfg, compile="never").sim)
    return {"symbolic_build_s": symbolic, "backend": cold.backend,
            "simulator_cold_cache_s": cold.build_time_s,
            "codegen_s": cold.compiled.timings.get("codegen_s", 0.0),
            "compile_and_load_s": cold.compiled.timings.get("compile_and_load_s", 0.0),
            "simulator_warm_cache_s": warm.build_time_s, "warm_cache_hit": warm.compiled.cache_hit,
            "simulator_uncompiled_s": never.build_time_s, "bdf_library_cold_s": bdf_cold.solver.build_time_s}


def _with(cfg: FlexlabConfig, **sim) -> FlexlabConfig:
    """``cfg`` with these ``sim`` keys replaced."""
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim))


def flexlab_runs(cfg: FlexlabConfig, repeat: int) -> dict:
    """Simulator.run (result with every logged signal) for every route of ROUTES, and the rk4 engine."""
    loop = build_closed_loop(cfg)
    out = {}
    for name, (integrator, tolerances, compile_mode) in ROUTES.items():
        tol = {} if tolerances == "paper" else {"rtol": ALT_RTOL, "atol": ALT_ATOL}
        c = _with(cfg, integrator=integrator, compile=compile_mode, **tol)
        sim = Simulator(loop, c.sim)
        sim.run()
        median, times, result, cpu = timed(sim.run, repeat)
        out[name] = {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat,
                     "backend": sim.backend, "integrator": integrator, "rtol": c.sim.rtol,
                     "status": result.status.value,
                     "max_abs_s1_final": compute_metrics(result, c, loop.layout)["max_abs_s1_final"]}
    for name in COMPILED_INTEGRATORS:
        out[f"{name}_rtol1e-7_integrate_only"] = native_integration(
            loop, _with(cfg, integrator=name, rtol=ALT_RTOL, atol=ALT_ATOL), repeat)
    rk4 = Batch(loop, cfg, engine="rk4", workers=1, block=1)
    one = np.atleast_2d(loop.p0)
    next(batch_metrics(rk4, one))
    median, times, metrics, cpu = timed(lambda: next(batch_metrics(rk4, one)), repeat)
    out["rk4"] = {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat,
                  "backend": rk4.compiled.backend, "step_s": rk4.solver.step_s, "status": metrics["status"],
                  "max_abs_s1_final": metrics["max_abs_s1_final"]}
    return out


def native_integration(loop, cfg: FlexlabConfig, repeat: int) -> dict:
    """A compiled integrator's C call alone (states on the grid, no signals, no SimResult): its own cost."""
    sim = Simulator(loop, cfg.sim)
    out = np.empty((len(sim.grid), loop.X.numel()))
    sim.solver.integrate(loop.p0, loop.x0, out)
    median, times, (code, _, _, stats), cpu = timed(lambda: sim.solver.integrate(loop.p0, loop.x0, out), repeat)
    return {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat, "rtol": cfg.sim.rtol,
            "status_code": code, "accepted_steps": int(stats[0]), "rejected_steps": int(stats[1]),
            "rhs_evaluations": int(stats[2]), "build_s": sim.solver.build_time_s}


def scipy_run(cfg: FlexlabConfig, repeat: int) -> dict:
    """scipy solve_ivp, LSODA, on the independent NumPy right-hand side."""
    from scipy.integrate import solve_ivp  # slow to import: only the sections that run scipy need it
    loop, grid = NumpyLoop(cfg), output_grid(cfg.sim)

    def run():
        return solve_ivp(loop.rhs, (0.0, cfg.sim.T), loop.x0, method="LSODA", t_eval=grid,
                         rtol=ALT_RTOL, atol=ALT_ATOL)

    median, times, sol, cpu = timed(run, repeat)
    return {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat, "success": bool(sol.success),
            "max_abs_s1_final": final_max_abs_s1(sol.t, sol.y[0], cfg)}


def control_run(cfg: FlexlabConfig, repeat: int) -> dict:
    """python-control: one nlsys on the independent NumPy right-hand side, input_output_response (LSODA)."""
    import control as ct  # slow to import (matplotlib): only the python-control section needs it
    loop, grid = NumpyLoop(cfg), output_grid(cfg.sim)
    sys_ = ct.nlsys(lambda t, x, u, params: loop.rhs(t, x), lambda t, x, u, params: x[0:1],
                    states=len(loop.x0), inputs=0, outputs=1, name="flexlab_paper_loop")

    def run():
        return ct.input_output_response(sys_, timepts=grid, initial_state=loop.x0, solve_ivp_method="LSODA",
                                        solve_ivp_kwargs={"rtol": ALT_RTOL, "atol": ALT_ATOL})

    median, times, resp, cpu = timed(run, repeat)
    return {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat,
            "max_abs_s1_final": final_max_abs_s1(np.asarray(resp.time), np.asarray(resp.outputs).ravel(), cfg)}


def sample_plants(loop, n: int, seed: int = 0) -> np.ndarray:
    """n rows of the loop's runtime parameters: true K ~ U[36, 50], MgL ~ U[4, 6], the rest as configured."""
    rng = np.random.default_rng(seed)
    K, MgL = rng.uniform(36.0, 50.0, n), rng.uniform(4.0, 6.0, n)
    return np.array([loop.with_params({"plant.K": k, "plant.MgL": m}) for k, m in zip(K, MgL)])


def batch_runs(cfg: FlexlabConfig, n: int, workers: int) -> dict:
    """Throughput of the batch engines over the same n sampled plants, and their agreement with cvodes."""
    loop = build_closed_loop(cfg)
    P = sample_plants(loop, n)
    out, finals = {}, {}
    for engine in BATCH_ENGINES:
        batch = Batch(loop, cfg, engine=engine, workers=workers)
        list(batch_metrics(batch, P[:2]))  # warm up (threads, first calls)
        start = time.perf_counter()
        metrics = list(batch_metrics(batch, P))
        wall = time.perf_counter() - start
        finals[engine] = np.array([m["max_abs_s1_final"] if m["max_abs_s1_final"] is not None else np.nan
                                   for m in metrics], float)
        out[engine] = {"sims": n, "workers": workers, "wall_s": wall, "sims_per_s": n / wall,
                       "build_s": batch.build_time_s, "step_s": batch.solver.step_s if engine == "rk4" else None,
                       "not_ok": sum(m["status"] != "ok" for m in metrics)}
    for engine in BATCH_ENGINES[:-1]:
        ok = np.isfinite(finals[engine]) & np.isfinite(finals["cvodes"])
        out[f"{engine}_vs_cvodes_max_rel_diff_max_abs_s1_final"] = float(
            np.max(np.abs(finals[engine][ok] / finals["cvodes"][ok] - 1)))
    out["plants"] = "I, J as configured; K ~ U[36, 50], MgL ~ U[4, 6]; seed 0"
    return out


def monte_carlo_memory(cfg: FlexlabConfig, n: int, workers: int, engine: str = "rk4") -> dict:
    """A streamed n-run batch: peak resident memory, Python-heap peak, throughput.

    Only a running summary is kept (how many are ok, the worst final-window max|s1|): the
    metrics of each run are consumed as they stream out, as a Monte Carlo runner would write them.
    """
    loop = build_closed_loop(cfg)
    P = sample_plants(loop, n, seed=1)
    batch = Batch(loop, cfg, engine=engine, workers=workers)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    tracemalloc.start()
    start = time.perf_counter()
    ok, worst = 0, 0.0
    for m in batch_metrics(batch, P):
        ok += m["status"] == "ok"
        worst = max(worst, m["max_abs_s1_final"] or 0.0)
    wall = time.perf_counter() - start
    _, py_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"runs": n, "engine": engine, "wall_s": wall, "sims_per_s": n / wall, "ok": ok,
            "worst_max_abs_s1_final": worst, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "peak_rss_before_mib": rss_before, "python_heap_peak_mib": py_peak / 2**20}


def monte_carlo_in_fresh_process(n: int, workers: int, engine: str = "rk4") -> dict:
    """:func:`monte_carlo_memory` in its own process, so its peak memory is the Monte Carlo's alone."""
    code = ("import json; from flexlab.bench.run import monte_carlo_memory, paper_config; "
            f"print(json.dumps(monte_carlo_memory(paper_config(), {int(n)}, {int(workers)}, {engine!r})))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"the Monte Carlo process failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _tree_rss_kib(pid: int) -> int:
    """Resident memory of a process and all its descendants (Linux /proc; shared pages count in each)."""
    total, stack = 0, [pid]
    while stack:
        p = stack.pop()
        try:
            status = Path(f"/proc/{p}/status").read_text()
            total += int(next(line.split()[1] for line in status.splitlines() if line.startswith("VmRSS:")))
            for task in os.listdir(f"/proc/{p}/task"):
                stack += [int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split()]
        except (OSError, StopIteration, ValueError):  # the process ended meanwhile
            continue
    return total


def monte_carlo_job(n: int, integrator: str = "bdf", poll_s: float = 0.2) -> dict:
    """``python -m flexlab +experiment=montecarlo`` with n runs from the paper's start: wall time and the peak
    resident memory of its whole process tree (the job and its worker processes), sampled every ``poll_s``."""
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / "stderr.txt", "w+") as err:
        cmd = [sys.executable, "-m", "flexlab", "+experiment=montecarlo", "montecarlo.radii=[]",
               f"montecarlo.samples={int(n)}", f"sim.integrator={integrator}", "run.publish_dir=null",
               f"hydra.run.dir={tmp}/job"]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        peak = 0
        while proc.poll() is None:
            peak = max(peak, _tree_rss_kib(proc.pid))
            time.sleep(poll_s)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"the Monte Carlo job failed: {err.read()[-2000:]}")
        rows = pd.read_parquet(Path(tmp) / "job" / "samples.parquet", columns=["status", "bounded"])
    return {"runs": int(n), "integrator": integrator, "wall_s": wall, "sims_per_s": n / wall,
            "rows": len(rows), "ok": int((rows["status"] == "ok").sum()), "bounded": int(rows["bounded"].sum()),
            "peak_tree_rss_mib": peak / 1024, "poll_s": poll_s, "command": " ".join(["python", *cmd[1:-1]])}


def cli_wall(repeat: int) -> dict:
    """``python -m flexlab +experiment=paper`` end to end (start-up, figures, report), in a fresh process."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            start = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=paper", "run.publish_dir=null",
                                   f"hydra.run.dir={tmp}/run{i}"], cwd=ROOT, capture_output=True, text=True)
            times.append(time.perf_counter() - start)
            if proc.returncode != 0:
                raise RuntimeError(f"python -m flexlab failed: {proc.stderr[-2000:]}")
    return {"runs": repeat, "wall_s": times, "median_s": statistics.median(times)}


TWOLINK = {"nn_dsc_twolink": "NN-DSC per joint", "eso_twolink": "ESO per joint"}


def twolink_runs(repeat: int, alt_repeat: int, routes: tuple[str, ...] = ("bdf", "adams")) -> dict:
    """``+experiment=twolink`` with each controller of TWOLINK at rtol 1e-7 on the faster of ``routes``
    (Simulator.run, every signal; each route's time kept), and the ESO loop by scipy LSODA on the independent
    NumPy arm (:mod:`flexlab.bench.numpy_arm`)."""
    from scipy.integrate import solve_ivp  # slow to import: only the sections that run scipy need it
    out = {}
    for controller in TWOLINK:
        base = to_typed(compose(["+experiment=twolink", f"controller={controller}"]))
        loop = build_closed_loop(base)
        tried = {}
        for route in routes:
            cfg = _with(base, integrator=route, rtol=ALT_RTOL, atol=ALT_ATOL)
            sim = Simulator(loop, cfg.sim)
            sim.run()
            median, times, result, cpu = timed(sim.run, repeat)
            tried[route] = {"median_s": median, "min_s": min(times), "cpu_median_s": cpu, "runs": repeat,
                            "integrator": route, "rtol": ALT_RTOL, "status": result.status.value,
                            "states": loop.x0.size,
                            "max_abs_s1_final": compute_metrics(result, cfg, loop.layout)["max_abs_s1_final"]}
        best = min(tried, key=lambda route: tried[route]["median_s"])
        out[controller] = {**tried[best], "routes": {route: t["median_s"] for route, t in tried.items()}}
    cfg = to_typed(compose(["+experiment=twolink", "controller=eso_twolink"]))
    arm, grid = NumpyArmESO(cfg), output_grid(cfg.sim)

    def lsoda():
        return solve_ivp(arm.rhs, (0.0, cfg.sim.T), arm.x0, method="LSODA", t_eval=grid, rtol=ALT_RTOL, atol=ALT_ATOL)

    median, times, sol, cpu = timed(lsoda, alt_repeat)
    window = grid >= cfg.sim.T - cfg.metrics.final_window_s - 1e-12
    s1 = sol.y[[0, 4]] - np.array([arm.reference(t)[0] for t in grid]).T
    out["eso_twolink_scipy_lsoda"] = {"median_s": median, "min_s": min(times), "cpu_median_s": cpu,
                                      "runs": alt_repeat, "success": bool(sol.success),
                                      "max_abs_s1_final": float(np.abs(s1[:, window]).max())}
    ours = out["eso_twolink"]["max_abs_s1_final"]
    out["eso_agreement"] = abs(out["eso_twolink_scipy_lsoda"]["max_abs_s1_final"] / ours - 1)
    return out


def _flexlab(*args: str, env: dict | None = None) -> float:
    """Wall time of ``python -m flexlab ARGS`` in a fresh process (RuntimeError with its stderr if it fails)."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "flexlab", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, **(env or {})})
    if proc.returncode != 0:
        raise RuntimeError(f"python -m flexlab {' '.join(args)} failed: {proc.stderr[-2000:]}")
    return time.perf_counter() - start


def sweep_runs(gain_values: int = 25, grid: tuple[str, ...] = ()) -> dict:
    """``-m +experiment=ablate_tau`` (25 jobs; ``grid``: overrides of its axes, for a smoke run) into a new
    folder, then the same command again (a resume of a complete sweep); and a ``gain_values``-value sweep of
    ``controller.c1`` with an empty compile cache, whose cache entries afterwards are the libraries the sweep
    compiled."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = f"hydra.sweep.dir={tmp}/ablate_tau"
        full = _flexlab("-m", "+experiment=ablate_tau", *grid, folder)
        resumed = _flexlab("-m", "+experiment=ablate_tau", *grid, folder)
        jobs = len([p for p in Path(tmp, "ablate_tau").iterdir() if p.name.isdigit()])
        values = ",".join(f"{4 + 0.25 * i:g}" for i in range(gain_values))
        cache = Path(tmp) / "cache"
        gains = _flexlab("-m", "+experiment=paper", "sim.T=2", "metrics.final_window_s=1", "run.figures=false",
                         f"controller.c1={values}", f"hydra.sweep.dir={tmp}/gains", env={CACHE_ENV: str(cache)})
        libraries = sorted(p.name for p in cache.glob("*.so")) if cache.exists() else []
    return {"ablate_tau_jobs": jobs, "ablate_tau_s": full, "ablate_tau_resumed_s": resumed,
            "gain_sweep_values": gain_values, "gain_sweep_s": gains, "gain_sweep_libraries": len(libraries),
            "gain_sweep_library_names": libraries, "git": provenance.git_state()}


def spec_evaluation(cfg: FlexlabConfig, repeat: int = 200, batch: int = 1000) -> dict:
    """The robustness of P3, P4 and P5 (flexlab.claims.formulas) on one paper trajectory, read from its
    SimResult and from arrays already in the specs' row order, and per trajectory in a batch of ``batch``
    (the same trajectory scaled, one factor per trajectory, so every one is a distinct array)."""
    loop = build_closed_loop(cfg)
    result = Simulator(loop, cfg.sim).run()
    specs = [c.spec for c in claim_specs(cfg, loop.layout, signal_names(result)).values()]
    rows = [spec.rows_of(result) for spec in specs]
    of_result, _, rho, _ = timed(lambda: [spec.robustness_of(result) for spec in specs], repeat)
    of_arrays, _, _, _ = timed(lambda: [spec.robustness(x) for spec, x in zip(specs, rows)], repeat)
    scale = 1 + 1e-3 * np.random.default_rng(0).standard_normal(batch)
    batches = [x[None] * scale[:, None, None] for x in rows]
    wall, _, _, _ = timed(lambda: [spec.robustness(x) for spec, x in zip(specs, batches)], 3)
    return {"signals": sum(len(spec.signals) for spec in specs), "samples": int(result.t.size),
            "one_from_result_s": of_result, "one_from_arrays_s": of_arrays, "batch": batch,
            "batch_s": wall, "batch_per_trajectory_s": wall / batch, "robustness": dict(zip(("P3", "P4", "P5"), rho)),
            "batch_bytes": int(sum(x.nbytes for x in batches)), "runs": repeat}


def falsification_search(n: int = 10_000, workers: int = 2, engine: str = "bdf") -> dict:
    """A falsification search of the paper loop (P3, uniform points of the r = 0.2 box, ``n`` simulations, no
    stop at a falsification) against the batch engine alone on the same loop and points: the search's
    simulations per second over the engine's, and the search's wall time with its build.  The engine alone
    runs the loop as the search does (logging only the signals P3 reads) and, for comparison, as the Monte
    Carlo job does (every logged signal); each is timed before and after the search (the mean of the two),
    so a machine whose load drifts during the search does not bias the ratio one way."""
    from flexlab.jobs.falsify import search  # the falsification job: only this section needs it
    from flexlab.jobs.falsify.engine import reading  # (as above)
    from flexlab.jobs.falsify.robustness import Robustness  # (as above)
    from flexlab.jobs.falsify.samplers import sampler  # (as above)
    from flexlab.jobs.falsify.space import Box  # (as above)

    overrides = ["+experiment=falsify", f"sim.integrator={engine}", "falsify.spec=[P3]", "falsify.method=[uniform]",
                 "falsify.radii=[0.2]", "falsify.repetitions=1", f"falsify.budget={n}", "falsify.stop=budget",
                 f"falsify.threads={workers}", "falsify.replays=0"]
    cfg = to_typed(compose(overrides))
    loop = build_closed_loop(cfg)
    box = Box(cfg, loop, 0.2)
    P, X0 = box.inputs(box.values(sampler("uniform", len(box.dims), [cfg.falsify.seed, 0], 1).ask(n)))
    signals = Robustness(cfg, loop, "P3").spec.signals
    batches = {"spec": Batch(reading(loop, signals), cfg, engine=engine, workers=workers, block=4 * workers),
               "all": Batch(loop, cfg, engine=engine, workers=workers, block=4 * workers)}

    def engine_alone(which: str) -> float:
        began = time.perf_counter()
        for _ in batches[which].solver.batch(P, X0, workers, batches[which].block):
            pass
        return time.perf_counter() - began

    before = {k: engine_alone(k) for k in batches}
    start = time.perf_counter()
    result = search.run(cfg)
    wall = time.perf_counter() - start
    after = {k: engine_alone(k) for k in batches}
    done = result.searches[0]
    rate = {k: 2 * n / (before[k] + after[k]) for k in batches}
    search_rate = done.simulations / done.wall_s
    loose_cfg = to_typed(compose([*overrides, f"sim.rtol={LOOSE_RTOL:g}", f"sim.atol={LOOSE_ATOL:g}"]))
    start = time.perf_counter()
    loose = search.run(loose_cfg).searches[0]
    loose_wall = time.perf_counter() - start
    if not np.array_equal(loose.points, done.points):
        raise RuntimeError("the search at looser tolerances proposed other points: its robustness is not comparable")
    finite = np.isfinite(loose.rho) & np.isfinite(done.rho)  # a diverged run's robustness is -inf at both
    moved = np.abs(loose.rho - done.rho)[finite]
    return {"runs": done.simulations, "integrator": result.engine, "workers": workers, "round": cfg.falsify.batch,
            "wall_s": wall, "build_s": result.build_s, "search_s": done.wall_s, "sims_per_s": search_rate,
            "engine_sims_per_s": rate["spec"], "engine_before_s": before["spec"], "engine_after_s": after["spec"],
            "engine_all_signals_sims_per_s": rate["all"], "signals_read": len(batches["spec"].loop.signal_names),
            "signals_logged": len(loop.signal_names), "ratio": search_rate / rate["spec"],
            "ratio_to_all_signals": search_rate / rate["all"], "falsified": done.to_falsify is not None,
            "best_rho": done.best_rho, "load_average": os.getloadavg()[0],
            "steps": integrator_steps(loop, cfg, P[:STEPS_SAMPLE], X0[:STEPS_SAMPLE], workers),
            "loose": {"rtol": LOOSE_RTOL, "atol": LOOSE_ATOL, "wall_s": loose_wall, "sims_per_s": loose.simulations
                      / loose.wall_s, "max_abs_rho_change": float(moved.max(initial=0.0)),
                      "sign_changes": int(np.sum((loose.rho < 0) != (done.rho < 0)))}}


def integrator_steps(loop, cfg: FlexlabConfig, P: np.ndarray, X0: np.ndarray, workers: int) -> dict:
    """What a box start costs the engine against the run it is a box around, and the least time its
    right-hand sides alone take: the configured integrator's accepted steps and right-hand-side
    evaluations from the configured start and from the starts ``X0`` (the search's first points), DOPRI5's
    evaluations from the same starts at the same tolerances, and the cost of one evaluation, timed as RK4's
    time per evaluation on those starts (four per step, around them only four vector updates).  Against it,
    the time per simulation and core that :data:`TARGET_N` simulations in :data:`TARGET_S` on ``workers``
    cores leave."""
    out = np.empty((len(output_grid(cfg.sim)), loop.X.numel()))

    def work(sim: Simulator) -> tuple[np.ndarray, np.ndarray, float]:
        began, stats = time.perf_counter(), [sim.solver.integrate(p, x0, out)[3] for p, x0 in zip(P, X0)]
        return np.array([s[0] for s in stats]), np.array([s[2] for s in stats]), time.perf_counter() - began

    def other(integrator: str) -> Simulator:
        return Simulator(loop, dataclasses.replace(cfg.sim, integrator=integrator))

    sim = Simulator(loop, cfg.sim)
    configured = sim.solver.integrate(loop.p0, loop.x0, out)[3]
    steps, rhs, _ = work(sim)
    _, dopri5_rhs, _ = work(other("dopri5"))
    _, rk4_rhs, rk4_s = work(other("rk4"))
    rhs_us = rk4_s / rk4_rhs.sum() * 1e6
    return {"configured": int(configured[0]), "box_median": float(np.median(steps)),
            "box_p90": float(np.percentile(steps, 90)), "box_starts": len(steps),
            "rhs_configured": int(configured[2]), "rhs_box_median": float(np.median(rhs)),
            "dopri5_rhs_box_median": float(np.median(dopri5_rhs)), "rhs_us": rhs_us,
            "rhs_floor_ms": float(np.median(rhs)) * rhs_us / 1e3, "budget_ms": TARGET_S * workers / TARGET_N * 1e3}


SECTIONS = ("build", "flexlab", "scipy_lsoda", "python_control", "twolink", "batch", "monte_carlo",
            "monte_carlo_cvodes", "monte_carlo_job", "specs", "falsify", "cli", "sweeps")  # measured in this order


def benchmark(repeat: int = 20, alt_repeat: int = 3, batch_n: int = 512, mc_n: int = 10_000,
              mc_cvodes_n: int = 2_000, workers: int = 2, cli_repeat: int = 2, mc_job_n: int = 10_000,
              progress: Callable[[str, dict, float], None] | None = None, gain_values: int = 25,
              sweep_grid: tuple[str, ...] = (), falsify_n: int = 10_000) -> dict:
    """Every measurement; ``progress(section, its numbers, seconds)`` is called as each section of
    :data:`SECTIONS` completes (the whole run takes minutes).  ``gain_values``, ``sweep_grid``: see
    :func:`sweep_runs`."""
    cfg = paper_config()
    result = {"machine": machine(), "command": "python -m flexlab.bench"}
    measures = {"build": lambda: build_times(cfg), "flexlab": lambda: flexlab_runs(cfg, repeat),
                "scipy_lsoda": lambda: scipy_run(cfg, alt_repeat),
                "python_control": lambda: control_run(cfg, alt_repeat),
                "twolink": lambda: twolink_runs(min(repeat, 5), alt_repeat),
                "batch": lambda: batch_runs(cfg, batch_n, workers),
                "monte_carlo": lambda: monte_carlo_in_fresh_process(mc_n, workers),
                "monte_carlo_cvodes": lambda: monte_carlo_in_fresh_process(mc_cvodes_n, workers, "cvodes"),
                "monte_carlo_job": lambda: monte_carlo_job(mc_job_n), "cli": lambda: cli_wall(cli_repeat),
                "sweeps": lambda: sweep_runs(gain_values, sweep_grid),
                "specs": lambda: spec_evaluation(cfg, repeat=max(repeat, 20) * 10),
                "falsify": lambda: falsification_search(falsify_n, workers)}
    for name in SECTIONS:
        start = time.perf_counter()
        result[name] = measures[name]()
        if progress is not None:
            progress(name, result[name], time.perf_counter() - start)
    result["machine"]["load_average_at_end"] = os.getloadavg()[0]
    ref = result["flexlab"]["paper"]["max_abs_s1_final"]
    result["agreement"] = {name: abs(value / ref - 1) for name, value in {
        **{f"flexlab {route}": entry["max_abs_s1_final"] for route, entry in result["flexlab"].items()
           if route != "paper" and "max_abs_s1_final" in entry},
        "scipy LSODA": result["scipy_lsoda"]["max_abs_s1_final"],
        "python-control": result["python_control"]["max_abs_s1_final"]}.items()}
    route = result["twolink"]["eso_twolink"]["integrator"]
    result["agreement"][f"two-link ESO: scipy LSODA (NumPy arm) vs flexlab {route}"] = result["twolink"]["eso_agreement"]
    result["targets"] = targets(result)
    return result


def fastest(routes: dict) -> str:
    """The fastest Simulator.run route at rtol 1e-7 (full result: states and every logged signal)."""
    return min((name for name in routes if name.endswith("rtol1e-7") and "uncompiled" not in name),
               key=lambda name: routes[name]["median_s"])


def targets(r: dict) -> list[dict]:
    """The issue's targets (round 2), each with its measured number and whether it is met."""
    f = r["flexlab"]
    fast = fastest(f)
    lsoda, control = r["scipy_lsoda"]["median_s"], r["python_control"]["median_s"]
    rows = [(f"paper sim, fastest route ({fast}) at rtol 1e-7, with every logged signal [ms]",
             f[fast]["median_s"] * 1e3, "<= 1.0", f[fast]["median_s"] * 1e3 <= 1.0),
            (f"speed-up vs scipy LSODA (both rtol 1e-7), {fast}", lsoda / f[fast]["median_s"], ">= 25",
             lsoda / f[fast]["median_s"] >= 25),
            (f"speed-up vs python-control (both rtol 1e-7), {fast}", control / f[fast]["median_s"], ">= 100",
             control / f[fast]["median_s"] >= 100)]
    worst = max(r["agreement"].values())
    rows.append(("agreement of final-window max|s1| (worst relative, every route and the two-link ESO)", worst,
                 "<= 1e-4", worst <= 1e-4))
    cli = r["cli"]["median_s"]
    rows.append(("python -m flexlab +experiment=paper, warm compile cache [s]", cli, "<= 2.5", cli <= 2.5))
    if "sweeps" in r:
        sw = r["sweeps"]
        rows += [(f"-m +experiment=ablate_tau ({sw['ablate_tau_jobs']} jobs) [s]", sw["ablate_tau_s"], "<= 12",
                  sw["ablate_tau_s"] <= 12),
                 ("the same sweep resumed when complete [s]", sw["ablate_tau_resumed_s"], "<= 3",
                  sw["ablate_tau_resumed_s"] <= 3),
                 (f"libraries compiled by a {sw['gain_sweep_values']}-value gain sweep", sw["gain_sweep_libraries"],
                  "= 1", sw["gain_sweep_libraries"] == 1)]
    if "monte_carlo_job" in r:
        job = r["monte_carlo_job"]
        rows += [(f"{job['runs']}-run Monte Carlo job (+experiment=montecarlo, {job['integrator']}) wall [s]",
                  job["wall_s"], "<= 15", job["wall_s"] <= 15),
                 (f"{job['runs']}-run Monte Carlo job, peak RSS of job + workers [MiB]", job["peak_tree_rss_mib"],
                  "< 1024", job["peak_tree_rss_mib"] < 1024)]
    if "specs" in r:
        sp = r["specs"]
        rows.append((f"P3+P4+P5 robustness of one paper trajectory ({sp['samples']} samples, {sp['signals']} signal "
                     "rows, from its SimResult) [ms]", sp["one_from_result_s"] * 1e3, "<= 0.2",
                     sp["one_from_result_s"] * 1e3 <= 0.2))
    if "falsify" in r:
        fa = r["falsify"]
        rows += [(f"falsification search / batch engine alone, simulations per second ({fa['integrator']}, "
                  f"{fa['workers']} threads)", fa["ratio"], ">= 0.8", fa["ratio"] >= 0.8),
                 (f"{fa['runs']}-simulation falsification search of the paper loop, with its build [s]", fa["wall_s"],
                  "< 10", fa["wall_s"] < 10)]
    rows.append((f"{r['monte_carlo']['runs']}-run streamed batch in one process, peak RSS [MiB]",
                 r["monte_carlo"]["peak_rss_mib"], "< 1024", r["monte_carlo"]["peak_rss_mib"] < 1024))
    return [{"target": name, "measured": value, "required": req, "met": bool(met)} for name, value, req, met in rows]
