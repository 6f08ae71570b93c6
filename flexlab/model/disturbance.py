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

import casadi as ca

from flexlab.config.schema import DisturbanceConfig


def active(cfg: DisturbanceConfig) -> bool:
    return cfg.constant != 0 or cfg.amplitude != 0


def torque(t: ca.SX, d) -> ca.SX:
    """d(t) as an expression of t (``d``: the config or a ParamView of it)."""
    return d.constant + d.amplitude * ca.sin(d.omega * t + d.phase)
