"""A linear first-order plant and a PI law with an input observer, registered from outside flexlab.

    plant:       x' = a x + b u            y = x
    controller:  ξ' = yr − y               (integral of the error)
                 ẑ' = a ẑ + b u_in + l (y − ẑ)   (an estimate of x, told the applied input)
                 u  = kp (yr − y) + ki ξ

Everything is linear, so a digital implementation of this loop (zero-order hold, forward Euler,
quantised y, optional delay) has a closed-form trajectory: ``tests/sim/test_sampled.py`` computes it by
hand and compares.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

import casadi as ca

from flexlab.control.base import Controller, ControllerLaw
from flexlab.model.plant import PlantModel, Signal
from flexlab.registry import register_controller, register_plant


@dataclass
class LinearNominal:
    a: float | None = None
    b: float | None = None


@dataclass
class LinearPlantConfig:
    kind: str = "linear_first_order"
    name: str = "linear"
    a: float = -0.5
    b: float = 2.0
    x0: List[float] = field(default_factory=lambda: [0.3])
    nominal: LinearNominal = field(default_factory=LinearNominal)
    source: str = "tests/support/linear_plugin.py"


@register_plant
class LinearPlant(PlantModel):
    kind = "linear_first_order"
    schema = LinearPlantConfig
    param_names = ("a", "b")
    param_units = {"a": "1/s", "b": ""}

    def __init__(self, cfg):
        super().__init__(cfg)
        self.states = (Signal("x1", "rad", "$x$", "states"),)
        self.inputs = (Signal("u", "", "$u$", "input"),)
        self.outputs = (Signal("y", "rad", "$y$"),)

    def rhs(self, x, u, p, disturbance=None):
        return p.a * x[0] + p.b * u

    def output(self, x):
        return x[0]


@dataclass
class PIObserverConfig:
    name: str = "pi_observer"
    kp: float = 1.5
    ki: float = 0.8
    l: float = 3.0


@register_controller
class PIObserver(Controller):
    name = "pi_observer"
    schema = PIObserverConfig
    reference_order = 0

    @classmethod
    def supports(cls, plant):
        return None if isinstance(plant, LinearPlant) else "it is written for the linear first-order plant"

    def build(self, c, sig):
        xi, zhat = ca.SX.sym("xi"), ca.SX.sym("zhat")
        error = sig.yr[0][0] - sig.y[0]
        u = c.kp * error + c.ki * xi
        a, b = sig.nominal.a, sig.nominal.b
        rhs = ca.vertcat(error, a * zhat + b * sig.applied(u) + c.l * (sig.y[0] - zhat))
        states = [Signal("xi", "rad s", "$\\xi$", "filters"), Signal("zhat", "rad", "$\\hat z$", "filters")]
        return ControllerLaw(ca.vertcat(xi, zhat), states, rhs, u, {"error": error},
                             initial_state=ca.vertcat(0.0, 0.0))
