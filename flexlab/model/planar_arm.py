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

import casadi as ca

from flexlab.config.schema import PlanarArmConfig
from flexlab.model.flexible_joint import FlexibleJointArm
from flexlab.registry import register_plant


def _symbolic(q, build):
    """``build(qs)`` on fresh symbols qs, then qs replaced by ``q`` (any expression or numbers)."""
    qs = ca.SX.sym("q", q.numel())
    return ca.substitute(build(qs), qs, ca.SX(q))


@register_plant
class PlanarArm(FlexibleJointArm):
    kind = "planar_arm"
    schema = PlanarArmConfig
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
        return _symbolic(q, lambda qs: self._inertia(qs, p))

    def coriolis(self, q, dq, p):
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
        return _symbolic(q, lambda qs: ca.gradient(self.potential(qs, p), qs))

    def stiffness(self, p):
        return p.k

    def motor_inertia(self, p):
        return p.J

    def energy(self, x, p):
        """H = ½ q'ᵀ D q' + ½ θ'ᵀ J θ' + ½ (q − θ)ᵀ K (q − θ) + P(q): constant for u = 0."""
        q, dq, th, dth = (self.coordinate(x, k) for k in range(4))
        return (0.5 * ca.mtimes([dq.T, self.inertia(q, p), dq]) + 0.5 * ca.sum1(p.J * dth**2)
                + 0.5 * ca.sum1(p.k * (q - th) ** 2) + self.potential(q, p))
