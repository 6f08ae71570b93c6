"""Flexible-joint arms (Spong's reduced model) and the paper's single link (docs/model.md §1–2).

An n-joint arm with link angles q, motor angles θ, joint stiffness K = diag(k),
motor inertia J = diag(J) and motor torques u:

    D(q) q'' + C(q, q') q' + g(q) = K (θ − q) + d_link
    J θ'' + K (θ − q) = u + d_motor

Per joint the state is (q, q', θ, θ'); joints are stacked one block after the
other and y = q.  :class:`FlexibleJointArm` holds everything that follows
from D, C, g, K and J (the right-hand side, the canonical form of the
observer, the accessors the controllers use); a subclass gives those five and
its parameters.  :class:`SingleLink` is the paper's plant (n = 1, D = I,
C = 0, g = MgL sin q), written exactly as the paper writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Mapping, Optional

import casadi as ca
import numpy as np
from omegaconf import MISSING

from flexlab.model.plant import CanonicalForm, PlantModel, PlantParams, Signal
from flexlab.registry import register_plant
from flexlab.registry.rules import Rule, length, nonnegative, positive, positive_or_null

BLOCK = 4  # (q, q', θ, θ') per joint
_STATE_KINDS = (("link angle", "q", "rad"), ("link velocity", "\\dot q", "rad/s"),
                ("motor angle", "\\theta", "rad"), ("motor velocity", "\\dot\\theta", "rad/s"))


def solve(D, b):
    """D⁻¹ b for a small symmetric positive definite D, as a short expression.

    One or two joints: division and Cramer's rule (CasADi's symbolic ``solve`` builds a much
    larger graph, which every derivative of it then carries); more joints: ``casadi.solve``.
    """
    n = b.numel()
    if n == 1:
        return b / D
    if n == 2:
        det = D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]
        return ca.vertcat(D[1, 1] * b[0] - D[0, 1] * b[1], D[0, 0] * b[1] - D[1, 0] * b[0]) / det
    return ca.solve(D, b)


class FlexibleJointArm(PlantModel):
    """Spong's reduced model with ``joints`` joints; subclasses define D, C, g, K, J."""

    disturbance_channels = ("motor", "link")
    joints: int = 1

    def __init__(self, cfg):
        super().__init__(cfg)
        n = self.joints
        self.states = tuple(
            Signal(f"x{k + 1}{self.suffix(j)}", unit,
                   f"{what}{'' if n == 1 else f' {j + 1}'} ${sym}{'' if n == 1 else f'_{j + 1}'}$", "states")
            for j in range(n) for k, (what, sym, unit) in enumerate(_STATE_KINDS))
        self.inputs = tuple(Signal(f"u{self.suffix(j)}", "N m", f"torque $u{'' if n == 1 else f'_{j + 1}'}$",
                                   "input") for j in range(n))
        self.outputs = tuple(Signal(f"y{self.suffix(j)}", "rad", f"$y{'' if n == 1 else f'_{j + 1}'}$")
                             for j in range(n))

    def suffix(self, j: int) -> str:
        """'' for a single joint, '_<j+1>' otherwise: how per-joint names are written."""
        return "" if self.joints == 1 else f"_{j + 1}"

    # -- the five model pieces (subclasses) -------------------------------------------------------------

    def inertia(self, q, p: PlantParams):
        """D(q), n x n."""
        raise NotImplementedError

    def coriolis(self, q, dq, p: PlantParams):
        """C(q, q'), n x n (C q' the Coriolis and centrifugal torques)."""
        raise NotImplementedError

    def gravity(self, q, p: PlantParams):
        """g(q), n."""
        raise NotImplementedError

    def stiffness(self, p: PlantParams):
        """k, the n joint stiffnesses (K = diag(k))."""
        raise NotImplementedError

    def motor_inertia(self, p: PlantParams):
        """The n motor inertias (J = diag)."""
        raise NotImplementedError

    # -- accessors ---------------------------------------------------------------------------------------

    def coordinate(self, x, k: int):
        """The k-th coordinate of every joint (k = 0: q, 1: q', 2: θ, 3: θ'), an n-vector."""
        return ca.vertcat(*(x[BLOCK * j + k] for j in range(self.joints)))

    def stack(self, q, dq, theta, dtheta):
        """Per-joint blocks (q_j, q'_j, θ_j, θ'_j) from the four n-vectors."""
        return ca.vertcat(*(ca.vertcat(q[j], dq[j], theta[j], dtheta[j]) for j in range(self.joints)))

    # -- dynamics --------------------------------------------------------------------------------------------

    def accelerations(self, x, u, p: PlantParams, disturbance: Mapping[str, ca.SX] | None = None):
        """(q'', θ'') of the model with parameters p."""
        d = disturbance or {}
        q, dq, th, dth = (self.coordinate(x, k) for k in range(BLOCK))
        k, J = self.stiffness(p), self.motor_inertia(p)
        spring = k * (th - q)
        link = spring - ca.mtimes(self.coriolis(q, dq, p), dq) - self.gravity(q, p) + d.get("link", 0)
        ddq = solve(self.inertia(q, p), link)
        ddth = (-spring + u + d.get("motor", 0)) / J
        return ddq, ddth

    def _decentralised_accelerations(self, x, p):
        """Each joint's (q'', θ'') from its own states alone (the others at rest at 0), u = 0."""
        n = self.joints
        q, th = self.coordinate(x, 0), self.coordinate(x, 2)
        D0 = self.inertia(ca.DM.zeros(n), p)
        k, J = self.stiffness(p), self.motor_inertia(p)
        ddq, ddth = [], []
        for i in range(n):
            alone = ca.vertcat(*(q[i] if j == i else 0 for j in range(n)))
            ddq.append((k[i] * (th[i] - q[i]) - self.gravity(alone, p)[i]) / D0[i, i])
            ddth.append(k[i] * (q[i] - th[i]) / J[i])
        return ca.vertcat(*ddq), ca.vertcat(*ddth)

    def rhs(self, x, u, p, disturbance=None):
        """x' per joint block: (q', q'', θ', θ'') from :meth:`accelerations`."""
        ddq, ddth = self.accelerations(x, u, p, disturbance)
        return self.stack(self.coordinate(x, 1), ddq, self.coordinate(x, 3), ddth)

    def output(self, x):
        """y = q: every link angle."""
        return self.coordinate(x, 0)

    def canonical_form(self, coupling: str = "full") -> CanonicalForm:
        """The paper's canonical form per joint (docs/model.md §2).

        A0 has the shift (ones above the diagonal) in every joint's block; F holds the rest:
        f2 = q'' − θ (the −θ cancels the shift above it), f4 = θ''; B = [0 0 0 1/J] per joint.
        **[choice]** ``coupling``: ``full`` takes q'' from the whole nominal model (D(q), C, g);
        ``decentralised`` gives each joint only its own states: q''_i = (k_i (θ_i − q_i) − g_i)/D_ii(0)
        with g_i at the other joints' q = 0, no Coriolis terms.  (One joint: the two are the same.)
        """
        n = self.joints
        A0 = np.kron(np.eye(n), np.diag(np.ones(BLOCK - 1), k=1))
        C = np.kron(np.eye(n), np.eye(1, BLOCK))

        def F(X, p):
            zero = ca.DM.zeros(n)
            if coupling == "decentralised" and n > 1:
                ddq, ddth = self._decentralised_accelerations(X, p)
            else:
                ddq, ddth = self.accelerations(X, zero, p)
            return self.stack(zero, ddq - self.coordinate(X, 2), zero, ddth)

        def B(p):
            J = self.motor_inertia(p)
            return ca.vertcat(*(ca.horzcat(*[(1 / J[j] if i == j else 0) * ca.DM([0, 0, 0, 1]) for i in range(n)])
                                for j in range(n)))

        names = tuple(s.name for s in self.states)
        return CanonicalForm(A0, C, F, B, n, BLOCK, names)


@dataclass
class NominalParams:
    """Model the observer and controllers believe in; ``null`` = the true value."""

    I: Optional[float] = None
    J: Optional[float] = None
    K: Optional[float] = None
    MgL: Optional[float] = None


@dataclass
class SingleLinkConfig:
    """Single-link flexible joint (Spong model), true parameters (docs/model.md §1).

    The values live in the plant options (``conf/plant/*.yaml``), not here.
    """

    kind: str = "single_link"
    name: str = MISSING  # the preset (the option's name)
    I: float = MISSING  # link inertia [kg m^2]
    J: float = MISSING  # motor inertia [kg m^2]
    K: float = MISSING  # joint stiffness [N m/rad]
    MgL: float = MISSING  # gravity torque coefficient [N m]
    x0: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])  # [q1, q1', q2, q2']
    nominal: NominalParams = field(default_factory=NominalParams)
    source: str = ""  # where the numbers come from


@register_plant
class SingleLink(FlexibleJointArm):
    """The paper's single-link flexible joint: I q1'' + MgL sin q1 + K (q1 − q2) = 0, J q2'' − K (q1 − q2) = u.

        x1' = x2,  x2' = −(MgL/I) sin x1 − (K/I)(x1 − x3),  x3' = x4,  x4' = (K/J)(x1 − x3) + u/J
    """

    kind = "single_link"
    schema = SingleLinkConfig
    rules = [positive_or_null("nominal.I"), positive_or_null("nominal.J"), positive_or_null("nominal.K"),
             Rule("nominal.MgL", lambda v, _: v is None or v >= 0, "must be >= 0 (or null)"),
             positive("I"), positive("J"), positive("K"), nonnegative("MgL"), length("x0", 4)]
    joints = 1
    param_names = ("I", "J", "K", "MgL")
    param_units = {"I": "kg m^2", "J": "kg m^2", "K": "N m/rad", "MgL": "N m"}

    def inertia(self, q, p):
        """D = I, the link inertia."""
        return p.I

    def coriolis(self, q, dq, p):
        """No Coriolis term on one link."""
        return ca.DM.zeros(1, 1)

    def gravity(self, q, p):
        """g(q) = MgL sin q."""
        return p.MgL * ca.sin(q)

    def stiffness(self, p):
        """K."""
        return p.K

    def motor_inertia(self, p):
        """J."""
        return p.J

    def rhs(self, x, u, p, disturbance=None):
        """The paper's four equations, term by term (disturbance: motor side added to u, link side to x2')."""
        d = disturbance or {}
        spring = p.K * (x[0] - x[2])
        return ca.vertcat(x[1], (-p.MgL * ca.sin(x[0]) - spring + d.get("link", 0)) / p.I,
                          x[3], (spring + u + d.get("motor", 0)) / p.J)

    def canonical_form(self, coupling: str = "full") -> CanonicalForm:
        """The paper's eq. (2): F = [0, f2, 0, f4], f2 = −(MgL/I) sin x1 − (K/I)(x1 − x3 + (I/K) x3), B = [0 0 0 1/J]."""
        generic = super().canonical_form(coupling)

        def F(X, p):
            f2 = -(p.MgL / p.I) * ca.sin(X[0]) - (p.K / p.I) * (X[0] - X[2] + (p.I / p.K) * X[2])
            f4 = (p.K / p.J) * (X[0] - X[2])
            return ca.vertcat(0, f2, 0, f4)

        return CanonicalForm(generic.A0, generic.C, F, lambda p: ca.vertcat(0, 0, 0, 1 / p.J), 1, BLOCK,
                             generic.names)
