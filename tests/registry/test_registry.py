"""Every kind is registered the way a plugin is, and a new one needs only its own files.

A built-in plant, observer, controller, reference and scenario is one module (its class, its schema,
its rules) plus YAML options naming its schema; the registry stores each schema once and adds the
class's rules, and nothing else adds rules for it.  An integrator is one ``.py`` and, compiled, one
``.c``: ``tests/support/integrator_plugin.py`` and ``integrator_plugin.c`` register one from outside
flexlab, and the paper loop runs through it from the command line, matching CVODES.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

import flexlab.config.schema
from flexlab import config
from flexlab.registry import CONTROLLERS, INTEGRATORS, SCHEMA_SUFFIX, SECTIONS
from flexlab.registry.rules import RULES
from flexlab.sim import build_closed_loop
from flexlab.sim.cache import find_compiler
from flexlab.sim.integrate import Simulator
from flexlab.sim.native import C_DIR, NativeIntegrator

ROOT = Path(__file__).resolve().parents[2]
RUN_LEVEL = {"SearchRange", "SimConfig", "MetricsConfig", "ClaimsConfig", "RunConfig", "MonteCarloConfig", "TuneConfig",
             "FairCase", "FairConfig", "ComparisonVariant", "ComparisonConfig", "FalsifyConfig", "SemiglobalConfig",
             "FlexlabConfig"}


def builtin(registry):
    """The registry's flexlab kinds (not the plugins other tests registered)."""
    return {name: cls for name, cls in registry.items() if cls.__module__.startswith("flexlab.")}


def option_defaults(path: Path) -> list[str]:
    return [d for d in (yaml.safe_load(path.read_text()).get("defaults") or []) if isinstance(d, str)]


def test_every_built_in_kind_is_one_module_with_its_schema_and_rules():
    """Schema defined in the class's module, its key field defaulting to the kind's name, its rules only the
    class's (after the registry's check of the key field), and its schema stored once under its name."""
    for registry in SECTIONS:
        kinds = builtin(registry)
        assert kinds, registry.group
        for name, cls in kinds.items():
            assert cls.schema.__module__ == cls.__module__, (registry.group, name)
            own = 1 if registry.key_field else 0
            if registry.key_field:
                assert {f.name: f.default for f in dataclasses.fields(cls.schema)}[registry.key_field] == name
            assert RULES.get(cls.schema, [])[own:] == list(getattr(cls, "rules", [])), (registry.group, name)
        stored = {n.removesuffix(".yaml") for n in ConfigStore.instance().list(registry.group)
                  if n.removesuffix(".yaml").endswith(SCHEMA_SUFFIX)}
        assert stored == {f"{n}{SCHEMA_SUFFIX}" for n in registry}, registry.group
        for name, cls in registry.items():
            node = ConfigStore.instance().load(f"{registry.group}/{name}{SCHEMA_SUFFIX}.yaml").node
            assert OmegaConf.get_type(node) is cls.schema


def test_every_option_names_a_registered_schema_or_builds_on_an_option():
    """Each YAML option of a kind's group starts from a registered schema or from another option of its
    group, and every built-in kind has an option naming its schema; a controller's is conf/controller/<name>.yaml."""
    for registry in SECTIONS:
        folder = Path(config.CONF_DIR) / registry.group
        options = {p.stem: option_defaults(p) for p in folder.glob("*.yaml")}
        named = set()
        for option, defaults in options.items():
            first = next(d for d in defaults if d != "_self_")
            if first.endswith(SCHEMA_SUFFIX):
                assert first.removesuffix(SCHEMA_SUFFIX) in registry, (registry.group, option, first)
                named.add(first.removesuffix(SCHEMA_SUFFIX))
            else:
                assert first in options, (registry.group, option, first)
        assert set(builtin(registry)) <= named, registry.group
    for name in builtin(CONTROLLERS):
        assert option_defaults(Path(config.CONF_DIR) / "controller" / f"{name}.yaml")[0] == f"{name}{SCHEMA_SUFFIX}"


def test_config_schema_holds_only_the_run_level_sections():
    defined = {name for name, obj in vars(flexlab.config.schema).items()
               if dataclasses.is_dataclass(obj) and obj.__module__ == "flexlab.config.schema"}
    assert defined == RUN_LEVEL


def _imports(package: str) -> dict[str, set[str]]:
    """Module -> the flexlab modules it imports (anywhere in it), for every module of ``package``."""
    out = {}
    for path in (ROOT / package.replace(".", "/")).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
            elif isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
        out[path.relative_to(ROOT).as_posix()] = {n for n in names if n.startswith("flexlab")}
    return out


def test_the_registry_sits_below_the_configuration():
    """The registry imports nothing of flexlab but itself; the kinds' model layer imports no config, so the
    config package may ask the registry (and import the kinds' schemas) without a cycle."""
    for module, names in _imports("flexlab.registry").items():
        assert all(n.startswith("flexlab.registry") for n in names), (module, names)
    for module, names in _imports("flexlab.model").items():
        assert not any(n.startswith("flexlab.config") for n in names), (module, names)
    for module, names in _imports("flexlab.config").items():
        assert not any(n.startswith(("flexlab.control", "flexlab.sim")) for n in names), (module, names)


def test_import_flexlab_is_light_and_composing_registers_the_built_ins():
    script = ("import sys, flexlab\n"
              "kinds = ('flexlab.model', 'flexlab.control', 'flexlab.sim')\n"
              "light = not any(m.startswith(kinds) for m in sys.modules)\n"
              "from flexlab.config import compose\n"
              "compose(['+experiment=paper'])\n"
              "from flexlab.registry import CONTROLLERS, INTEGRATORS, PLANTS\n"
              "print(light, sorted(CONTROLLERS), sorted(PLANTS), sorted(INTEGRATORS))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split(" ", 1)[0] == "True"
    assert "['backstepping', 'eso', 'nn_dsc'] ['planar_arm', 'single_link']" in done.stdout
    assert "['adams', 'bdf', 'cvodes', 'dopri5', 'idas', 'rk4']" in done.stdout


def test_native_h_declares_only_the_signature_and_each_driver_its_own_entry():
    header = (C_DIR / "native.h").read_text()
    for name, cls in INTEGRATORS.items():
        if issubclass(cls, NativeIntegrator):
            assert cls.ENTRY not in header, name
            assert f"flexlab_driver {cls.ENTRY}" in cls.c_source().read_text() or \
                f", {cls.ENTRY};" in cls.c_source().read_text(), name


def plugin_env() -> dict[str, str]:
    return dict(os.environ, FLEXLAB_PLUGINS="tests.support.integrator_plugin",
                PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))


@pytest.mark.slow
@pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
def test_a_new_integrator_is_one_py_and_one_c_and_runs_the_paper_loop(tmp_path):
    """The plugin's Heun–Euler 2(1) runs the paper loop from the command line; every logged signal matches
    CVODES at rtol 1e-11 within 5e-6 of its scale (the method's global error there is ~3 rtol)."""
    tolerances = ["sim.rtol=1e-7", "sim.atol=1e-9"]
    done = subprocess.run([sys.executable, "-m", "flexlab", "+experiment=paper", "sim.integrator=heun_euler",
                           *tolerances, "run.figures=false", f"hydra.run.dir={tmp_path / 'run'}"],
                          cwd=tmp_path, env=plugin_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    frame = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    cfg = config.to_typed(config.compose(["+experiment=paper", "sim.rtol=1e-11", "sim.atol=1e-13"]))
    reference = Simulator(build_closed_loop(cfg), cfg.sim).run()
    np.testing.assert_allclose(frame["t"], reference.t, rtol=0, atol=1e-12)
    assert set(reference.signals) <= set(frame.columns)
    for name, expected in reference.signals.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(frame[name].to_numpy() - expected)) <= 5e-6 * scale, name
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "ok"


@pytest.mark.slow
def test_the_configuration_names_a_new_integrator_from_the_registry():
    """The messages list the plugin's integrator with flexlab's, and its facts (compiled) are its class's."""
    script = ("from flexlab import config\n"
              "from flexlab.config.errors import one_line\n"
              "from flexlab.registry import load_plugins\n"
              "load_plugins()\n"
              "for o in (['sim.integrator=nope'], ['sim.integrator=heun_euler', 'sim.compile=never']):\n"
              "    try:\n"
              "        config.to_typed(config.compose(['+experiment=paper', *o]))\n"
              "        print('accepted')\n"
              "    except Exception as err:\n"
              "        print(one_line(err))\n")
    done = subprocess.run([sys.executable, "-c", script], env=plugin_env(), capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    unknown, uncompiled = done.stdout.strip().splitlines()
    assert unknown == ("sim.integrator = 'nope' is invalid: must be one of "
                       "['adams', 'bdf', 'cvodes', 'dopri5', 'heun_euler', 'idas']")
    assert uncompiled.startswith("sim.compile = 'never' is invalid: must be 'auto' with sim.integrator = "
                                 "adams, bdf, dopri5 or heun_euler")
    assert "heun_euler" not in INTEGRATORS  # this process never imported the plugin
