"""Extended-state-observer based control (docs/model.md §6, the paper's ref. [7], Talole et al. 2010).

In link-side coordinates ξ = [q, q', q'', q'''] per joint, ξ4' = f(ξ) + (B0 u)
with B0 the nominal input gain.  A 5th-order ESO per joint on its measured y
estimates ξ and the lumped term ξ5 = f + (B − B0) u:

    ẑ1' = ẑ2 + β1 (y - ẑ1)      ẑ2' = ẑ3 + β2 (y - ẑ1)
    ẑ3' = ẑ4 + β3 (y - ẑ1)      ẑ4' = ẑ5 + β4 (y - ẑ1) + (B0 u)
    ẑ5' = β5 (y - ẑ1)
    v = yr'''' - Σ_{i=1..4} k_i (ẑ_i - yr^(i-1)) - ẑ5,     u = B0⁻¹ v

For the single link B0 = K/(I J).  On an arm **[choice]** ``b0``: ``matrix``
B0 = D(0)⁻¹ K J⁻¹ (the input coupling at q = 0), or ``diagonal`` (each joint's
K_i / (D_ii(0) J_i)).  The ESO states are the controller's states.  Gains:
explicit ``beta``/``k``, or the bandwidth placement β from (s + ω0)^5 and k
from (s + ωc)^4.  The ESO is fed the applied torque (after the actuator limit; the held sample
in a digital implementation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb
from typing import Any, Dict, List, Optional

import casadi as ca
import numpy as np
from omegaconf import MISSING

from flexlab.config.schema import SearchRange
from flexlab.control.base import ESO, Controller, ControllerLaw, EstimatePair, LoopSignals
from flexlab.model.flexible_joint import FlexibleJointArm
from flexlab.model.parameters import elements
from flexlab.model.plant import Signal
from flexlab.registry import register_controller
from flexlab.registry.rules import Rule, one_of, positive_per_joint

ORDER = 5  # ẑ1 .. ẑ5
_ESTIMATES = (("q", "rad"), ("q'", "rad/s"), ("q''", "rad/s^2"), ("q'''", "rad/s^3"))


@dataclass
class ESOConfig:
    """The keys of ``controller`` when controller=eso (docs/model.md §6); the values live in its YAML options."""

    name: str = "eso"
    omega0: Any = MISSING  # observer bandwidth: beta from (s + omega0)^5 (one number, or one per joint)
    omegac: Any = MISSING  # controller bandwidth: k from (s + omegac)^4 (one number, or one per joint)
    # Explicit gains; null = the bandwidth placement above.
    beta: Optional[List[float]] = None  # [beta1 .. beta5]
    k: Optional[List[float]] = None  # [k1 .. k4], k1 multiplies (ẑ1 - yr)
    zhat0: List[float] = field(default_factory=lambda: [0.0] * ORDER)  # ẑ1..ẑ5(0): five, or five per joint
    # [choice] on an arm: "matrix" B0 = D(0)^-1 K J^-1 | "diagonal" K_i / (D_ii(0) J_i) per joint.
    b0: str = "matrix"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = field(default_factory=dict)


def observer_gains(c) -> list:
    """β1..β5: explicit, or the coefficients of (s + ω0)^5 = [5ω0, 10ω0², 10ω0³, 5ω0⁴, ω0⁵]."""
    if c.beta is not None:
        return elements(c.beta)
    return [comb(5, i) * c.omega0**i for i in range(1, 6)]


def controller_gains(c) -> list:
    """k1..k4: explicit, or from (s + ωc)^4 = [ωc⁴, 4ωc³, 6ωc², 4ωc] (k1 multiplies ẑ1 - yr)."""
    if c.k is not None:
        return elements(c.k)
    return [comb(4, i) * c.omegac ** (4 - i) for i in range(4)]


def error_matrix(beta: list) -> ca.SX:
    """The ESO's error dynamics ε' = A_e ε (ε = ξ - ẑ, lumped term held): [-β | shift]."""
    A = ca.SX(np.diag(np.ones(ORDER - 1), k=1))
    for i in range(ORDER):
        A[i, 0] = -beta[i]
    return A


@register_controller
class ESOControl(Controller):
    """Output feedback through its own extended state observer: no Luenberger observer, no model of f."""

    name = "eso"
    schema = ESOConfig
    rules = [
        positive_per_joint("omega0"), positive_per_joint("omegac"), one_of("b0", ["matrix", "diagonal"]),
        Rule("zhat0", lambda v, _: len(v) % ORDER == 0 and len(v) > 0,
             "must be 5 numbers (ẑ1..ẑ5(0), for every joint) or 5 per joint"),
        Rule("beta", lambda v, _: v is None or (len(v) == ORDER and all(b > 0 for b in v)),
             "must be a list of 5 positive numbers (or null: from omega0)"),
        Rule("k", lambda v, _: v is None or (len(v) == 4 and all(g > 0 for g in v)),
             "must be a list of 4 positive numbers (or null: from omegac)"),
    ]
    reference_order = 4  # u contains yr''''
    per_joint = ("omega0", "omegac")

    @classmethod
    def supports(cls, plant):
        """Flexible-joint arms only: the ESO's chain of integrators is the relative degree four of such an arm."""
        if not isinstance(plant, FlexibleJointArm):
            return "it needs a flexible-joint arm (relative degree four from u to each y)"
        return None

    def estimator(self):
        """Its own extended state observer (the ESO states are among the controller's)."""
        return ESO

    def describe(self) -> str:
        """'ESO, ω0 = .., ωc = .., ẑ(0) = ..' (or the explicit gains)."""
        c = self.cfg
        gains = f"β = {c.beta}" if c.beta is not None else f"ω0 = {c.omega0}"
        gains += f", k = {c.k}" if c.k is not None else f", ωc = {c.omegac}"
        return f"ESO, {gains}, ẑ(0) = {c.zhat0}"

    def input_gain(self, c, sig: LoopSignals):
        """B0: K/(I J) for one joint; D(0)⁻¹ K J⁻¹ (``b0: matrix``) or its diagonal on an arm."""
        plant, p = sig.plant, sig.nominal
        n = plant.joints
        D0 = plant.inertia(ca.DM.zeros(n), p)
        if n == 1:
            return plant.stiffness(p) / (D0 * plant.motor_inertia(p))
        k, J = plant.stiffness(p), plant.motor_inertia(p)
        if c.b0 == "diagonal":
            return ca.diag(ca.vertcat(*(k[j] / (D0[j, j] * J[j]) for j in range(n))))
        return ca.mtimes(ca.solve(D0, ca.diag(k)), ca.diag(1 / J))

    def build(self, c, sig: LoopSignals) -> ControllerLaw:
        """The ESO per joint (states ẑ1..ẑ5 joint after joint) and the law u = B0⁻¹ v."""
        plant = sig.plant
        n = plant.joints
        beta, k = observer_gains(c), controller_gains(c)
        B0 = self.input_gain(c, sig)
        zhat = ca.SX.sym("zhat", ORDER * n)
        z = [[zhat[ORDER * j + i] for i in range(ORDER)] for j in range(n)]
        v = ca.vertcat(*(sig.yr[4][j] - sum(k[i] * (z[j][i] - sig.yr[i][j]) for i in range(4)) - z[j][4]
                         for j in range(n)))
        u = v / B0 if n == 1 else ca.mtimes(ca.inv(B0), v)
        applied = B0 * sig.applied(u) if n == 1 else ca.mtimes(B0, sig.applied(u))
        dzhat = []
        for j in range(n):
            innovation = sig.y[j] - z[j][0]
            dzhat += [z[j][1] + beta[0] * innovation, z[j][2] + beta[1] * innovation,
                      z[j][3] + beta[2] * innovation, z[j][4] + beta[3] * innovation + applied[j],
                      beta[4] * innovation]
        states, internals, estimates = [], {}, []
        for j in range(n):
            sfx = plant.suffix(j)
            for i in range(ORDER):
                name = f"zhat{i + 1}{sfx}"
                group = "estimates" if i < 4 else "lumped"
                unit = _ESTIMATES[i][1] if i < 4 else ""
                states.append(Signal(name, unit, f"$\\hat z_{i + 1}$", group))
                internals[name] = z[j][i]
            estimates += [EstimatePair(f"zhat{i + 1}{sfx}", f"xi{i + 1}{sfx}", f"ez{i + 1}{sfx}", unit,
                                       f"$\\xi_{i + 1} = {what}$", output=j, derivative=i)
                          for i, (what, unit) in enumerate(_ESTIMATES)]
        start = c.zhat0 if len(elements(c.zhat0)) == ORDER * n else ca.repmat(c.zhat0, n, 1)
        return ControllerLaw(zhat, states, ca.vertcat(*dzhat), u, internals, initial_state=start,
                             estimates=estimates, error_matrix=ca.diagcat(*([error_matrix(beta)] * n)))
