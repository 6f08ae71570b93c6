"""Composition gives the paper's values; bad configs fail early and name the key."""

from __future__ import annotations

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from flexlab.config import ConfigError, compose, to_typed
from flexlab.system import resolve

from tests.support.cli import run_flexlab
from tests.support.configs import paper_config


def test_paper_experiment_composes_to_the_printed_values():
    cfg = paper_config()
    p, o, c = cfg.plant, cfg.observer, cfg.controller
    assert (p.MgL, p.I, p.J, p.K) == (5.0, 1.0, 1.0, 40.0)
    assert p.x0 == [0.0, 0.0, 0.0, 0.0]
    assert all(getattr(p.nominal, k) is None for k in ("I", "J", "K", "MgL"))
    assert o.L == [12.0, 40.0, -6.0, -32.0] and o.xhat0 == [0.0, 0.5, 0.5, 0.5]
    assert o.sign_convention == "minus_L_in_A"
    assert (c.name, c.c1, c.c2, c.c3, c.c4) == ("nn_dsc", 4.5, 3.5, 2.5, 9.0)
    assert (c.gamma2, c.gamma4, c.eta2, c.eta4) == (0.2, 0.2, 0.2, 0.2)
    assert (c.sigma2, c.sigma4, c.delta2, c.delta4) == (0.01, 0.01, 0.3, 0.3)
    assert (c.tau2, c.tau3, c.tau4) == (0.01, 3.0, 2.0)
    assert c.rbf.centres == [[float(j), float(j)] for j in range(-3, 4)]
    assert c.rbf.width == 0.5 and c.rbf.denominator == "2b2"
    assert c.W0 == [1.0] * 7 and c.theta0 == [1.0] * 7
    assert (c.eps2_0, c.eps4_0, c.nn_target) == (0.01, 0.01, "full")
    assert (cfg.reference.kind, cfg.reference.amplitude, cfg.reference.omega) == ("sine", 1.0, 1.0)
    assert (cfg.sim.T, cfg.sim.dt, cfg.metrics.final_window_s) == (20.0, 0.01, 5.0)


def test_default_options_are_the_paper_loop():
    """The default options carry the paper's values: the bare config is the paper's loop too."""
    bare, paper = to_typed(compose()), paper_config()
    for group in ("plant", "observer", "controller", "reference", "sim", "metrics", "claims"):
        assert getattr(bare, group) == getattr(paper, group), group


@pytest.mark.parametrize("override, key", [
    ("plant.I=0", "plant.I"), ("plant.J=-1", "plant.J"), ("plant.K=0", "plant.K"), ("plant.MgL=-0.1", "plant.MgL"),
    ("plant.nominal.K=-3", "plant.nominal.K"),
    ("controller.tau2=0", "controller.tau2"), ("controller.tau3=-1", "controller.tau3"),
    ("controller.tau4=0", "controller.tau4"),
    ("controller.rbf.width=0", "controller.rbf.width"),
    ("controller.gamma2=0", "controller.gamma2"), ("controller.gamma4=-0.2", "controller.gamma4"),
    ("controller.eta2=0", "controller.eta2"), ("controller.eta4=0", "controller.eta4"),
    ("controller.delta2=0", "controller.delta2"), ("controller.delta4=-1", "controller.delta4"),
    ("controller.sigma2=0", "controller.sigma2"), ("controller.c1=0", "controller.c1"),
    ("plant.K=nan", "plant.K"), ("controller.c3=inf", "controller.c3"), ("observer.L=[1.0,nan,2.0,3.0]", "observer.L[1]"),
    ("observer.L=[1.0,2.0,3.0]", "observer.L"), ("plant.x0=[0.0,0.0]", "plant.x0"),
    ("observer.xhat0=[0.0,0.5,0.5,0.5,0.5]", "observer.xhat0"),
    ("controller.W0=[1.0,1.0]", "controller.W0"), ("controller.theta0=[1.0]", "controller.theta0"),
    ("controller.rbf.centres=[[0.0,0.0],[1.0]]", "controller.rbf.centres"),
    ("controller.c1=[4.5,3.0]", "controller.c1"),  # two joints' gains for a one-joint plant
    ("controller.rbf.denominator=b3", "controller.rbf.denominator"),
    ("observer.sign_convention=sideways", "observer.sign_convention"),
    ("sim.dt=0", "sim.dt"), ("sim.T=-5", "sim.T"), ("sim.integrator=euler", "sim.integrator"),
    ("sim.dt=0.3", "sim.dt"), ("sim.dt=0.45", "sim.dt"),  # 20 s is not a whole number of steps
    ("sim.rtol=1", "sim.rtol"), ("sim.rtol=0.1", "sim.rtol"), ("sim.atol=1e-3", "sim.atol"),
    ("run.name=x/../../../escaped", "run.name"), ("run.name=..", "run.name"),
    ("metrics.final_window_s=30", "metrics.final_window_s"),
])
def test_physically_invalid_values_name_key_and_range(override, key):
    with pytest.raises(ConfigError) as err:
        resolve(paper_config(override))  # validation, then the checks that need the plant (list sizes)
    assert err.value.key == key
    message = str(err.value)
    assert message.startswith(f"{key} = ") and "must" in message


def test_nodes_and_initial_weights_must_agree():
    """W0 of the paper (7 entries) with 5 generated centres is refused, naming W0."""
    with pytest.raises(ConfigError, match=r"controller\.W0"):
        paper_config("controller.rbf.centres=null", "controller.rbf.nodes=5")
    cfg = paper_config("controller.rbf.centres=null", "controller.rbf.nodes=5", "controller.W0=null",
                       "controller.theta0=null")
    assert cfg.controller.rbf.nodes == 5


@pytest.mark.parametrize("override", ["plant.KK=40", "controller.tua2=0.1", "sim.rtoll=1e-6"])
def test_misspelled_key_fails_at_composition(override):
    with pytest.raises(ConfigCompositionException, match=override.split("=")[0].split(".")[-1]):
        paper_config(override)


def test_wrong_type_fails_at_composition():
    with pytest.raises((ConfigCompositionException, ValidationError), match="plant.K"):
        paper_config("plant.K=stiff")


@pytest.mark.slow
def test_cli_invalid_value_exits_nonzero_naming_the_key(tmp_path):
    proc = run_flexlab("+experiment=paper", "controller.tau3=0", run_dir=tmp_path)
    assert proc.returncode != 0
    assert "controller.tau3 = 0 is invalid: must be a number > 0" in proc.stderr
    assert not (tmp_path / "timeseries.parquet").exists()  # no work was done


@pytest.mark.slow
def test_cli_typo_exits_nonzero_naming_the_key(tmp_path):
    proc = run_flexlab("+experiment=paper", "controller.c5=1", run_dir=tmp_path)
    assert proc.returncode != 0
    assert "c5" in proc.stderr


def test_finite_check_covers_reference_numbers_too():
    with pytest.raises(ConfigError, match=r"reference\.amplitude"):
        paper_config("reference.amplitude=nan")


@pytest.mark.parametrize("overrides, key", [
    (["sim.T=1e9"], "sim.dt"), (["sim.dt=1e-7"], "sim.dt"),
    (["scenario=noise", "scenario.noise.std=0.1", "scenario.noise.sample_s=1e-9"], "scenario.noise.sample_s"),
])
def test_runs_beyond_the_memory_budget_are_refused_with_the_estimate(overrides, key):
    from flexlab.sim import build_closed_loop

    with pytest.raises(ConfigError) as err:
        build_closed_loop(paper_config(*overrides))
    assert err.value.key == key and "MiB" in str(err.value) and "sim.memory_budget_mib" in str(err.value)


def test_a_whole_number_of_steps_and_tight_enough_tolerances_pass():
    cfg = paper_config("sim.T=2.1", "sim.dt=0.3", "metrics.final_window_s=1", "sim.rtol=1e-4", "sim.atol=1e-6",
                       "run.name=my-run_2.a")
    assert (cfg.sim.T, cfg.sim.dt) == (2.1, 0.3)


def test_a_short_horizon_is_refused_with_both_keys_and_a_window_that_fits():
    """sim.T=3 alone (the 5-s default window does not fit): the message names the window key, sim.T and a
    value that works; the value it names is accepted."""
    with pytest.raises(ConfigError) as err:
        to_typed(compose(["+experiment=paper", "sim.T=3"]))
    message = str(err.value)
    assert "metrics.final_window_s" in message and "sim.T = 3" in message
    assert "sim.T=3 metrics.final_window_s=0.75" in message
    assert to_typed(compose(["+experiment=paper", "sim.T=3", "metrics.final_window_s=0.75"])).sim.T == 3.0
