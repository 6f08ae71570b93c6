"""Any experiment × any option: the typed config holds the chosen option's values, or the pair is refused.

An experiment may change values of a group only where its file says so (its
documented deltas); everywhere else the chosen option's own values must reach
the typed config.  A pair that cannot work is refused by one ConfigError from
the combination checks (:func:`flexlab.system.resolve`), never by a crash or a
silent override.
"""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import sys

import pytest
import yaml

from flexlab import config
from flexlab.config import ConfigError
from flexlab.config.errors import one_line
from flexlab.system import resolve
from tests.support import ROOT

CONF = ROOT / "conf"
GROUPS = ("plant", "scenario", "observer", "controller", "reference")
EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
OPTIONS = {g: sorted(p.stem for p in (CONF / g).glob("*.yaml")) for g in GROUPS}


def _experiment_file(name: str) -> dict:
    return yaml.safe_load((CONF / "experiment" / f"{name}.yaml").read_text()) or {}


def documented_deltas(experiment: str, group: str) -> set[str]:
    """Dotted keys under ``group`` that the experiment (or an experiment it builds on) sets itself."""
    tree = _experiment_file(experiment)
    keys: set[str] = set()
    for entry in tree.get("defaults", []):
        if isinstance(entry, str) and entry not in ("_self_",) and (CONF / "experiment" / f"{entry}.yaml").exists():
            keys |= documented_deltas(entry, group)

    def walk(node, prefix):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}")
        else:
            keys.add(prefix)

    if isinstance(tree.get(group), dict):
        walk(tree[group], group)
    return keys


def _flatten(node, prefix: str) -> dict:
    if dataclasses.is_dataclass(node):
        out = {}
        for f in dataclasses.fields(node):
            out.update(_flatten(getattr(node, f.name), f"{prefix}.{f.name}"))
        return out
    return {prefix: node}


@functools.lru_cache(maxsize=None)
def _option_values(group: str, option: str) -> dict:
    """The option's own values: composed with nothing else chosen in its group."""
    return _flatten(getattr(config.to_typed(config.compose([f"{group}={option}"])), group), group)


@pytest.mark.slow
def test_every_group_has_options_and_every_experiment_composes_alone():
    assert all(OPTIONS[g] for g in GROUPS) and "paper" in EXPERIMENTS
    for name in EXPERIMENTS:
        resolve(config.to_typed(config.compose([f"+experiment={name}"])))


def all_deltas(experiment: str) -> set[str]:
    """Every dotted key the experiment file (or one it builds on) sets, in any section."""
    return {k for section in ("plant", "scenario", "observer", "controller", "reference", "sim", "claims",
                              "comparison", "montecarlo", "metrics", "tune", "fair")
            for k in documented_deltas(experiment, section)}


@pytest.mark.slow
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_chosen_options_keep_their_values_or_are_refused(experiment):
    """A pair is refused (one line) by a combination check (resolve), or at composition because the
    experiment states a key of its own that the chosen option does not have (e.g. the single link's
    plant.nominal.K on an arm); everything composed keeps the option's values."""
    refused, kept = [], 0
    own = all_deltas(experiment)
    for group in GROUPS:
        deltas = documented_deltas(experiment, group)
        for option in OPTIONS[group]:
            try:
                typed = config.to_typed(config.compose([f"+experiment={experiment}", f"{group}={option}"]))
            except Exception as err:  # noqa: BLE001 - composition: only for a key the experiment states itself
                line = one_line(err)
                assert line is not None and any(k in line for k in own), f"{experiment} × {group}={option}: {err}"
                refused.append((group, option, line))
                continue
            try:
                resolve(typed)
            except ConfigError as err:  # a combination check: the pair does not fit
                refused.append((group, option, str(err)))
                continue
            got = _flatten(getattr(typed, group), group)
            for key, value in _option_values(group, option).items():
                if key not in deltas and not any(key.startswith(d + ".") for d in deltas):
                    assert got[key] == value, f"{experiment} × {group}={option}: {key} = {got[key]!r}, option says {value!r}"
            kept += 1
    assert kept > 0
    for group, option, message in refused:  # a refusal names the key, on the chosen option's side or the experiment's
        assert option in message or group in message or any(k in message for k in own), message


def test_swapping_a_group_of_the_paper_experiment_runs_the_chosen_values():
    quanser = config.to_typed(config.compose(["+experiment=paper", "plant=quanser_rotflex"]))
    assert (quanser.plant.name, quanser.plant.K, quanser.plant.I) == ("quanser_rotflex", 1.514, 0.0043)
    eso = config.to_typed(config.compose(["+experiment=paper", "controller=eso"]))
    assert (eso.controller.name, eso.controller.omega0, eso.controller.omegac) == ("eso", 40.0, 6.0)
    bs = config.to_typed(config.compose(["+experiment=paper", "controller=backstepping", "controller.feedback=observer"]))
    assert resolve(bs).estimator == "luenberger" and bs.controller.k1 == 4.0


@pytest.mark.parametrize("ablation", [e for e in EXPERIMENTS if e.startswith("ablate_") and e != "ablate_controllers"])
def test_an_ablation_sweep_of_nn_dsc_gains_is_refused_for_another_controller(ablation):
    """The sweep's axes are NN-DSC keys (or observer keys, valid for any controller using it)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    params = _experiment_file(ablation)["hydra"]["sweeper"]["params"]
    arguments = [f"{k}={v}" for k, v in params.items()]
    first_job = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(arguments), None)[0][0]
    overrides = [f"+experiment={ablation}", "controller=eso", *first_job]
    if all(o.startswith(("observer.", "plant.")) for o in first_job):
        resolve(config.to_typed(config.compose(overrides)))  # applies to the ESO loop's plant: composes
        return
    with pytest.raises(Exception) as err:
        config.to_typed(config.compose(overrides))
    assert "is not a key of ESOConfig (option 'eso')" in one_line(err.value)


@pytest.mark.slow
def test_cli_run_with_a_swapped_plant_writes_the_values_it_simulated(tmp_path):
    run = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=paper", "plant=quanser_rotflex", "sim.T=1",
                           "metrics.final_window_s=0.5", "run.figures=false", "run.publish_dir=null",
                           f"hydra.run.dir={run}"], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["plant"]["name"] == "quanser_rotflex" and saved["plant"]["K"] == 1.514
    report = (run / "report.md").read_text()
    assert "| K | 1.514 | 1.514 | N m/rad |" in report and "Plant `quanser_rotflex`" in report
