"""Actuator: commanded torque -> applied torque, with an optional limit.

``limit: null`` passes u through.  ``hard`` clips to [-limit, limit] (the
real device; the ODE's right-hand side then has kinks, which the variable-step
integrator resolves).  ``smooth`` uses limit * tanh(u / limit): the same bound,
differentiable, with slope 1 at u = 0 but already 24% short of u at u = limit.
Whether there is a limit is structure; its value is a runtime parameter.
"""

from __future__ import annotations

from typing import Callable

import casadi as ca


def saturation(cfg) -> Callable[[ca.SX], ca.SX]:
    """u_cmd -> u_applied (``cfg``: the actuator config or a ParamView of it)."""
    if cfg.limit is None:
        return lambda u: u
    lim = cfg.limit
    if cfg.kind == "smooth":
        return lambda u: lim * ca.tanh(u / lim)
    return lambda u: ca.fmin(ca.fmax(u, -lim), lim)
