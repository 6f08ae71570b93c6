"""Registries of every kind a config names: the one place that maps a config name to its code.

A kind is a class that names itself and, for a config group, carries its
config dataclass (``schema``) and its validation ``rules``:

=============  ==================  ===========================  ===============================
registry       decorator           name attribute (config key)  the class derives from
=============  ==================  ===========================  ===============================
PLANTS         register_plant      ``kind`` (plant.kind)        flexlab.model.plant.PlantModel
OBSERVERS      register_observer   ``name`` (observer.name)     flexlab.model.observer.LuenbergerObserver
CONTROLLERS    register_controller ``name`` (controller.name)   flexlab.control.base.Controller
REFERENCES     register_reference  ``kind`` (reference.kind)    flexlab.model.reference.ReferenceKind
SCENARIOS      register_scenario   ``name`` (its schema)        flexlab.model.scenario.Scenario
INTEGRATORS    register_integrator ``NAME`` (sim.integrator)    flexlab.sim.integrator.Integrator
=============  ==================  ===========================  ===============================

Registering a kind of a config group stores its schema in Hydra's ConfigStore
as ``<group>/<name>_schema`` (so a YAML option lists it first in its defaults)
and adds its rules (:mod:`flexlab.registry.rules`).  flexlab's own kinds
register exactly as a user's do, from their own modules::

    @register_controller
    class PDGravity(Controller):
        name = "pd_gravity"
        schema = PDGravityConfig
        rules = [positive("kp")]
        ...

plus one YAML option in a config folder on Hydra's search path.

The built-in kinds are every module of :data:`BUILTIN_PACKAGES`, imported by
:func:`load_builtins` the first time a registry is read (or a configuration is
composed), so a new built-in module registers without being listed anywhere
and ``import flexlab`` stays light.  A user's modules are named in
``FLEXLAB_PLUGINS`` (comma-separated) or as entry points of the group
``flexlab.plugins``; :func:`load_plugins` imports them.

This package sits below the configuration: it imports nothing of flexlab but
its :mod:`~flexlab.registry.rules` (and the budgets a kind's check may ask,
:mod:`~flexlab.registry.budget`, build on those rules); the kinds import it, and
:mod:`flexlab.config` composes and validates by asking it.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import pkgutil
import sys
from collections.abc import Mapping
from importlib import metadata
from typing import Any, Callable, Iterator

from hydra.core.config_store import ConfigStore

from flexlab.registry.rules import ConfigError, Rule, add_rules

BUILTIN_PACKAGES = ("flexlab.model", "flexlab.control", "flexlab.sim")  # every module of these may register kinds
SCHEMA_SUFFIX = "_schema"  # a kind's schema in the ConfigStore: <group>/<name>_schema
PLUGINS_ENV = "FLEXLAB_PLUGINS"
PLUGIN_GROUP = "flexlab.plugins"

_builtins = "unloaded"  # -> "loading" -> "loaded"


def load_builtins() -> None:
    """Import every module of :data:`BUILTIN_PACKAGES` once, so flexlab's own kinds are registered.

    Why a scan and not a list: adding a built-in kind is then its module (and its YAML option) alone.
    A registry read while the modules import (a module that reads one at import) sees what is
    registered so far instead of starting the scan again.
    """
    global _builtins
    if _builtins != "unloaded":
        return
    _builtins = "loading"
    try:
        for package in BUILTIN_PACKAGES:
            path = importlib.import_module(package).__path__
            for module in pkgutil.iter_modules(path, f"{package}."):
                if not module.ispkg:
                    importlib.import_module(module.name)
    except BaseException:
        _builtins = "unloaded"
        raise
    _builtins = "loaded"


class PluginError(Exception):
    """A user's module named in ``FLEXLAB_PLUGINS`` or as an entry point cannot be imported: one line
    naming the module, where it was named and why (the environment's fault, exit status 2)."""


_plugins: dict[str, str] = {}  # module name -> where it was named (FLEXLAB_PLUGINS, or the entry point)


def load_plugins() -> list[str]:
    """Register the built-in kinds, then import the user's modules; the names of the user's modules.

    Importing runs each module's code, whatever it is: these are trusted as code (docs/extending.md,
    "Who can make flexlab run code").  A module that cannot be imported (not found, or its code raised)
    is a :class:`PluginError`."""
    load_builtins()
    names = [n.strip() for n in os.environ.get(PLUGINS_ENV, "").split(",") if n.strip()]
    for name in names:
        _import(name, PLUGINS_ENV, lambda n=name: importlib.import_module(n))
    loaded = list(names)
    for entry in metadata.entry_points(group=PLUGIN_GROUP):
        _import(entry.module, f"the entry point {entry.name!r} of {PLUGIN_GROUP}", entry.load)
        loaded.append(entry.value)
    return loaded


def _import(module: str, named_in: str, load: Callable[[], Any]) -> None:
    try:
        load()
    except Exception as err:  # noqa: BLE001 - whatever the user's module raised, said in one line
        text = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise PluginError(f"{named_in} names the module {module!r}, which cannot be imported: "
                          f"{type(err).__name__}{': ' + text if text else ''}") from None
    _plugins.setdefault(module, named_in)


def loaded_plugins() -> list[dict[str, Any]]:
    """The user's modules this process imported: module, where it was named, its file and that file's sha256
    (None for a module without a file), for provenance: they are code the result depends on."""
    records = []
    for module, named_in in _plugins.items():
        path = getattr(sys.modules.get(module), "__file__", None)
        digest = None
        if path:
            try:
                with open(path, "rb") as handle:
                    digest = hashlib.sha256(handle.read()).hexdigest()
            except OSError:
                digest = None
        records.append({"module": module, "named_in": named_in, "file": path, "sha256": digest})
    return records


class Registry(Mapping):
    """name -> class, for one config group; each class names itself in its attribute ``key``.

    ``key_field``: the schema field that holds the name (``plant.kind``), checked to be the name of the
    schema's kind, so a section never claims another kind than its schema's; None when the section
    does not name its kind (a scenario's ``name`` is the option's).  ``schemas``: whether the kinds
    carry a config schema (integrators are chosen by name only).  Reading the registry registers the
    built-in kinds first (:func:`load_builtins`).
    """

    def __init__(self, group: str, key: str, key_field: str | None = None, schemas: bool = True):
        self.group, self.key, self.key_field, self.schemas = group, key, key_field, schemas
        self._classes: dict[str, type] = {}

    def register(self, cls: type) -> type:
        """Add ``cls`` under its name; store its schema as ``<group>/<name>_schema`` and add its rules."""
        name = getattr(cls, self.key, None)
        if not name:
            raise ValueError(f"{cls.__name__} has no {self.key}")
        held = self._classes.get(name)
        if held is cls:
            return cls
        if held is not None and held is not cls and held.__qualname__ != cls.__qualname__:
            raise ValueError(f"{self.group} {self.key} {name!r} is already registered by {held.__qualname__}")
        self._classes[name] = cls
        if self.schemas:
            ConfigStore.instance().store(group=self.group, name=f"{name}{SCHEMA_SUFFIX}", node=cls.schema)
            own = [self._names_itself(name, cls.schema)] if self.key_field else []
            add_rules(cls.schema, [*own, *getattr(cls, "rules", ())])
        return cls

    def _names_itself(self, name: str, schema: type) -> Rule:
        """The rule that the section's ``key_field`` is the name its schema is registered under."""
        return Rule(self.key_field, lambda v, _: v == name,
                    f"must be {name!r}: the section has the schema {schema.__name__} of {self.group} {self.key} "
                    f"{name!r} (choose another {self.group} option to change it)")

    def __getitem__(self, name: str) -> type:
        load_builtins()
        return self._classes[name]

    def __iter__(self) -> Iterator[str]:
        load_builtins()
        return iter(list(self._classes))

    def __len__(self) -> int:
        load_builtins()
        return len(self._classes)

    def names(self, where: Callable[[type], bool] = lambda cls: True) -> list[str]:
        """The registered names (of the classes ``where`` accepts), sorted: what messages list."""
        return sorted(name for name, cls in self.items() if where(cls))

    def lookup(self, name: str, config_key: str) -> type:
        """The class registered as ``name``; a ConfigError naming ``config_key`` and the choices otherwise."""
        try:
            return self[name]
        except KeyError:
            raise ConfigError(config_key, name, f"must be one of {self.names()}") from None

    def for_schema(self, node: Any) -> type:
        """The class whose schema ``node`` is an instance of."""
        for cls in self.values():
            if type(node) is cls.schema:
                return cls
        raise ConfigError(f"{self.group}", type(node).__name__, f"no {self.group} is registered for this schema")


class IntegratorRegistry(Registry):
    """The integrators, with the two facts the configuration asks of them.

    ``ERROR_CONTROL`` (default True): only a method with error control may be named by ``sim.integrator``
    (a fixed-step one is chosen in code); ``NEEDS_COMPILER`` (default False): it runs only as compiled C,
    so it cannot run with ``sim.compile = never``.
    """

    def selectable(self) -> list[str]:
        """What ``sim.integrator`` (and ``sim.crosscheck``, ``scenario.segment_integrator``) may name."""
        return self.names(lambda cls: getattr(cls, "ERROR_CONTROL", True))

    def compiled(self) -> list[str]:
        """The selectable integrators that run only as compiled C."""
        return [name for name in self.selectable() if getattr(self[name], "NEEDS_COMPILER", False)]

    def uncompiled(self) -> list[str]:
        """The selectable integrators that run without a C compiler."""
        return [name for name in self.selectable() if name not in self.compiled()]


PLANTS = Registry("plant", "kind", key_field="kind")
OBSERVERS = Registry("observer", "name", key_field="name")
CONTROLLERS = Registry("controller", "name", key_field="name")
REFERENCES = Registry("reference", "kind", key_field="kind")
SCENARIOS = Registry("scenario", "name")
INTEGRATORS = IntegratorRegistry("integrator", "NAME", schemas=False)
SECTIONS: tuple[Registry, ...] = (PLANTS, SCENARIOS, OBSERVERS, CONTROLLERS, REFERENCES)  # one per config group

register_plant = PLANTS.register
register_observer = OBSERVERS.register
register_controller = CONTROLLERS.register
register_reference = REFERENCES.register
register_scenario = SCENARIOS.register
register_integrator = INTEGRATORS.register
