"""The n-link planar arm in a vertical plane with flexible joints (Spong's reduced model, docs/model.md §7).

Link i has mass m_i, length l_i, its centre of mass at lc_i from its joint and
inertia I_i about that centre; q_i is measured relative to link i−1 (q_1 from
the downward vertical), so link i points at φ_i = q_1 + ... + q_i.  Everything
follows from the kinematics, by CasADi:

    D(q)  = Σ_i m_i J_vi(q)ᵀ J_vi(q) + I_i J_ωiᵀ J_ωi     (centre-of-mass Jacobians)
    C(q, q')_kj = Σ_i ½ (∂D_kj/∂q_i + ∂D_ki/∂q_j − ∂D_ij/∂q_k) q'_i   (Christoffel symbols)
    P(q)  = Σ_i m_i g0 y_ci(q),   g(q) = ∂P/∂q

and the flexible joints add K = diag(k) and the motor inertias J (see
:class:`~flexlab.model.flexible_joint.FlexibleJointArm`).  For two links this is
the textbook arm whose closed-form D, C, g the tests compare with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import casadi as ca
from omegaconf import MISSING

from flexlab.model.flexible_joint import FlexibleJointArm
from flexlab.registry import register_plant
from flexlab.registry.rules import Rule, nonnegative

PER_LINK = ("m", "l", "lc", "I", "J", "k")  # the parameters with one entry per link (joint)


@dataclass
class PlanarArmNominal:
    """The model the observer and controllers believe in; ``null`` = the true value (per key)."""

    m: Optional[List[float]] = None
    l: Optional[List[float]] = None
    lc: Optional[List[float]] = None
    I: Optional[List[float]] = None
    J: Optional[List[float]] = None
    k: Optional[List[float]] = None
    g0: Optional[float] = None


@dataclass
class PlanarArmConfig:
    """An n-link planar arm in a vertical plane with flexible joints (Spong's model, docs/model.md §7).

    One entry per link/joint in each list; angles from the downward vertical.
    """

    kind: str = "planar_arm"
    name: str = MISSING
    m: List[float] = MISSING  # link masses [kg]
    l: List[float] = MISSING  # link lengths [m]
    lc: List[float] = MISSING  # joint to the link's centre of mass [m]
    I: List[float] = MISSING  # link inertias about their centres of mass [kg m^2]
    J: List[float] = MISSING  # motor inertias [kg m^2]
    k: List[float] = MISSING  # joint stiffnesses [N m/rad]
    g0: float = 9.81  # gravity [m/s^2]
    x0: List[float] = MISSING  # per joint (q, q', θ, θ'), joint after joint
    nominal: PlanarArmNominal = field(default_factory=PlanarArmNominal)
    source: str = ""


def _symbolic(q, build):
    """``build(qs)`` on fresh symbols qs, then qs replaced by ``q`` (any expression or numbers)."""
    qs = ca.SX.sym("q", q.numel())
    return ca.substitute(build(qs), qs, ca.SX(q))


@register_plant
class PlanarArm(FlexibleJointArm):
    """D, C and g of n rigid links from their masses, lengths and inertias, joined by flexible joints."""

    kind = "planar_arm"
    schema = PlanarArmConfig
    rules = [
        *(Rule(f"nominal.{k}", lambda v, _: v is None or all(x > 0 for x in v),
               "every entry must be > 0 (or null: the true value)") for k in PER_LINK),
        Rule("nominal.g0", lambda v, _: v is None or v >= 0, "must be >= 0 (or null)"),
        Rule("m", lambda v, _: len(v) >= 1, "must list one mass per link (at least one link)"),
        *(Rule(k, lambda v, n: len(v) == len(n.m), "must have one entry per link (as many as plant.m)")
          for k in PER_LINK[1:]),
        *(Rule(k, lambda v, _: all(x > 0 for x in v), "every entry must be > 0") for k in PER_LINK),
        Rule("lc", lambda v, n: all(c <= length for c, length in zip(v, n.l)),
             "every entry must be <= the link's length plant.l (the centre of mass lies on the link)"),
        nonnegative("g0"),
        Rule("x0", lambda v, n: len(v) == 4 * len(n.m), "must have 4 entries per joint (q, q', θ, θ')"),
    ]
    param_names = ("m", "l", "lc", "I", "J", "k", "g0")
    param_units = {"m": "kg", "l": "m", "lc": "m", "I": "kg m^2", "J": "kg m^2", "k": "N m/rad", "g0": "m/s^2"}

    def __init__(self, cfg: PlanarArmConfig):
        self.joints = len(cfg.m)
        super().__init__(cfg)

    # -- kinematics ---------------------------------------------------------------------------------------

    def _angles(self, q):
        """φ_i = q_1 + ... + q_i."""
        return [sum(q[j] for j in range(i + 1)) for i in range(self.joints)]

    def centres(self, q, p):
        """(x, y) of every link's centre of mass, y up (the arm hangs down at q = 0)."""
        phi, out = self._angles(q), []
        x, y = 0, 0
        for i in range(self.joints):
            out.append((x + p.lc[i] * ca.sin(phi[i]), y - p.lc[i] * ca.cos(phi[i])))
            x, y = x + p.l[i] * ca.sin(phi[i]), y - p.l[i] * ca.cos(phi[i])
        return out

    def potential(self, q, p):
        """P(q) = Σ m_i g0 y_ci."""
        return sum(p.m[i] * p.g0 * yc for i, (_, yc) in enumerate(self.centres(q, p)))

    def _inertia(self, qs, p):
        n = self.joints
        D = ca.SX.zeros(n, n)
        for i, (xc, yc) in enumerate(self.centres(qs, p)):
            Jv = ca.jacobian(ca.vertcat(xc, yc), qs)
            Jw = ca.horzcat(*([1] * (i + 1) + [0] * (n - i - 1)))
            D += p.m[i] * ca.mtimes(Jv.T, Jv) + p.I[i] * ca.mtimes(Jw.T, Jw)
        return D

    # -- the model pieces of FlexibleJointArm -------------------------------------------------------------

    def inertia(self, q, p):
        """D(q) from the centre-of-mass Jacobians."""
        return _symbolic(q, lambda qs: self._inertia(qs, p))

    def coriolis(self, q, dq, p):
        """C(q, q') from the Christoffel symbols of D."""
        n = self.joints
        qs, dqs = ca.SX.sym("q", n), ca.SX.sym("dq", n)
        D = self._inertia(qs, p)
        dD = [ca.jacobian(D[:, j], qs) for j in range(n)]  # dD[j][k, i] = ∂D_kj/∂q_i
        C = ca.SX.zeros(n, n)
        for k in range(n):
            for j in range(n):
                C[k, j] = sum(0.5 * (dD[j][k, i] + dD[i][k, j] - dD[j][i, k]) * dqs[i] for i in range(n))
        return ca.substitute(C, ca.vertcat(qs, dqs), ca.vertcat(ca.SX(q), ca.SX(dq)))

    def gravity(self, q, p):
        """g(q) = ∂P/∂q of the potential energy."""
        return _symbolic(q, lambda qs: ca.gradient(self.potential(qs, p), qs))

    def stiffness(self, p):
        """k, one stiffness per joint."""
        return p.k

    def motor_inertia(self, p):
        """J, one motor inertia per joint."""
        return p.J

    def energy(self, x, p):
        """H = ½ q'ᵀ D q' + ½ θ'ᵀ J θ' + ½ (q − θ)ᵀ K (q − θ) + P(q): constant for u = 0."""
        q, dq, th, dth = (self.coordinate(x, k) for k in range(4))
        return (0.5 * ca.mtimes([dq.T, self.inertia(q, p), dq]) + 0.5 * ca.sum1(p.J * dth**2)
                + 0.5 * ca.sum1(p.k * (q - th) ** 2) + self.potential(q, p))
