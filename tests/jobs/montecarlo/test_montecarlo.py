"""Monte Carlo inside one job: seeded samples, streamed rows, P3's per-radius table and verdict."""

from __future__ import annotations

import dataclasses
import math
import socket
import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from flexlab import config
from flexlab.claims.claim import Verdict
from flexlab.claims.run_claims import sups_over_bounds
from flexlab.claims.semiglobal import judge_semiglobal, wilson_interval
from flexlab.jobs.montecarlo import runner, summary as mc_summary
from flexlab.jobs.montecarlo.samples import draw_samples
from flexlab.jobs.run import simulate
from flexlab.runs import runfiles
from flexlab.sim import build_closed_loop
from flexlab.sim.integrate import Simulator
from flexlab.system import resolve
from tests.support import ROOT
from tests.support.sweep import flexlab

# A bound of 50 makes the 10-rad box leave it within 2 s (with the dense-LU solver nothing diverges
# at radius 0.6, nor at 10 under the default 1e4 bound, over 2 s).
TINY_MC = ["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1", "run.publish_dir=null", "sim.divergence_bound=50",
           "montecarlo.samples=3", "montecarlo.radii=[0.01,10.0]", "montecarlo.flush_every=2"]


def typed(overrides):
    return config.to_typed(config.compose(overrides))


def one_sample_inputs(loop, sample):
    """A sample's runtime parameters and start state by the loop's own one-sample calls (the route
    runner.block_inputs must agree with)."""
    p = loop.with_params({f"plant.{name}": value for name, value in sample.params.items()})
    return p, loop.start_state(sample.x0, sample.xhat0, p)


@pytest.fixture(scope="module")
def mc_job(tmp_path_factory):
    cfg = typed([*TINY_MC, "montecarlo.workers=2"])
    folder = tmp_path_factory.mktemp("mc")
    line = runner.run_and_write(cfg, folder, progress=False)
    return cfg, runfiles.RunFolder(folder), line


def test_samples_are_seeded_per_index():
    cfg = typed(TINY_MC)
    a, b = draw_samples(cfg, *runner.starts(cfg)), draw_samples(cfg, *runner.starts(cfg))
    assert a == b and [s.index for s in a] == list(range(6))
    assert all(max(abs(v) for v in s.x0) <= 0.01 for s in a[:3])
    assert any(max(abs(v) for v in s.x0) > 0.01 for s in a[3:])
    assert all(s.xhat0 == tuple(cfg.observer.xhat0) for s in a)
    other = typed([*TINY_MC, "montecarlo.seed=1"])
    assert draw_samples(other, *runner.starts(other))[0].x0 != a[0].x0


@pytest.mark.slow
def test_rows_are_streamed_in_order_and_match_a_direct_run(mc_job):
    cfg, run, line = mc_job
    samples = pd.read_parquet(run.samples)
    assert list(samples["sample"]) == list(range(6)) and line.startswith("6 runs")
    within = (samples["sup_x"] <= 50) & (samples["sup_xhat"] <= 50) & (samples["sup_u"] <= 500)  # P3's bounds
    assert (~samples["bounded"] | ((samples["status"] == "ok") & within)).all()  # bounded: finished and within
    assert samples["bounded"][:3].all() and not samples["bounded"][3:].all()  # both kinds of row are checked
    # Independent route: the ordinary single-run pipeline with the sample's start as the config's.
    for k in (0, 4):
        row = samples.iloc[k]
        direct_cfg = dataclasses.replace(cfg, montecarlo=None,
                                         plant=dataclasses.replace(cfg.plant, x0=[row[f"x0_{i}"] for i in range(1, 5)]))
        outcome = simulate.execute(direct_cfg)
        metrics = outcome.metrics
        p3 = next(c for c in outcome.claims if c.id == "P3")
        # 'bounded' is the single run's P3 bound check: finished, and P3 not refuted
        assert row["bounded"] == (metrics["status"] == "ok" and p3.verdict is not Verdict.FAILS)
        assert metrics["status"] == row["status"]
        assert metrics["max_abs_s1"] == row["max_abs_s1"]
        assert metrics["max_abs_u"] == row["max_abs_u"]


@pytest.mark.parametrize("integrator", ["cvodes", pytest.param("bdf", marks=pytest.mark.slow)])  # bdf: seconds
def test_batch_rows_are_the_rows_of_one_simulator_run_per_sample(integrator, tmp_path):
    """The batch engine's rows (blocks of 2, threads) equal rows made from Simulator.run, sample by sample."""
    cfg = typed([*TINY_MC, f"sim.integrator={integrator}", "montecarlo.block=2", "montecarlo.threads=2",
                 "montecarlo.workers=1"])
    runner.run(cfg, tmp_path / "batch.parquet", progress=False)
    loop = build_closed_loop(cfg)
    simulator = Simulator(loop, cfg.sim)
    samples = draw_samples(cfg, *runner.starts(cfg))
    direct = pd.DataFrame([runner.sample_row(loop, cfg, s, simulator.run(*one_sample_inputs(loop, s)))
                           for s in samples])
    batch = pd.read_parquet(tmp_path / "batch.parquet")
    assert set(batch["status"]) == {"ok", "diverged"}  # both kinds of run
    pd.testing.assert_frame_equal(batch, direct)


@pytest.mark.parametrize("overrides", [["+montecarlo.params.K=[36,50]", "+montecarlo.params.MgL=[4,6]",
                                        "montecarlo.box=plant_and_observer"],
                                       ["plant=twolink", "controller=eso_twolink", "reference=sine_twolink"],
                                       ["controller=backstepping"]])
def test_a_blocks_inputs_are_each_samples_own(overrides):
    """P and X0 of a block, the start states from one mapped call, equal each sample's own, one call each."""
    cfg = typed([*TINY_MC, "montecarlo.samples=4", *overrides])
    loop = build_closed_loop(cfg)
    samples = draw_samples(cfg, *runner.starts(cfg))
    P, X0 = runner.block_inputs(loop, samples)
    one_by_one = [one_sample_inputs(loop, s) for s in samples]
    assert np.array_equal(P, np.array([p for p, _ in one_by_one]))
    assert np.array_equal(X0, np.array([x0 for _, x0 in one_by_one]))
    assert len({tuple(row) for row in X0}) == len(samples)  # the samples differ


def test_blocks_cover_the_samples_in_order_with_work_for_every_worker():
    cut = runner.blocks(list(range(10)), size=4, workers=2)
    assert [list(b) for b in cut] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]
    assert [list(b) for b in runner.blocks(list(range(6)), size=250, workers=2)] == [[0, 1, 2], [3, 4, 5]]
    assert [len(b) for b in runner.blocks(list(range(3)), size=250, workers=8)] == [1, 1, 1]


@pytest.mark.slow
def test_ray_backend_gives_the_local_table_row_by_row(mc_job, tmp_path):
    """The same job's blocks as Ray tasks on a local instance (loopback, 2 CPUs): identical rows."""
    cfg, run, _ = mc_job
    on_ray = dataclasses.replace(cfg, montecarlo=dataclasses.replace(cfg.montecarlo, backend="ray", block=2))
    runner.run(on_ray, tmp_path / "ray.parquet", progress=False)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "ray.parquet"), pd.read_parquet(run.samples))


def _refused(tmp_path, *overrides, python=("-m", "flexlab")):
    out = subprocess.run([sys.executable, *python, *TINY_MC, "montecarlo.backend=ray", *overrides,
                          f"hydra.run.dir={tmp_path / 'job'}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-3000:]
    assert not (tmp_path / "job" / runfiles.SAMPLES).exists()  # refused before any simulation
    lines = [line for line in out.stderr.splitlines() if line.startswith("flexlab:")]
    assert len(lines) == 1, out.stderr[-3000:]
    return lines[0]


@pytest.mark.slow
def test_ray_backend_without_ray_says_how_to_install_it(tmp_path):
    hide_ray = ("-c", "import sys, runpy; sys.modules['ray'] = None; sys.argv[0] = 'flexlab'; "
                "runpy.run_module('flexlab', run_name='__main__')")
    line = _refused(tmp_path, python=hide_ray)
    assert "montecarlo.backend = 'ray'" in line and "pip install 'flexlab[ray]'" in line


@pytest.mark.slow
def test_ray_backend_with_an_unreachable_address_names_it(tmp_path):
    with socket.socket() as probe:  # a loopback port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    line = _refused(tmp_path, f"montecarlo.ray_address=127.0.0.1:{port}")
    assert f"montecarlo.ray_address = '127.0.0.1:{port}'" in line and "no Ray cluster could be reached" in line


@pytest.mark.slow
def test_one_worker_gives_the_same_table(mc_job, tmp_path):
    cfg, run, _ = mc_job
    serial = dataclasses.replace(cfg, montecarlo=dataclasses.replace(cfg.montecarlo, workers=1))
    runner.run(serial, tmp_path / "serial.parquet", progress=False)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "serial.parquet"), pd.read_parquet(run.samples))


def test_per_radius_table_claim_and_report(mc_job):
    cfg, run, _ = mc_job
    samples = pd.read_parquet(run.samples)
    table = pd.read_csv(run.radius_summary)
    assert list(table["radius"]) == [0.01, 10.0] and list(table["runs"]) == [3, 3]
    for r, group in samples.groupby("radius"):
        assert table.set_index("radius").loc[r, "bounded"] == group["bounded"].sum()
    claims = runfiles.read_json(run.claims)
    assert [c["id"] for c in claims] == ["P3"]
    assert claims[0]["value"] == {"0.01": table["fraction"][0], "10.0": table["fraction"][1]}
    metrics = runfiles.read_json(run.metrics)
    assert metrics["runs"] == 6 and metrics["bounded"] == samples["bounded"].sum()
    text = run.report.read_text()
    assert "## Per radius" in text and f"## Claim P3: **{claims[0]['verdict']}**" in text
    assert (run.figures / "fraction_bounded.png").stat().st_size > 1000


def _table(runs, bounded, radii=(0.1, 0.5, 1.0)):
    return pd.DataFrame({"radius": radii, "runs": runs, "bounded": bounded,
                         "fraction": np.array(bounded) / np.array(runs)})


def test_semiglobal_verdicts():
    assert judge_semiglobal(_table([10, 10, 10], [10, 10, 10]), "ok").verdict is Verdict.HOLDS
    fails = judge_semiglobal(_table([10, 10, 10], [9, 10, 10]), "ok")
    assert fails.verdict is Verdict.FAILS and "r = 0.1 only 9/10" in fails.detail
    partial = judge_semiglobal(_table([10, 10, 10], [10, 10, 4]), "ok")
    assert partial.verdict is Verdict.INCONCLUSIVE and "up to r = 0.5" in partial.detail
    assert "at r = 1: 4/10 runs stayed bounded" in partial.detail
    gap = judge_semiglobal(_table([10, 10, 10], [10, 8, 10]), "ok")  # bounded again further out
    assert gap.verdict is Verdict.INCONCLUSIVE and "up to r = 0.1;" in gap.detail


def test_wilson_interval_known_values():
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and math.isclose(high, 0.27753, abs_tol=1e-5)
    low, high = wilson_interval(5, 10)
    assert math.isclose(low, 0.23659, abs_tol=1e-5) and math.isclose(high, 0.76341, abs_tol=1e-5)


@pytest.mark.parametrize("bounded, n", [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (17, 57), (199, 200), (5000, 10000)])
def test_wilson_interval_is_the_score_formula(bounded, n):
    """scipy's interval against Wilson's closed form (centre +- half-width, z the normal's 97.5 % point)."""
    z, f = 1.959963984540054, bounded / n
    centre = (f + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(f * (1 - f) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    low, high = wilson_interval(bounded, n)
    assert math.isclose(low, max(0.0, centre - half), abs_tol=1e-12)
    assert math.isclose(high, min(1.0, centre + half), abs_tol=1e-12)


@settings(max_examples=400, deadline=None)
@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.just(n), st.sampled_from([0, n]) | st.integers(0, n))))
def test_wilson_interval_contains_the_fraction(case):
    """Every sample count (1-500) and fraction, 0 and 1 above all (10/10 gave an upper end below 1)."""
    bounded, n = case[1], case[0]
    low, high = wilson_interval(bounded, n)
    assert 0.0 <= low <= bounded / n <= high <= 1.0


@pytest.mark.parametrize("n", [1, 10, 57, 200])
def test_fraction_figure_draws_every_sample_count(n):
    """All runs bounded, none, and some: the figure of each (the job died drawing 10 of 10)."""
    samples = pd.DataFrame({"radius": np.repeat([0.1, 0.5, 1.0], n), "status": "ok", "sup_x": 1.0, "sup_u": 1.0,
                            "bounded": np.concatenate([np.ones(n, bool), np.zeros(n, bool), np.arange(n) % 2 == 0])})
    table = mc_summary.per_radius(samples)
    assert list(table["bounded"]) == [n, 0, (n + 1) // 2]
    fig = mc_summary.fraction_figure(table)
    plt.close(fig)


def test_fraction_figure_labels_every_radius_with_its_unit():
    """On the log axis every tested radius carries its label (not only 0.1 and 1), and the axis says its unit."""
    radii = [0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
    samples = pd.DataFrame({"radius": np.repeat(radii, 4), "status": "ok", "sup_x": 1.0, "sup_u": 1.0,
                            "bounded": True})
    fig = mc_summary.fraction_figure(mc_summary.per_radius(samples))
    ax = fig.axes[0]
    fig.canvas.draw()
    assert ax.get_xscale() == "log"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.02", "0.05", "0.1", "0.2", "0.5", "1"]
    assert "rad" in ax.get_xlabel() and "rad/s" in ax.get_xlabel()
    plt.close(fig)


def test_bad_montecarlo_config_names_the_key():
    with pytest.raises(config.ConfigError, match=r"montecarlo.params = .* keys must be parameters of plant 'paper'"):
        resolve(typed([*TINY_MC, "+montecarlo.params.Q=[1,2]"]))
    with pytest.raises(config.ConfigError, match=r"montecarlo.params.K\[0\] = -1.0 is invalid: must be > 0"):
        resolve(typed([*TINY_MC, "+montecarlo.params.K=[-1,2]"]))
    with pytest.raises(config.ConfigError, match=r"montecarlo.samples = 0 is invalid: must be >= 1"):
        typed([*TINY_MC, "montecarlo.samples=0"])


def test_table_stream_appears_only_when_closed(tmp_path):
    target = tmp_path / "rows.parquet"
    with runfiles.TableStream(target, flush_every=2) as stream:
        for i in range(5):
            stream.append({"i": i, "x": float(i) / 3})
        assert not target.exists() and len(list(tmp_path.glob(".rows.parquet.*.tmp"))) == 1
    assert list(pd.read_parquet(target)["i"]) == list(range(5))
    with pytest.raises(RuntimeError):
        with runfiles.TableStream(tmp_path / "broken.parquet", flush_every=1) as stream:
            stream.append({"i": 0})
            raise RuntimeError("simulation crashed")
    assert not (tmp_path / "broken.parquet").exists() and not list(tmp_path.glob(".broken*"))


@pytest.mark.slow
def test_montecarlo_jobs_inside_a_joblib_sweep(tmp_path):
    """Nested parallelism: each sweep job (a loky worker) runs its own Monte Carlo."""
    sweep = tmp_path / "sweep"
    flexlab("-m", *[o for o in TINY_MC if not o.startswith("run.publish_dir")], "controller.c4=9,18",
            f"hydra.sweep.dir={sweep}", "hydra.callbacks.sweep_report.primary_metric=fraction_bounded",
            "hydra.callbacks.sweep_report.maximize=true", cwd=tmp_path)
    table = pd.read_csv(sweep / runfiles.SUMMARY_CSV)
    assert list(table["controller.c4"]) == [9, 18] and (table["status"] == "ok").all()
    assert (table["runs"] == 6).all() and table["claim:P3"].isin(["holds", "fails", "inconclusive"]).all()
    for num in (0, 1):
        rows = pd.read_parquet(sweep / str(num) / runfiles.SAMPLES)
        assert list(rows["sample"]) == list(range(6))
    assert "(larger is better)" in (sweep / runfiles.REPORT).read_text()


def test_a_finished_run_beyond_the_P3_bounds_is_not_bounded():
    """'Bounded' uses claims.signal_bounds, as a single run's P3 does, not only the divergence bound."""
    overrides = ["+experiment=montecarlo", "sim.T=2", "metrics.final_window_s=1", "montecarlo.samples=1",
                 "montecarlo.radii=[10.0]"]
    loose = typed([*overrides, *(f"claims.signal_bounds.{g}=1e5" for g in
                                 ("states", "estimates", "filters", "weights", "robust_terms", "lumped", "input"))])
    tight = typed([*overrides, "claims.signal_bounds.states=5"])
    sample = draw_samples(loose, *runner.starts(loose))[0]
    rows = [runner.simulate_block(c, [sample])[0] for c in (loose, tight)]
    assert rows[0]["status"] == rows[1]["status"] == "ok"
    assert rows[0]["sup_x"] == rows[1]["sup_x"] > 5
    assert rows[0]["bounded"] and not rows[1]["bounded"]


def test_p3_sups_are_each_signals_largest_finite_magnitude():
    """P3's sup-norms (one pass over all rows) against a plain loop over each signal, NaN and inf included."""
    cfg = typed(["+experiment=paper", "sim.T=2", "metrics.final_window_s=1"])
    loop = build_closed_loop(cfg)
    result = Simulator(loop, cfg.sim).run()
    result.signals["u"] = result.signals["u"].copy()
    result.signals["u"][[3, 9]] = [np.nan, -np.inf]
    unlogged = [i for i, name in enumerate(loop.state_names) if name not in result.signals]
    assert unlogged  # states read from the state matrix (the weights), the others from their signals
    result.states[:, unlogged[0]] = np.nan  # no finite value at all
    result.states[4, unlogged[1]] = np.inf
    groups, sups, _ = sups_over_bounds(result, loop.layout, cfg.claims.signal_bounds)
    for name in (n for members in groups.values() for n in members):
        values = result.signals[name] if name in result.signals else result.states[:, loop.state_names.index(name)]
        finite = values[np.isfinite(values)]
        expected = float(np.abs(finite).max()) if finite.size else math.nan
        assert sups[name] == expected or (math.isnan(expected) and math.isnan(sups[name])), name
