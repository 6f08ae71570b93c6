"""A run folder's ``config.yaml`` back into the validated config it was written from.

``config.yaml`` is the typed config as YAML; its ``plant``, ``controller`` and
``reference`` sections are typed by the option that was chosen, which the
file names (``plant.kind``, ``controller.name``, ``reference.kind``).  Each
is merged onto the schema registered for that name in Hydra's ConfigStore
(``<group>/<name>_schema``, as the YAML options do), so the same checks run
as at composition: an unknown key or a wrong type names the key.  A
``scenario`` section names its option (``sampled_1khz``), not its schema, and
the scenario schemas differ in their keys: it takes the schema with its keys.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flexlab.config import to_typed
from flexlab.config.schema import FlexlabConfig
from flexlab.config.validate import ConfigError

TYPED_BY = {"plant": "kind", "observer": "name", "controller": "name", "reference": "kind"}  # group -> the key naming its schema


def _schema(group: str, section) -> DictConfig:
    from hydra.core.config_store import ConfigStore

    key = TYPED_BY[group]
    name = section.get(key) if isinstance(section, DictConfig) else None
    if not isinstance(name, str):
        raise ConfigError(f"{group}.{key}", name, "must name the section's schema; the file does not say which it has")
    try:
        return ConfigStore.instance().load(f"{group}/{name}_schema.yaml").node
    except Exception:  # noqa: BLE001 - Hydra raises its own ConfigLoadError
        raise ConfigError(f"{group}.{key}", name, "no schema is registered under this name (a plugin's? name its "
                          "module in FLEXLAB_PLUGINS, or import it first)") from None


def _scenario_schema(section) -> DictConfig:
    """The scenario schema whose fields are exactly the section's keys."""
    import dataclasses

    from flexlab.config.store import GROUP_SCHEMAS

    keys = set(section.keys()) if isinstance(section, DictConfig) else set()
    for (group, _), node in GROUP_SCHEMAS.items():
        if group == "scenario" and {f.name for f in dataclasses.fields(node)} == keys:
            return OmegaConf.structured(node)
    raise ConfigError("scenario", sorted(keys), "matches no scenario schema (keys of another flexlab version?)")


def read_config(path: Path) -> FlexlabConfig:
    """The validated config in ``path`` (a ``config.yaml`` written by :func:`flexlab.report.run_report.config_yaml`)."""
    try:
        data = OmegaConf.load(Path(path))
        schemas = {group: _schema(group, data.get(group)) for group in TYPED_BY}
        if "scenario" in data:
            schemas["scenario"] = _scenario_schema(data.get("scenario"))
        merged = OmegaConf.merge(OmegaConf.structured(FlexlabConfig), schemas, data)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or "config"
        raise ConfigError(key, None, str(err).strip().splitlines()[0]) from None
    return to_typed(merged)
