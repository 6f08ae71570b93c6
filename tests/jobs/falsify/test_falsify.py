"""The falsification job: its box, samplers and batched robustness, bad input refused, counterexamples that replay."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from flexlab import config
from flexlab.claims.run_claims import claim_specs, signal_names
from flexlab.jobs.falsify import replay, report, samplers, search
from flexlab.jobs.falsify.engine import Engine
from flexlab.jobs.falsify.robustness import Robustness
from flexlab.jobs.falsify.report import arch_table, search_rows
from flexlab.jobs.falsify.space import Box
from flexlab.registry.rules import ConfigError
from flexlab.sim import build_closed_loop
from flexlab.sim.batch import Batch
from tests.support import ROOT
from tests.support.cli import run_flexlab

TINY = ["+experiment=falsify", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null", "falsify.budget=8",
        "falsify.repetitions=1", "falsify.batch=4", "falsify.radii=[0.5]"]


def typed(*overrides):
    return config.to_typed(config.compose([*TINY, *overrides]))


@pytest.mark.parametrize("override, key", [
    ("falsify.spec=['always[0,2] (abs(s1) <= )']", "falsify.spec"),
    ("falsify.budget=0", "falsify.budget"),
    ("falsify.refine=8", "falsify.refine"),  # the whole budget: nothing left for the method
    ("falsify.refine=-1", "falsify.refine"),
    ("falsify.refine_sigma=0", "falsify.refine_sigma"),
    ("falsify.refine_sigma=0.6", "falsify.refine_sigma"),
    ("falsify.method=[uniform,annealing]", "falsify.method"),
    ("falsify.radii=[]", "falsify.radii"),
    ("falsify.radii=[-0.1]", "falsify.radii"),
    ("+falsify.reference={amplitude:[2.0,1.0]}", "falsify.reference"),
    ("+falsify.reference={amplitude:[1.0,1.0]}", "falsify.reference"),
    ("+falsify.scale={K:[0.8,1.2]}", "falsify.scale"),  # the scenario is nominal: no scales to vary
    ("falsify.stop=never", "falsify.stop"),
    ("falsify.backend=threads", "falsify.backend"),
    ("falsify.workers=-1", "falsify.workers"),
    ("falsify.noise_seed=[0,4]", "falsify.noise_seed"),  # the scenario is nominal: no noise to seed
    ("falsify.noise_seed=[4,4]", "falsify.noise_seed"),
])
def test_bad_input_is_refused_by_the_config_check(override, key):
    with pytest.raises(ConfigError) as err:
        typed(override)
    assert err.value.key.startswith(key) and "\n" not in str(err.value)


def test_a_spec_over_a_signal_the_loop_does_not_log_is_refused_before_any_simulation():
    cfg = typed("falsify.spec=['always[0,2] (abs(q7) <= 1)']")
    with pytest.raises(ConfigError, match="unknown signal 'q7'"):
        search.prepare(cfg)
    cfg = typed("+falsify.reference={stiffness:[1.0,2.0]}")
    with pytest.raises(ConfigError, match="falsify.reference.stiffness.*amplitude"):
        search.prepare(cfg)


@pytest.mark.slow
def test_a_point_of_the_box_is_the_loop_its_overrides_compose():
    """The batch engine's rows for a point equal the runtime parameters and start of the single run that the
    point's overrides compose: a replay simulates the same loop from the same state."""
    extra = ["scenario=mismatch", "falsify.box=plant_and_observer", "+falsify.scale={K:[0.5,1.5],MgL:[0.9,1.1]}",
             "+falsify.reference={amplitude:[0.5,1.5]}"]
    cfg = typed(*extra)
    loop = build_closed_loop(cfg)
    box = Box(cfg, loop, 0.5)
    assert box.names == [*(f"x0[{i}]" for i in range(1, 5)), *(f"xhat0[{i}]" for i in range(1, 5)),
                         "scale.K", "scale.MgL", "reference.amplitude"]
    V = box.values(np.random.default_rng(3).random((2, len(box.dims))))
    P, X0 = box.inputs(V)
    for k in range(2):
        single = config.to_typed(config.compose([*TINY, *extra, "falsify=null", *box.overrides(V[k])]))
        other = build_closed_loop(single)
        np.testing.assert_array_equal(P[k], other.p0)
        np.testing.assert_array_equal(X0[k], other.x0)
    assert P[0, loop.param("plant.K")] == pytest.approx(40.0 * V[0, 8])


@pytest.mark.parametrize("method", ["uniform", "sobol", "cmaes", "tpe"])
def test_samplers_propose_points_of_the_cube_reproducibly(method):
    def points(seed):
        s = samplers.sampler(method, 3, seed, 4)
        out = []
        for _ in range(3):
            U = s.ask(4)
            s.tell(U, np.sum((U - 0.3) ** 2, axis=1))
            out.append(U)
        return np.concatenate(out)

    a, b, c = points([0, 0]), points([0, 0]), points([0, 1])
    assert a.shape == (12, 3) and ((a >= 0) & (a <= 1)).all()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_cmaes_finds_a_lower_minimum_than_random_search_on_a_smooth_function():
    def best(method):
        s = samplers.sampler(method, 4, [0, 0], 8)
        low = np.inf
        for _ in range(25):
            U = s.ask(8)
            f = np.sum((U - 0.71) ** 2, axis=1)
            s.tell(U, f)
            low = min(low, f.min())
        return low

    assert best("cmaes") < 0.1 * best("uniform")


@pytest.fixture(scope="module")
def paper_runs():
    cfg = typed("sim.divergence_bound=50")
    loop = build_closed_loop(cfg)
    box = Box(cfg, loop, 3.0)  # wide enough that some runs leave the bound of 50 and stop
    V = box.values(np.random.default_rng(1).random((6, 4)))
    batch = Batch(loop, cfg, engine=cfg.sim.integrator, workers=2, block=4)
    return cfg, loop, list(batch.results(*box.inputs(V)))


@pytest.mark.parametrize("spec", ["P3", "P4", "P5"])
def test_batched_robustness_is_each_runs_claim_robustness(paper_runs, spec):
    """One (trajectories, signals, samples) evaluation with ragged lengths = the claim's robustness run by run."""
    cfg, loop, results = paper_runs
    assert {r.status.value for r in results} == {"ok", "diverged"}
    rho = Robustness(cfg, loop, spec).of(results)
    one = claim_specs(cfg, loop.layout, signal_names(results[0]))[spec]
    np.testing.assert_array_equal(rho, [one.robustness(r) for r in results])


def test_a_search_stops_at_the_first_falsifying_round_or_runs_its_budget(paper_runs):
    cfg, loop, _ = paper_runs
    engine = Engine(cfg, loop, ["P3"])
    assert engine.locals(None).batch.loop.signal_names == ["u"]  # the one signal P3 reads that is no state
    box = Box(cfg, loop, 3.0)
    points, first = search.search(engine, "P3", box, "uniform", [0, 0], 12, 3, stop_first=True)
    assert (first[-3:] < 0).any() and not (first[:-3] < 0).any() and len(first) < 12
    points_all, every = search.search(engine, "P3", box, "uniform", [0, 0], 12, 3, stop_first=False)
    assert len(every) == 12
    np.testing.assert_array_equal(every[:len(first)], first)  # the same seed proposes the same points
    batch = Batch(loop, cfg, engine=cfg.sim.integrator, workers=2, block=4)  # every signal logged: the same ρ
    np.testing.assert_array_equal(Robustness(cfg, loop, "P3").of(batch.results(*box.inputs(points_all))),
                                  every)


@pytest.mark.parametrize("stop_first", [True, False])
def test_a_streamed_search_is_the_search_asked_round_by_round(paper_runs, monkeypatch, stop_first):
    """Uniform points go to the engine as one stream; the search they make is the one asked a round at a time
    (an adaptive sampler's way), cut after the round of the first falsification."""
    cfg, loop, _ = paper_runs
    engine, box = Engine(cfg, loop, ["P4"]), Box(cfg, loop, 0.5)
    streamed = search.search(engine, "P4", box, "uniform", [0, 3], 14, 4, stop_first)
    monkeypatch.setattr(samplers.Uniform, "adaptive", True)
    rounds = search.search(engine, "P4", box, "uniform", [0, 3], 14, 4, stop_first)
    for a, b in zip(streamed, rounds):
        np.testing.assert_array_equal(a, b)
    assert len(streamed[1]) == (14 if not stop_first else 4 * -(-(np.flatnonzero(streamed[1] < 0)[0] + 1) // 4))


@pytest.mark.parametrize("method", ["uniform", "sobol"])
def test_non_adaptive_samplers_propose_the_same_points_asked_at_once_or_in_rounds(method):
    whole = samplers.sampler(method, 3, [0, 1], 4).ask(12)
    s = samplers.sampler(method, 3, [0, 1], 4)
    np.testing.assert_array_equal(whole, np.concatenate([s.ask(4), s.ask(5), s.ask(3)]))


def test_the_arch_table_counts_falsified_repetitions_and_their_simulations():
    def found(method, rep, rho):
        return search.Search("P3", 0.2, method, rep, [0, rep], ["x0[1]"], np.zeros((len(rho), 1)),
                             np.array(rho), 0.0)

    result = search.Result([found("uniform", 0, [0.5, -0.1, -0.3]), found("uniform", 1, [0.4, 0.2]),
                            found("uniform", 2, [-0.2]), found("cmaes", 0, [0.3, 0.1])], {}, {}, "bdf", 0.0, 1.0)
    table = arch_table(search_rows(result)).set_index("method")
    assert table.loc["uniform", "falsification_rate"] == pytest.approx(2 / 3)
    assert table.loc["uniform", "mean_sims_to_falsify"] == 1.5 and table.loc["uniform", "median_sims_to_falsify"] == 1.5
    assert table.loc["uniform", "best_rho"] == -0.3
    assert table.loc["cmaes", "falsification_rate"] == 0 and np.isnan(table.loc["cmaes", "mean_sims_to_falsify"])


def test_replay_overrides_drop_the_search_and_keep_the_rest():
    s = search.Search("always[0,2] (abs(s1) <= 0.3)", 0.5, "sobol", 0, [0, 0], ["x0[1]"], np.zeros((1, 1)),
                      np.array([-1.0]), 0.0, overrides=["plant.x0=[0.1,0.0,0.0,0.0]"])
    got = replay.replay_overrides(["+experiment=falsify", "falsify.budget=8", "sim.T=2", "plant.x0=[0,0,0,0]",
                                   "hydra.run.dir=x"], s, "formula0_r0.5")
    assert got == ["+experiment=falsify", "sim.T=2", "falsify=null", "run.name=formula0_r0.5",
                   "plant.x0=[0.1,0.0,0.0,0.0]", "+specs.falsify='always[0,2] (abs(s1) <= 0.3)'"]


@pytest.mark.slow
def test_bad_input_is_one_line_and_exit_2(tmp_path):
    done = run_flexlab(*TINY, "falsify.budget=0", run_dir=tmp_path / "run")
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "falsify.budget" in lines[0]
    assert not (tmp_path / "run" / "searches.csv").exists()


@pytest.mark.slow
def test_the_job_writes_its_tables_and_every_counterexample_replays_from_its_command(tmp_path):
    formula = "always[0,2] (abs(s1) <= 0.3)"
    done = run_flexlab(*TINY, f"falsify.spec=[P3,P4,'{formula}']", "falsify.method=[uniform,cmaes]",
                       "sim.crosscheck=cvodes", run_dir=tmp_path / "job", timeout=600)
    assert done.returncode == 0, done.stderr
    job = tmp_path / "job"
    searches = pd.read_csv(job / "searches.csv")
    assert len(searches) == 6 and set(searches["method"]) == {"uniform", "cmaes"}
    table = pd.read_csv(job / "falsification.csv")
    assert len(table) == 6 and (job / "figures" / "robustness.png").stat().st_size > 0
    metrics = json.loads((job / "metrics.json").read_text())
    assert len(metrics["replays"]) == 3
    for entry, spec in zip(metrics["replays"], ["P3", "P4", "spec:falsify"]):
        assert replay.agrees(entry["rho"], entry["rho_search"])
        assert entry["fragile"] is False and entry["rho_crosscheck"] is not None
        args = shlex.split(entry["command"])[3:]  # python -m flexlab ARGS
        rerun = subprocess.run([sys.executable, "-m", "flexlab", *args, f"hydra.run.dir={tmp_path / entry['folder']}"],
                               cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert rerun.returncode in (0, 1), rerun.stderr  # 1: the run is a counterexample (a failed claim)
        claims = {c["id"]: c for c in json.loads((tmp_path / entry["folder"] / "claims.json").read_text())}
        assert replay.agrees(claims[spec]["robustness"], entry["rho_search"])
        assert (job / entry["folder"] / "report.md").exists()
    from flexlab.runs.publish import publish

    published = publish(job, tmp_path / "published", allow_dirty=True)
    assert {p.name for p in published.iterdir()} >= {"report.md", "falsification.csv", "searches.csv", "replays"}
    for entry in metrics["replays"]:  # the report links each replay's report
        assert (published / entry["folder"] / "report.md").exists() and f"({entry['folder']}/report.md)" in \
            (published / "report.md").read_text()


TWOLINK = ["plant=twolink", "observer=luenberger_twolink", "reference=sine_twolink"]


@pytest.mark.slow
@pytest.mark.parametrize("loop_overrides, specs", [
    (["controller=eso"], ["P3", "P4", "P5"]),
    (["controller=backstepping"], ["P3", "P4"]),
    (["scenario=sampled_200hz", "controller=eso"], ["P4"]),
    ([*TWOLINK, "controller=eso_twolink", "scenario=mismatch", "~scenario.scale.K", "~scenario.scale.MgL",
      "+scenario.scale.k=1.0", "+falsify.scale={k:[0.7,1.3]}",
      "falsify.box=plant_and_observer"], ["P3", "P4"]),
    (["scenario=disturbance", "+falsify.disturbance={amplitude:[0.0,2.0],omega:[0.5,5.0],phase:[0.0,6.28]}",
      "+falsify.reference={amplitude:[0.5,1.5],omega:[0.5,2.0]}", "falsify.radii=[]"], ["P4"]),
])
def test_every_loop_that_composes_is_searched_and_its_counterexample_replays(loop_overrides, specs):
    """The ESO, the two-link arm with parameter scales, the disturbance's and reference's parameters: each
    search's least-robust point, composed as a single run from its overrides, has the search's robustness."""
    from flexlab.jobs.run import simulate

    overrides = [*TINY, *loop_overrides, f"falsify.spec=[{','.join(specs)}]", "falsify.budget=4",
                 "falsify.method=[uniform,cmaes]"]
    result = search.run(typed(*overrides[len(TINY):]))
    assert [s.spec for s in result.searches] == [s for s in specs for _ in range(2)]
    for s in result.searches[::2]:
        single = config.to_typed(config.compose([*overrides, "falsify=null", *s.overrides]))
        outcome = simulate.execute(single)
        rho = Robustness(single, outcome.loop, s.spec).of([outcome.result])[0]
        assert replay.agrees(rho, s.best_rho), (s.spec, rho, s.best_rho)


def test_cmaes_and_tpe_draw_their_first_random_round_from_streams_of_their_own():
    cma, tpe = (samplers.sampler(m, 3, [0, 0], 4).ask(4) for m in ("cmaes", "tpe"))
    assert not np.allclose(cma, tpe)


def test_the_noise_seed_dimension_gives_each_integer_an_equal_share_of_the_cube():
    cfg = typed("scenario=noise", "falsify.radii=[]", "falsify.noise_seed=[3,6]")
    box = Box(cfg, build_closed_loop(cfg), None)
    assert box.names == ["noise.seed"]
    V = box.values(np.array([[0.0], [0.2499], [0.25], [0.7], [0.9999], [1.0]]))
    np.testing.assert_array_equal(box.seeds(V), [3, 3, 4, 5, 6, 6])
    assert box.overrides(V[3]) == ["scenario.noise.seed=5"]


@pytest.mark.slow
def test_two_noise_seeds_give_two_robustness_values_that_replay():
    """Each seed is a loop of its own (its noise drawn at build): the search runs each point on its seed's loop,
    and the single run of the point's overrides has the search's robustness."""
    from flexlab.jobs.run import simulate

    overrides = [*TINY, "scenario=noise", "scenario.noise.std=0.05", "falsify.radii=[]", "falsify.noise_seed=[0,1]",
                 "falsify.spec=[P4]", "falsify.method=[sobol]", "falsify.budget=4", "falsify.batch=2",
                 "falsify.stop=budget"]
    cfg = config.to_typed(config.compose(overrides))
    loop = build_closed_loop(cfg)
    box, engine = Box(cfg, loop, None), Engine(cfg, loop, ["P4"])
    V = box.values(np.array([[0.2], [0.7]]))
    rho = engine.robustness("P4", *box.inputs(V), box.seeds(V))
    assert rho[0] != rho[1]
    for k in range(2):
        single = config.to_typed(config.compose([*overrides, "falsify=null", *box.overrides(V[k])]))
        outcome = simulate.execute(single)
        assert replay.agrees(Robustness(single, outcome.loop, "P4").of([outcome.result])[0], rho[k])
    found = search.run(cfg).searches[0]
    assert set(box.seeds(found.points)) == {0, 1} and len(set(found.rho)) == 2


def test_the_loop_whose_claim_is_falsified_first_has_the_highest_rate_then_the_fewest_simulations():
    def found(loop, method, rep, rho):
        return search.Search("P4", 0.2, method, rep, [0, rep], ["x0[1]"], np.zeros((len(rho), 1)), np.array(rho),
                             0.0, loop=loop)

    result = search.Result([found("nn_dsc", "uniform", 0, [0.5, 0.4, 0.3]), found("nn_dsc", "cmaes", 0, [0.2, 0.1]),
                            found("eso", "uniform", 0, [0.3, -0.1]), found("eso", "cmaes", 0, [0.2, 0.1, -0.2]),
                            found("backstepping", "uniform", 0, [0.1, -0.3]),
                            found("backstepping", "cmaes", 0, [1.0])], {}, {}, "bdf", 0.0, 1.0)
    first = report.first_falsified(arch_table(search_rows(result))).iloc[0]
    assert list(first.index) == ["spec", "radius", "nn_dsc", "eso", "backstepping", "falsified first"]
    assert first["nn_dsc"] == "not falsified, least ρ 0.1" and first["eso"] == "1 in 2 (uniform)"
    assert first["falsified first"] == "eso, backstepping"  # both in 2 simulations: a tie


def refined_search(method: str, done=(), on_round=None, **kw):
    """P3 on the r = 0.5 box: 8 simulations of ``method``, then 8 refining (stop at the budget)."""
    cfg = typed(f"falsify.method=[{method}]", "falsify.budget=16", "falsify.refine=8", "falsify.stop=budget")
    loop, specs, boxes = search.prepare(cfg)
    engine = Engine.of(cfg, loop)
    try:
        return boxes[0.5], search.search(engine, "P3", boxes[0.5], method, [0, 0], 16, 4, False, done=done,
                                         on_round=on_round, refine=8, refine_sigma=kw.get("sigma", 0.05))
    finally:
        engine.close()


@pytest.mark.parametrize("method", ["uniform", "cmaes"])
def test_a_refined_search_is_the_method_first_then_a_local_search_around_its_least_robust_point(method):
    box, (points, rho) = refined_search(method)
    cfg = typed(f"falsify.method=[{method}]", "falsify.stop=budget")  # the same method alone, budget 8
    plain = search.run(cfg).searches[0]
    np.testing.assert_array_equal(points[:8], plain.points)  # the method's part is the method's search
    np.testing.assert_array_equal(rho[:8], plain.rho)
    U = box.unit(points)
    np.testing.assert_allclose(box.values(U), points)  # unit() inverts values()
    centre = U[int(np.argmin(rho[:8]))]
    local = np.abs(U[8:] - centre).max(axis=1)
    assert local.max() < 4 * 0.05 < np.abs(U[:8] - centre).max(axis=1).mean()  # near the best, unlike the rest


def test_a_resumed_refined_search_proposes_and_finds_what_the_whole_one_did():
    """Rounds on record (the method's two and the refinement's first) are told again, not run: the resumed
    search runs only the last round and ends with the whole search's points and robustness."""
    rounds = []
    _, (points, rho) = refined_search("cmaes", on_round=lambda V, v: rounds.append((V, v)))
    assert [len(v) for _, v in rounds] == [4, 4, 4, 4]
    ran = []
    _, (again, again_rho) = refined_search("cmaes", done=rounds[:3], on_round=lambda V, v: ran.append(V))
    assert len(ran) == 1
    np.testing.assert_array_equal(again, points)
    np.testing.assert_array_equal(again_rho, rho)
    with pytest.raises(RuntimeError, match="proposed other points"):  # another step is another search
        refined_search("cmaes", done=rounds[:3], sigma=0.1)


def test_each_loop_is_prepared_once_and_searched_as_prepared(tmp_path, monkeypatch):
    """The job checks every loop's specs and box before any simulation, and the search then runs on what
    that check built: no loop's symbolic model is built twice."""
    from flexlab.jobs.base import Job
    from flexlab.jobs.falsify import loop_jobs

    prepared, real = [], search.prepare
    monkeypatch.setattr(search, "prepare", lambda cfg: prepared.append(cfg.controller.name) or real(cfg))
    extra = ["falsify.spec=[P4]", "falsify.method=[uniform]", "falsify.budget=4", "falsify.stop=budget"]
    job = Job(typed(*extra, '+falsify.loops={eso:["controller=eso"]}'), [*TINY, *extra], tmp_path,
              lambda overrides: typed(*overrides[len(TINY):]))
    loops = loop_jobs(job)
    assert prepared == ["nn_dsc", "eso"] and list(loops) == ["nn_dsc", "eso"]
    each, ready = loops["eso"]
    result = search.run(each.cfg, label="eso", prepared=ready)
    assert prepared == ["nn_dsc", "eso"]  # the search built nothing again
    again = search.run(each.cfg, label="eso")  # and what it searched is what a fresh preparation searches
    assert prepared == ["nn_dsc", "eso", "eso"]
    np.testing.assert_array_equal(result.searches[0].rho, again.searches[0].rho)


@pytest.mark.slow
def test_the_same_searches_run_on_other_loops_and_their_counterexamples_replay(tmp_path):
    done = run_flexlab(*TINY, "falsify.spec=[P4]", "falsify.method=[uniform]", "falsify.radii=[0.2]",
                       '+falsify.loops={eso:["controller=eso"]}', run_dir=tmp_path / "job", timeout=600)
    assert done.returncode == 0, done.stderr
    job = tmp_path / "job"
    table = pd.read_csv(job / "falsification.csv")
    assert list(table["loop"]) == ["nn_dsc", "eso"]
    metrics = json.loads((job / "metrics.json").read_text())
    assert [r["folder"] for r in metrics["replays"]] == ["replays/nn_dsc_P4_r0.2", "replays/eso_P4_r0.2"]
    for entry in metrics["replays"]:
        assert replay.agrees(entry["rho"], entry["rho_search"])
    assert "controller=eso" in metrics["replays"][1]["command"]
    assert "## Which scheme's claim is falsified first" in (job / "report.md").read_text()
    assert not (job / "rounds_eso.jsonl").exists()  # each loop had its journal, removed once complete
