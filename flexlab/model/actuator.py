"""Actuator: commanded torque -> applied torque, with an optional limit.

``limit: null`` passes u through.  ``hard`` clips to [-limit, limit] (the
real device; the ODE's right-hand side then has kinks, which the variable-step
integrator resolves).  ``smooth`` uses limit * tanh(u / limit): the same bound,
differentiable, with slope 1 at u = 0 but already 24% short of u at u = limit.
Whether there is a limit is structure; its value is a runtime parameter.
The ``saturation`` scenario (:class:`Saturation`) adds the limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import casadi as ca

from flexlab.model.scenario import Scenario
from flexlab.registry import register_scenario
from flexlab.registry.rules import Rule, one_of, within


@dataclass
class ActuatorConfig:
    """Optional torque limit: u_applied = sat(u_cmd); ``limit: null`` = no saturation.

    ``hard``: clip to [-limit, limit]; ``smooth``: limit * tanh(u_cmd / limit).
    """

    limit: Optional[float] = None  # [N m]
    kind: str = "hard"


RULES = [Rule("limit", lambda v, _: v is None or v > 0, "must be > 0 (or null: no limit)"),
         one_of("kind", ["hard", "smooth"])]


@dataclass
class SaturationScenario:
    """A torque limit between the controller and the plant."""

    name: str = "saturation"
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)


@register_scenario
class Saturation(Scenario):
    """The plant, the Luenberger observer and the ESO all receive the applied (limited) torque."""

    name = "saturation"
    schema = SaturationScenario
    rules = within("actuator", RULES)


def saturation(cfg) -> Callable[[ca.SX], ca.SX]:
    """u_cmd -> u_applied (``cfg``: the actuator config or a ParamView of it)."""
    if cfg.limit is None:
        return lambda u: u
    lim = cfg.limit
    if cfg.kind == "smooth":
        return lambda u: lim * ca.tanh(u / lim)
    return lambda u: ca.fmin(ca.fmax(u, -lim), lim)
