"""Registries of plant kinds and controllers: the one place that maps a config name to its code.

A plant kind or a controller is a class with a ``schema`` (its config
dataclass) and a name (``kind`` for plants, ``name`` for controllers).
Registering it stores the schema in Hydra's ConfigStore as
``<group>/<name>_schema`` (so a YAML option can list it first in its defaults)
and adds its validation rules, so a user's package or a test adds one without
editing flexlab::

    @register_controller
    class PDGravity(Controller):
        name = "pd_gravity"
        schema = PDGravityConfig
        ...

plus one YAML option in a config folder on Hydra's search path.  For the
command line, name the module that registers them in ``FLEXLAB_PLUGINS``
(comma-separated) or as an entry point of the group ``flexlab.plugins``:
:func:`load_plugins` imports them before the configuration is composed.
"""

from __future__ import annotations

import importlib
import os
from importlib import metadata
from typing import Any

from hydra.core.config_store import ConfigStore

from flexlab.config.validate import RULES, ConfigError


class Registry(dict):
    """name -> class, for one config group; names come from the attribute ``key`` of each class."""

    def __init__(self, group: str, key: str):
        super().__init__()
        self.group, self.key = group, key

    def register(self, cls: type) -> type:
        name = getattr(cls, self.key)
        if not name:
            raise ValueError(f"{cls.__name__} has no {self.key}")
        held = self.get(name)
        if held is not None and held is not cls and held.__qualname__ != cls.__qualname__:
            raise ValueError(f"{self.group} {self.key} {name!r} is already registered by {held.__qualname__}")
        self[name] = cls
        ConfigStore.instance().store(group=self.group, name=f"{name}_schema", node=cls.schema)
        rules = getattr(cls, "rules", None)
        if rules:
            RULES.setdefault(cls.schema, list(rules))
        return cls

    def lookup(self, name: str, config_key: str) -> type:
        """The class registered as ``name``; a ConfigError naming ``config_key`` and the choices otherwise."""
        try:
            return self[name]
        except KeyError:
            raise ConfigError(config_key, name, f"must be one of {sorted(self)}") from None

    def for_schema(self, node: Any) -> type:
        """The class whose schema ``node`` is an instance of."""
        for cls in self.values():
            if type(node) is cls.schema:
                return cls
        raise ConfigError(f"{self.group}", type(node).__name__, f"no {self.group} is registered for this schema")


PLANTS = Registry("plant", "kind")
CONTROLLERS = Registry("controller", "name")

register_plant = PLANTS.register
register_controller = CONTROLLERS.register


PLUGINS_ENV = "FLEXLAB_PLUGINS"
PLUGIN_GROUP = "flexlab.plugins"


def load_plugins() -> list[str]:
    """Import the modules that register user plants and controllers; their names.

    Importing runs each module's code, whatever it is: these are trusted as code (docs/extending.md,
    "Who can make flexlab run code")."""
    names = [n.strip() for n in os.environ.get(PLUGINS_ENV, "").split(",") if n.strip()]
    for name in names:
        importlib.import_module(name)
    loaded = list(names)
    for entry in metadata.entry_points(group=PLUGIN_GROUP):
        entry.load()
        loaded.append(entry.value)
    return loaded
