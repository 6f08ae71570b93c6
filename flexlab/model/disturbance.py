"""Bounded disturbance torque d(t) acting on the true plant only (no controller knows it).

    d(t) = constant + amplitude sin(omega t + phase),   |d| <= |constant| + |amplitude|

``channel`` names where it acts, among the plant's disturbance channels: for
a flexible joint ``motor`` adds d to the motor equation (J q2'' - K(q1 - q2)
= u + d), ``link`` to the link equation (I q1'' + MgL sin q1 + K(q1 - q2) =
d); on an arm every joint gets the same d.  A disturbance that is identically
zero is left out of the loop (structure); otherwise its numbers are runtime
parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from flexlab.model.scenario import Scenario
from flexlab.registry import PLANTS, register_scenario
from flexlab.registry.rules import ConfigError, nonnegative, within


@dataclass
class DisturbanceConfig:
    """Bounded torque d(t) = constant + amplitude sin(omega t + phase), unknown to the controllers.

    ``channel``: one of the plant's ``disturbance_channels``; for a flexible joint ``motor`` adds d
    to the input torque (J q2'' - K(q1 - q2) = u + d), ``link`` acts on the link
    (I q1'' + MgL sin q1 + K(q1 - q2) = d).
    """

    constant: float = 0.0  # [N m]
    amplitude: float = 0.0  # [N m]
    omega: float = 1.0  # [rad/s]
    phase: float = 0.0
    channel: str = "motor"


@dataclass
class DisturbanceScenario:
    """A bounded torque d(t) on the true plant, unknown to every controller."""

    name: str = "disturbance"
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)


@register_scenario
class Disturbance(Scenario):
    """d(t) on one of the plant's disturbance channels; its channel must be one the plant declares."""

    name = "disturbance"
    schema = DisturbanceScenario
    rules = within("disturbance", [nonnegative("omega")])

    def check(self, cfg) -> None:
        """``disturbance.channel`` is one of the plant kind's ``disturbance_channels``."""
        channel = self.cfg.disturbance.channel
        channels = list(PLANTS.lookup(cfg.plant.kind, "plant.kind").disturbance_channels)
        if channel not in channels:
            raise ConfigError("scenario.disturbance.channel", channel,
                              f"must be one of {channels} (the disturbance channels of plant kind {cfg.plant.kind!r})")


def active(cfg: DisturbanceConfig) -> bool:
    """Is d(t) not identically zero (then it is part of the loop)?"""
    return cfg.constant != 0 or cfg.amplitude != 0


def torque(t: ca.SX, d) -> ca.SX:
    """d(t) as an expression of t (``d``: the config or a ParamView of it)."""
    return d.constant + d.amplitude * ca.sin(d.omega * t + d.phase)
