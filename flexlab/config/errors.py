"""Configuration errors as one line: what Hydra, OmegaConf and YAML raise, said with the key and what is allowed.

Hydra prints a composition error over several lines (and a hint about
HYDRA_FULL_ERROR); a user who typed ``plant=foo`` or
``controller=eso controller.c1=3`` needs one line that names the key and
the choices.  :func:`one_line` turns every configuration error into that
line, or returns None for an exception that is not about the configuration.
A launcher whose optional plugin is missing (``hydra/launcher=slurm`` without
hydra-submitit-launcher) names the extra that installs it.
"""

from __future__ import annotations

import dataclasses
import re

import yaml
from hydra.core.config_store import ConfigStore
from hydra.errors import ConfigCompositionException, MissingConfigException, OverrideParseException
from omegaconf.errors import OmegaConfBaseException

from flexlab.registry import PLUGIN_GROUP, PLUGINS_ENV, SCHEMA_SUFFIX
from flexlab.registry.rules import ConfigError

LAUNCHER_GROUP = "hydra/launcher"
# Launcher configs that come with an optional Hydra plugin -> (flexlab's extra, the plugin's distribution).
# flexlab's slurm option (conf/hydra/launcher/) builds on submitit_slurm; ray_* are flexlab's own launcher,
# which says itself when Ray is missing (hydra_plugins.flexlab_launch.ray_launcher).
LAUNCHER_EXTRAS = {"submitit_slurm": ("slurm", "hydra-submitit-launcher"),
                   "submitit_local": ("slurm", "hydra-submitit-launcher")}


def _missing_launcher(err, name: str) -> str:
    """A launcher whose Hydra plugin is not installed: which extra brings it."""
    extra, plugin = LAUNCHER_EXTRAS[name]
    chosen = re.search(rf"In '{LAUNCHER_GROUP}/([^']+)'", str(err))
    via = f" (it builds on {name})" if chosen and chosen.group(1) != name else ""
    option = chosen.group(1) if chosen else name
    return (f"{LAUNCHER_GROUP}={option}{via} needs the launcher plugin {plugin}, which is not installed: "
            f"pip install 'flexlab[{extra}]'")


def _missing_option(err) -> str:
    group, _, name = str(err.missing_cfg_file).rpartition("/")
    if group == LAUNCHER_GROUP and name in LAUNCHER_EXTRAS:
        return _missing_launcher(err, name)
    if not group:
        return f"no config named {name!r}"
    if name.endswith(SCHEMA_SUFFIX):
        return _missing_schema(group, name)
    options = [o for o in (err.options or []) if not o.endswith(SCHEMA_SUFFIX)]
    what = "experiment" if group == "experiment" else f"option of '{group}'"
    prefix = "+" if group == "experiment" else ""
    return f"{prefix}{group}={name}: no such {what}; the choices are: {', '.join(options) or '(none)'}"


def _missing_schema(group: str, name: str) -> str:
    """An option whose defaults name a schema nobody stored: the module that registers it was not imported."""
    try:
        stored = sorted(n.removesuffix(".yaml") for n in ConfigStore.instance().list(group))
    except OSError:  # no schema stored in this group at all
        stored = []
    return (f"{group}={name}: no schema {name!r} is registered (registered: {', '.join(stored) or 'none'}); "
            f"it is stored by the module that registers the {group} {name.removesuffix(SCHEMA_SUFFIX)!r}: "
            f"name that module in {PLUGINS_ENV} (or as an entry point of {PLUGIN_GROUP})")


def _omegaconf(err) -> str:
    key = getattr(err, "full_key", None) or getattr(err, "key", None) or "config"
    schema = getattr(err, "object_type", None)
    kind = type(err).__name__
    if kind in ("ConfigAttributeError", "ConfigKeyError") and schema is not None and dataclasses.is_dataclass(schema):
        keys = sorted(f.name for f in dataclasses.fields(schema))
        owner = f" (option '{getattr(schema, 'name', '')}')" if isinstance(getattr(schema, "name", None), str) else ""
        return f"{key} is not a key of {schema.__name__}{owner}; its keys are: {', '.join(keys)}"
    message = str(getattr(err, "msg", "") or err).strip().splitlines()[0]
    return f"{key}: {message}"


def _yaml(err) -> str:
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    where = f"{mark.name}:{mark.line + 1}:{mark.column + 1}" if mark is not None else "YAML"
    problem = getattr(err, "problem", None) or str(err).strip().splitlines()[-1]
    context = getattr(err, "context", None)
    return f"{where}: {problem}" + (f" ({context})" if context else "")


def one_line(err: BaseException) -> str | None:
    """The configuration error ``err`` in one line, or None if it is not one."""
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, ConfigError):
            return str(err)
        if isinstance(err, MissingConfigException):
            return _missing_option(err)
        if isinstance(err, OverrideParseException):
            return f"override {err.override!r} cannot be parsed: {str(err.message).splitlines()[0]}"
        if isinstance(err, yaml.MarkedYAMLError):
            return _yaml(err)
        if isinstance(err, OmegaConfBaseException):
            return _omegaconf(err)
        if isinstance(err, ConfigCompositionException):
            cause = err.__cause__ or err.__context__
            if cause is None:
                return str(err).strip().splitlines()[0]
            err = cause
            continue
        err = err.__cause__
    return None
