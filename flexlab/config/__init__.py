"""Configuration: the run-level schemas, composition and validation.

The sections of the run (sim, metrics, claims, run and the job sections) are
:mod:`flexlab.config.schema`; the sections a group option chooses (plant,
scenario, observer, controller, reference) are the schemas of the registered
kinds (:mod:`flexlab.registry`), which :func:`compose` registers before Hydra
composes and :func:`to_typed` validates.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flexlab.config import booleans
from flexlab.config.location import conf_dir
from flexlab.config.schema import FlexlabConfig
from flexlab.config.store import register
from flexlab.config.validate import validate
from flexlab.registry import load_builtins
from flexlab.registry.rules import ConfigError

CONF_DIR: Path = conf_dir()  # conf/ of the source tree, or the installed package flexlab.conf

register()
booleans.install()


def to_typed(cfg: DictConfig) -> FlexlabConfig:
    """Hydra's composed config -> validated dataclasses (no Hydra below this).

    A value missing or of the wrong type, and a key no schema has (``+plant.typo=1``
    would otherwise be dropped in silence), raise :class:`ConfigError` naming the key.
    """
    cfg = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"]) if "hydra" in cfg else cfg
    try:
        typed = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or "config"
        raise ConfigError(key, "???" if type(err).__name__ == "MissingMandatoryValue" else None, _omegaconf_reason(err)) from None
    _refuse_unknown_keys(cfg, typed, "")
    return validate(typed)


def _omegaconf_reason(err: OmegaConfBaseException) -> str:
    """OmegaConf's message, first line only, without its own key prefix."""
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    if type(err).__name__ == "MissingMandatoryValue":
        return "has no value: the chosen option does not set it (set it on the command line or in the option)"
    return text


def _refuse_unknown_keys(node: DictConfig, typed, prefix: str) -> None:
    """Every key of the composed config must be a field of its schema (recursively)."""
    if not dataclasses.is_dataclass(typed):
        return
    fields = {f.name for f in dataclasses.fields(typed)}
    for key in node.keys():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in fields:
            raise ConfigError(full, node[key], f"is not a key of {type(typed).__name__}; "
                              f"the keys are {sorted(fields)}")
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_none():
            _refuse_unknown_keys(child, getattr(typed, key), full)


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose flexlab's ``config.yaml`` (in :data:`CONF_DIR`) with overrides, as ``python -m flexlab`` would.

    The built-in kinds are registered first: their schemas are what the options' defaults name."""
    load_builtins()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


__all__ = ["CONF_DIR", "ConfigError", "FlexlabConfig", "compose", "to_typed", "validate"]
