"""Budgets before work: a size-driving key whose least cost exceeds its budget is refused, naming the key,
the estimate and the budget; the same job within a raised budget is accepted."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra_plugins.flexlab_launch import PlannedSweeper
from omegaconf import OmegaConf

from flexlab.config import ConfigError, compose, to_typed
from flexlab.jobs.sweep import plan
from flexlab.registry.budget import SAMPLE_FLOOR_S, SIMULATION_FLOOR_S, SWEEP_JOB_FLOOR_S
from tests.support import ROOT
from tests.support.cli import run_flexlab
from tests.support.configs import paper_config

SHORT = ("sim.T=2", "metrics.final_window_s=1")


def typed(experiment: str, *overrides: str):
    return to_typed(compose([f"+experiment={experiment}", *overrides]))


@pytest.mark.parametrize("experiment, overrides, key, budget", [
    ("paper", [*SHORT, "scenario=sampled", "scenario.rate_hz=1e9"], "scenario.rate_hz", "run.time_budget_s = 3600"),
    ("montecarlo", ["montecarlo.samples=1000000000"], "montecarlo.samples", "sim.memory_budget_mib = 2048"),
    ("montecarlo", ["montecarlo.samples=10000000", "sim.memory_budget_mib=1e9"], "montecarlo.samples",
     "run.time_budget_s = 3600"),
    ("montecarlo", ["montecarlo.workers=1000"], "montecarlo.workers", "sim.memory_budget_mib = 2048"),
    ("tune", ["tune.trials=100000000"], "tune.trials", "run.time_budget_s = 3600"),
    ("fair_comparison", ["fair.trials=100000000"], "fair.trials", "run.time_budget_s = 3600"),
    ("falsify", ["falsify.budget=100000000"], "falsify.budget", "run.time_budget_s = 3600"),
    ("semiglobal", ["semiglobal.outer_trials=100000000"], "semiglobal.outer_trials", "run.time_budget_s = 3600"),
])
def test_a_size_beyond_its_budget_is_refused_with_key_estimate_and_budget(experiment, overrides, key, budget):
    with pytest.raises(ConfigError) as err:
        typed(experiment, *overrides)
    line = str(err.value)
    assert err.value.key == key and budget in line and "needs at least" in line and "\n" not in line


def test_the_sampled_estimate_is_samples_times_the_floor_and_a_raised_budget_runs():
    # 1 MHz over 2 s: 2e6 samples, at least 20 s; refused below that, accepted above.
    at_least = 2e6 * SAMPLE_FLOOR_S
    with pytest.raises(ConfigError, match=f"needs at least {at_least:.3g} s for 2e\\+06 controller samples"):
        paper_config(*SHORT, "scenario=sampled", "scenario.rate_hz=1e6", f"run.time_budget_s={at_least * 0.9}")
    cfg = paper_config(*SHORT, "scenario=sampled", "scenario.rate_hz=1e6", f"run.time_budget_s={at_least * 1.1}")
    assert cfg.scenario.rate_hz == 1e6


def test_the_montecarlo_budget_counts_every_radius():
    cfg = typed("montecarlo")
    per_radius = int(cfg.run.time_budget_s / SIMULATION_FLOOR_S / len(cfg.montecarlo.radii))
    typed("montecarlo", f"montecarlo.samples={per_radius - 1}", "sim.memory_budget_mib=1e9")
    with pytest.raises(ConfigError, match="run.time_budget_s"):
        typed("montecarlo", f"montecarlo.samples={per_radius + 1}", "sim.memory_budget_mib=1e9")


@pytest.mark.slow
def test_the_default_experiments_keep_their_budgets():
    for experiment in ("paper", "montecarlo", "tune", "fair_comparison"):
        typed(experiment)  # raises if a shipped experiment were refused


def test_the_budget_must_be_positive():
    with pytest.raises(ConfigError) as err:
        paper_config("run.time_budget_s=0")
    assert err.value.key == "run.time_budget_s"


def _overrides(*args: str):
    return OverridesParser.create().parse_overrides(list(args))


def test_a_sweep_is_sized_without_listing_its_jobs():
    # 1e9 values would take minutes and gigabytes to list; counting them is arithmetic.
    sweep = _overrides("controller.c1=range(0,1000000000)", "controller.c2=1,2", "sim.T=2")
    assert [plan.sweep_length(o) for o in sweep] == [10**9, 2, 1]
    with pytest.raises(ConfigError) as err:
        plan.check_size(sweep, 3600.0)
    assert err.value.key == "controller.c1" and "2e+09 sweep jobs (1000000000 × 2)" in str(err.value)
    assert plan.sweep_length(_overrides("x=range(0,1,0.25)")[0]) == len([0, 0.25, 0.5, 0.75])


def test_a_sweep_within_its_budget_passes():
    jobs = int(3600 / SWEEP_JOB_FLOOR_S)
    plan.check_size(_overrides(f"controller.c1=range(0,{jobs})"), 3600.0)
    with pytest.raises(ConfigError):
        plan.check_size(_overrides(f"controller.c1=range(0,{jobs + 1})"), 3600.0)


@pytest.mark.slow
def test_from_the_command_line_a_refusal_is_one_line_before_any_work(tmp_path):
    sweep = subprocess.run([sys.executable, "-m", "flexlab", "-m", "+experiment=paper", *SHORT,
                            "controller.c1=range(0,1000000000)", "controller.c2=1,2",
                            f"hydra.sweep.dir={tmp_path / 'sweep'}"], cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
    assert sweep.returncode == 2 and sweep.stderr == (
        "flexlab: invalid configuration: controller.c1 = 'range(0,1000000000)' is invalid: needs at least 1e+08 s "
        "for 2e+09 sweep jobs (1000000000 × 2) (at least 0.05 s each), beyond run.time_budget_s = 3600 (raise it "
        "to run anyway)\n")
    assert not (tmp_path / "sweep").exists()
    # The run would take hours: refused, it ends within run_flexlab's timeout.
    run = run_flexlab("+experiment=paper", *SHORT, "scenario=sampled", "scenario.rate_hz=1e9", run_dir=tmp_path / "run")
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "scenario.rate_hz" in run.stderr


@pytest.mark.parametrize("size", [0, -1, 2.5, True])
def test_a_batch_size_that_is_not_a_positive_whole_number_is_refused_by_key(size):
    # Hydra's basic sweeper checks it with a bare assert: a traceback without the key.
    # Called on a stand-in: Hydra's plugin scan reloads the basic sweeper, which then refuses an instance.
    sweeper = SimpleNamespace(config=OmegaConf.create({"run": {"time_budget_s": 3600}}))
    with pytest.raises(ConfigError) as err:
        PlannedSweeper.split_arguments(sweeper, _overrides("controller.c1=1,2"), size)
    assert err.value.key == "hydra.sweeper.max_batch_size"
    batches = PlannedSweeper.split_arguments(sweeper, _overrides("controller.c1=1,2,3"), 2)
    assert [len(batch) for batch in batches] == [2, 1]
