"""The benchmark's three routes agree, its target verdicts follow the numbers, and its falsification section's
two searches agree."""

from __future__ import annotations

import pytest

from flexlab.bench.report import markdown
from flexlab.bench.run import BATCH_ENGINES, ROUTES, control_run, flexlab_runs, paper_config, scipy_run, targets


@pytest.fixture(scope="module")
def routes():
    cfg = paper_config()
    return {"flexlab": flexlab_runs(cfg, repeat=1), "scipy_lsoda": scipy_run(cfg, repeat=1),
            "python_control": control_run(cfg, repeat=1)}


@pytest.mark.slow
def test_three_routes_agree_on_the_headline_metric(routes):
    ref = routes["flexlab"]["paper"]["max_abs_s1_final"]
    assert ref == pytest.approx(0.1076, rel=2e-3)  # spec §4's independent implementation
    flexlab = [entry["max_abs_s1_final"] for entry in routes["flexlab"].values() if "max_abs_s1_final" in entry]
    assert len(flexlab) == len(ROUTES) + 1  # every Simulator.run route and the rk4 engine
    for value in (*flexlab, routes["scipy_lsoda"]["max_abs_s1_final"], routes["python_control"]["max_abs_s1_final"]):
        assert value == pytest.approx(ref, rel=1e-4)


def _result(routes, good: bool) -> dict:
    engine = {"sims": 200, "workers": 2, "wall_s": 0.5, "sims_per_s": 400.0, "build_s": 0.1, "step_s": 0.005,
              "not_ok": 0}
    rss, cli_s, mc_s = (500.0, 2.0, 12.0) if good else (2000.0, 3.0, 20.0)
    tau_s, resumed_s, libraries = (10.0, 2.0, 1) if good else (13.0, 4.0, 2)
    arm = {"median_s": 0.002, "min_s": 0.002, "cpu_median_s": 0.002, "runs": 5, "integrator": "bdf", "rtol": 1e-7,
           "status": "ok", "states": 18, "max_abs_s1_final": 0.0312, "routes": {"bdf": 0.002, "adams": 0.003}}
    return {**routes,
            "machine": {"cpu": "x", "cores_available": 2, "platform": "p", "python": "3", "casadi": "3.8",
                        "scipy": "1", "control": "0.10", "load_average_at_start": 0.0, "load_average_at_end": 0.0},
            "command": "python -m flexlab.bench",
            "build": {"symbolic_build_s": 0.01, "backend": "compiled", "simulator_cold_cache_s": 0.4,
                      "codegen_s": 0.01, "compile_and_load_s": 0.39, "simulator_warm_cache_s": 0.02,
                      "warm_cache_hit": True, "simulator_uncompiled_s": 0.01, "bdf_library_cold_s": 0.5},
            "batch": {**{e: engine for e in BATCH_ENGINES},
                      **{f"{e}_vs_cvodes_max_rel_diff_max_abs_s1_final": 1e-7 for e in BATCH_ENGINES[:-1]},
                      "plants": "test"},
            "twolink": {"nn_dsc_twolink": {**arm, "states": 54}, "eso_twolink": arm, "eso_agreement": 1e-6,
                        "eso_twolink_scipy_lsoda": {"median_s": 1.0, "min_s": 1.0, "cpu_median_s": 1.0, "runs": 1,
                                                    "success": True, "max_abs_s1_final": 0.0312}},
            "monte_carlo": {"runs": 10_000, "engine": "rk4", "wall_s": 1.0, "sims_per_s": 1.0, "ok": 1,
                            "worst_max_abs_s1_final": 0.1, "peak_rss_mib": rss, "peak_rss_before_mib": 1.0,
                            "python_heap_peak_mib": 1.0},
            "monte_carlo_job": {"runs": 10_000, "integrator": "bdf", "wall_s": mc_s, "sims_per_s": 10_000 / mc_s,
                                "rows": 10_000, "ok": 10_000, "bounded": 10_000, "peak_tree_rss_mib": rss,
                                "poll_s": 0.2, "command": "python -m flexlab +experiment=montecarlo"},
            "cli": {"runs": 1, "wall_s": [cli_s], "median_s": cli_s},
            "sweeps": {"ablate_tau_jobs": 25, "ablate_tau_s": tau_s, "ablate_tau_resumed_s": resumed_s,
                       "gain_sweep_values": 25, "gain_sweep_s": 5.0, "gain_sweep_libraries": libraries,
                       "gain_sweep_library_names": ["flexlab_x.so"] * libraries, "git": {"dirty": False}},
            "agreement": {"scipy LSODA": 1e-6}}


def test_target_verdicts_follow_the_numbers(routes):
    good = {t["target"]: t["met"] for t in targets(_result(routes, True))}
    bad = {t["target"]: t["met"] for t in targets(_result(routes, False))}
    timed = [name for name in good if any(k in name for k in ("[s]", "[MiB]", "libraries compiled"))]
    assert len(timed) == 7  # CLI, sweep, resume, libraries, Monte Carlo wall and memory, streamed batch memory
    for name in timed:
        assert good[name] and not bad[name], name
    result = _result(routes, True)
    result["targets"] = targets(result)
    text = markdown(result)
    assert "## Targets" in text and "scipy solve_ivp LSODA" in text and "python-control" in text
    assert "The Monte Carlo job itself" in text and "## The two-link arm" in text and "## Sweeps" in text
    assert any(name.startswith("paper sim, fastest route (") for name in good)


def test_process_tree_memory_counts_the_children():
    """The Monte Carlo job's memory is its workers' too: a child holding 200 MiB shows in its parent's tree."""
    import subprocess
    import sys
    import time

    from flexlab.bench.run import _tree_rss_kib

    hold = "import time; x = b'x' * (200 * 2**20); time.sleep(20)"
    parent = subprocess.Popen(["bash", "-c", f'"{sys.executable}" -c "{hold}" & wait'])
    try:
        deadline, seen = time.time() + 15, 0
        while time.time() < deadline and seen < 200 * 1024:
            seen = _tree_rss_kib(parent.pid)
            time.sleep(0.1)
        assert seen >= 200 * 1024
        assert _tree_rss_kib(2**22 + 12345) == 0  # no such process
    finally:
        subprocess.run(["pkill", "-P", str(parent.pid)])
        parent.kill()
        parent.wait()


def test_each_section_is_announced_with_its_headline_number(capsys):
    from flexlab.bench.__main__ import announce, section_summary
    from flexlab.bench.run import SECTIONS

    announce("scipy_lsoda", {"median_s": 0.0452, "runs": 3}, 0.3)
    announce("cli", {"median_s": 4.91, "runs": 2}, 9.9)
    lines = capsys.readouterr().err.splitlines()
    cli = SECTIONS.index("cli") + 1
    assert lines == [f"flexlab.bench: [3/{len(SECTIONS)}] scipy_lsoda done in 0.3 s: median 45.2 ms",
                     f"flexlab.bench: [{cli}/{len(SECTIONS)}] cli done in 9.9 s: median 4.91 s"]
    assert section_summary({"ablate_tau_jobs": 25, "ablate_tau_s": 11.5, "git": {}}) == ": ablate_tau 11.5 s"
    assert section_summary({"rk4": {"sims_per_s": 3000.0}, "bdf": {"sims_per_s": 500.0}}) == \
        ": 2 routes; rk4: 3000 sims/s"
    assert section_summary({"note": "nothing measured"}) == ""


@pytest.mark.slow
def test_the_falsification_section_counts_steps_and_searches_again_at_looser_tolerances():
    """The section's own cross-check: the same points searched at rtol 1e-6 move no robustness by more than
    1e-3 (P3's margin on this box is about 0.14), and the rendered paragraph gives both searches."""
    from flexlab.bench.report import _falsify
    from flexlab.bench.run import LOOSE_RTOL, falsification_search

    fa = falsification_search(n=40, workers=2)
    assert fa["runs"] == 40 and fa["loose"]["rtol"] == LOOSE_RTOL
    st = fa["steps"]
    assert 0 < st["configured"] and 0 < st["box_median"] <= st["box_p90"]
    assert st["rhs_configured"] >= st["configured"] and st["rhs_box_median"] >= st["box_median"]  # >= 1 per step
    assert st["dopri5_rhs_box_median"] > st["rhs_box_median"]  # an explicit method needs more, not fewer
    assert st["rhs_floor_ms"] == pytest.approx(st["rhs_box_median"] * st["rhs_us"] / 1e3)
    assert st["budget_ms"] == pytest.approx(2.0)  # 10 s x 2 cores / 10,000 simulations
    assert 0 <= fa["loose"]["max_abs_rho_change"] < 1e-3 and fa["loose"]["sign_changes"] == 0
    text = "\n".join(_falsify(fa))
    assert f"`sim.rtol={LOOSE_RTOL:g}" in text and f"{st['configured']} steps" in text
    assert f"evaluations are about {st['rhs_floor_ms']:.2f} ms" in text
