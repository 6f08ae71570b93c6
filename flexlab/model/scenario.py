"""Scenario kinds: what a real rig adds to the loop as designed (docs/model.md §9), and the nominal one.

One option of the ``scenario`` group per run (``conf/scenario/*.yaml``); each kind
has its own schema, so a key of another scenario (``scenario=noise
scenario.rate_hz=1000``) fails at composition, naming the key.  A kind is a
:class:`Scenario` registered with :func:`flexlab.registry.register_scenario` in
the module that implements what it adds, with its schema and rules beside it:
measurement noise in :mod:`flexlab.model.sensor`, a disturbance torque in
:mod:`flexlab.model.disturbance`, a torque limit in :mod:`flexlab.model.actuator`,
a true plant unlike the design model in :mod:`flexlab.model.mismatch`, a digital
implementation in :mod:`flexlab.model.sampling`.  A scenario's ``name`` is its
option's name (``sampled_1khz``); its kind is its schema.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

from flexlab.registry import SCENARIOS, register_scenario


class Scenario:
    """A scenario kind: its name, schema and rules, and what it asks of the rest of the config.

    ``cfg`` is the scenario's section.  The closed loop reads the section's parts (``noise``,
    ``disturbance``, ``actuator``; :mod:`flexlab.sim.closed_loop`); the two hooks here are what the
    configuration and the system ask of a kind.
    """

    name: ClassVar[str] = ""
    schema: ClassVar[type] = object
    rules: ClassVar[list] = []

    def __init__(self, cfg):
        self.cfg = cfg

    def check(self, cfg) -> None:
        """Refuse, with a ConfigError naming the key, a setting the rest of ``cfg`` (the whole config) cannot
        take; run by :func:`flexlab.config.validate.validate` after every section's rules.  Nothing by default."""

    def true_plant(self, plant_cfg, param_names: tuple[str, ...]):
        """The plant config the simulation integrates: the configured one unless the scenario changes it."""
        return plant_cfg


def scenario_kind(cfg) -> Scenario | None:
    """The registered kind of the config's scenario section, holding it (None: the config has no scenario)."""
    scenario = getattr(cfg, "scenario", None)
    return SCENARIOS.for_schema(scenario)(scenario) if dataclasses.is_dataclass(scenario) else None


@dataclass
class NominalScenario:
    """The loop as designed: exact measurement, no disturbance, no torque limit, continuous time."""

    name: str = "nominal"


@register_scenario
class Nominal(Scenario):
    """Nothing added: the loop the paper designs."""

    name = "nominal"
    schema = NominalScenario
