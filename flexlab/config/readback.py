"""A run folder's ``config.yaml`` back into the validated config it was written from.

``config.yaml`` is the typed config as YAML; each section a group option
chose (plant, scenario, observer, controller, reference) is typed by the kind
that option had.  A section that names its kind (``plant.kind``,
``observer.name``, ``controller.name``, ``reference.kind``: the registry's
``key_field``) is merged onto that kind's schema, as the YAML options are, so
the same checks run as at composition: an unknown key or a wrong type names
the key.  A ``scenario`` section names its option (``sampled_1khz``), not its
kind, and the scenario schemas differ in their keys: it takes the schema with
its keys.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flexlab.config import to_typed
from flexlab.config.schema import FlexlabConfig
from flexlab.registry import PLUGINS_ENV, SECTIONS, Registry
from flexlab.registry.rules import ConfigError


def _named_schema(registry: Registry, section) -> DictConfig:
    """The schema of the kind the section names in its ``key_field``."""
    key = registry.key_field
    name = section.get(key) if isinstance(section, DictConfig) else None
    if not isinstance(name, str):
        raise ConfigError(f"{registry.group}.{key}", name,
                          "must name the section's schema; the file does not say which it has")
    if name not in registry:
        raise ConfigError(f"{registry.group}.{key}", name, f"no schema is registered under this name (a plugin's? "
                          f"name its module in {PLUGINS_ENV}, or import it first)")
    return OmegaConf.structured(registry[name].schema)


def _schema_with_keys(registry: Registry, section) -> DictConfig:
    """The registered schema whose fields are exactly the section's keys."""
    keys = set(section.keys()) if isinstance(section, DictConfig) else set()
    for cls in registry.values():
        if {f.name for f in dataclasses.fields(cls.schema)} == keys:
            return OmegaConf.structured(cls.schema)
    raise ConfigError(registry.group, sorted(keys),
                      f"matches no {registry.group} schema (keys of another flexlab version?)")


def read_config(path: Path) -> FlexlabConfig:
    """The validated config in ``path`` (a ``config.yaml`` written by :func:`flexlab.report.run_report.config_yaml`)."""
    try:
        data = OmegaConf.load(Path(path))
        schemas = {}
        for registry in SECTIONS:
            if registry.key_field:
                schemas[registry.group] = _named_schema(registry, data.get(registry.group))
            elif registry.group in data:
                schemas[registry.group] = _schema_with_keys(registry, data.get(registry.group))
        merged = OmegaConf.merge(OmegaConf.structured(FlexlabConfig), schemas, data)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or "config"
        raise ConfigError(key, None, str(err).strip().splitlines()[0]) from None
    return to_typed(merged)
