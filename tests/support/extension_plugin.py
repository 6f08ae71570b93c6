"""A plant and a controller from outside flexlab: one module registering both, plus one YAML each.

The rigid single link I q'' + MgL sin q = u (no joint flexibility, no
canonical form) and a PD law with gravity compensation and reference
feed-forward, u = MgL sin q + I (ÿr + kd (ẏr − q') + kp (yr − q)), which
turns the exact model's tracking error into e'' + kd e' + kp e = 0.
Imported by ``tests/test_extension.py`` directly and, through
``FLEXLAB_PLUGINS``, by the command line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

import casadi as ca

from flexlab.config.validate import Rule
from flexlab.control.base import Controller, ControllerLaw
from flexlab.model.plant import PlantModel, Signal
from flexlab.registry import register_controller, register_plant


@dataclass
class RigidNominal:
    I: float | None = None
    MgL: float | None = None


@dataclass
class RigidLinkConfig:
    kind: str = "rigid_link"
    name: str = "rigid"
    I: float = 0.5
    MgL: float = 2.0
    x0: List[float] = field(default_factory=lambda: [0.3, 0.0])
    nominal: RigidNominal = field(default_factory=RigidNominal)
    source: str = "tests/support/extension_plugin.py"


@register_plant
class RigidLink(PlantModel):
    kind = "rigid_link"
    schema = RigidLinkConfig
    param_names = ("I", "MgL")
    param_units = {"I": "kg m^2", "MgL": "N m"}
    rules = [Rule("I", lambda v, _: v > 0, "must be > 0")]

    def __init__(self, cfg):
        super().__init__(cfg)
        self.states = (Signal("q", "rad", "link angle $q$", "states"),
                       Signal("dq", "rad/s", "link velocity $\\dot q$", "states"))
        self.inputs = (Signal("u", "N m", "torque $u$", "input"),)
        self.outputs = (Signal("y", "rad", "$y$"),)

    def rhs(self, x, u, p, disturbance=None):
        d = (disturbance or {}).get("input", 0)
        return ca.vertcat(x[1], (u + d - p.MgL * ca.sin(x[0])) / p.I)

    def output(self, x):
        return x[0]


@dataclass
class PDGravityConfig:
    name: str = "pd_gravity"
    kp: float = 25.0
    kd: float = 10.0


@register_controller
class PDGravity(Controller):
    name = "pd_gravity"
    schema = PDGravityConfig
    reference_order = 2
    rules = [Rule("kp", lambda v, _: v > 0, "must be > 0"), Rule("kd", lambda v, _: v > 0, "must be > 0")]

    @classmethod
    def supports(cls, plant):
        return None if isinstance(plant, RigidLink) else "it is written for the rigid link"

    def build(self, c, sig):
        q, dq = sig.x[0], sig.x[1]
        yr, dyr, ddyr = (d[0] for d in sig.yr)
        u = sig.nominal.MgL * ca.sin(q) + sig.nominal.I * (ddyr + c.kd * (dyr - dq) + c.kp * (yr - q))
        return ControllerLaw(ca.SX.sym("none", 0), [], ca.SX(0, 1), u, {"e": yr - q})
