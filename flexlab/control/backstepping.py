"""Full-state backstepping on the nominal model (docs/model.md §5, the paper's ref. [6]).

In vector form for an arm with D(q), C(q, q'), g(q), K = diag(k), J = diag(J):

    z1 = q - yr                 α1 = ẏr - k1 z1
    z2 = q' - α1                α2 = q + K⁻¹ [D(q)(α1' - z1 - k2 z2) + C(q, q') q' + g(q)]
    z3 = θ - α2                 α3 = α2' - k3 z3 - K D(q)⁻¹ z2
    z4 = θ' - α3                u  = K(θ - q) + J(α3' - z3 - k4 z4)

so that z1' = -k1 z1 + z2, z2' = -z1 - k2 z2 + D⁻¹K z3, z3' = -K D⁻¹ z2 - k3 z3 + z4,
z4' = -z3 - k4 z4 on the nominal model.  For the single link (D = I, C = 0,
g = MgL sin q) this is the paper's α2 = (a sin x1 + b x1 + α1' - k2 z2 - z1)/b
with a = MgL/I, b = K/I.  Every α_i' is the exact total time derivative along
the nominal drift and the reference, computed by CasADi
(:func:`total_derivative`), never by hand: the growth of these expressions is
the "explosion of complexity" that DSC avoids (claim P6 measures it).
``feedback: observer`` feeds the Luenberger estimate x̂ in place of x
(certainty equivalence: the derivatives are still taken along the model).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import casadi as ca
from omegaconf import MISSING

from flexlab.config.schema import SearchRange
from flexlab.control.base import LUENBERGER, Controller, ControllerLaw, LoopSignals
from flexlab.model.flexible_joint import FlexibleJointArm, solve
from flexlab.registry import register_controller
from flexlab.registry.rules import one_of, positive_per_joint


@dataclass
class BacksteppingConfig:
    """The keys of ``controller`` when controller=backstepping (docs/model.md §5); values in its YAML option."""

    name: str = "backstepping"
    k1: Any = MISSING  # one number, or one per joint
    k2: Any = MISSING
    k3: Any = MISSING
    k4: Any = MISSING
    # "state": the true x (all four states measured); "observer": the Luenberger x̂.
    feedback: str = "state"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = field(default_factory=dict)


def total_derivative(expr: ca.SX, X: ca.SX, drift: ca.SX, t: ca.SX) -> ca.SX:
    """d expr/dt = (∂expr/∂X) X' + ∂expr/∂t along X' = drift (t enters through the reference)."""
    return ca.mtimes(ca.jacobian(expr, X), drift) + ca.jacobian(expr, t)


def step1(c, q, yr):
    """z1 = q - yr, α1 = ẏr - k1 z1."""
    z1 = q - yr[0]
    return z1, yr[1] - c.k1 * z1


def step2(c, plant, p, q, dq, z1, z2, dalpha1):
    """α2 = q + K⁻¹ [D(q)(α1' - z1 - k2 z2) + C(q, q') q' + g(q)]."""
    D = plant.inertia(q, p)
    torque = ca.mtimes(D, dalpha1 - z1 - c.k2 * z2) + ca.mtimes(plant.coriolis(q, dq, p), dq) + plant.gravity(q, p)
    return q + torque / plant.stiffness(p)


def step3(c, plant, p, q, z2, z3, dalpha2):
    """α3 = α2' - k3 z3 - K D(q)⁻¹ z2."""
    return dalpha2 - c.k3 * z3 - plant.stiffness(p) * solve(plant.inertia(q, p), z2)


def step4(c, plant, p, q, theta, z3, z4, dalpha3):
    """u = K(θ - q) + J(α3' - z3 - k4 z4)."""
    return plant.stiffness(p) * (theta - q) + plant.motor_inertia(p) * (dalpha3 - z3 - c.k4 * z4)


@register_controller
class Backstepping(Controller):
    """Every α_i' differentiated exactly: the design whose growth P6 measures against DSC."""

    name = "backstepping"
    schema = BacksteppingConfig
    rules = [*(positive_per_joint(k) for k in ("k1", "k2", "k3", "k4")), one_of("feedback", ["state", "observer"])]
    reference_order = 4  # α3' contains yr''''
    complexity_role = "backstepping"
    per_joint = ("k1", "k2", "k3", "k4")

    @classmethod
    def supports(cls, plant):
        """Flexible-joint arms only: the steps are written with D(q), C(q, q'), g(q), K and J."""
        if not isinstance(plant, FlexibleJointArm):
            return "it needs a flexible-joint arm's D(q), C(q, q'), g(q), K and J"
        return None

    def estimator(self):
        """The Luenberger observer with ``feedback: observer``; none (the true state) with ``feedback: state``."""
        return LUENBERGER if self.cfg.feedback == "observer" else None

    def describe(self) -> str:
        """'backstepping, k = [..], feedback = ..'."""
        c = self.cfg
        return f"backstepping, k = [{c.k1}, {c.k2}, {c.k3}, {c.k4}], feedback = {c.feedback}"

    def build(self, c, sig: LoopSignals) -> ControllerLaw:
        """The static law u(X, t); X is the true state or the observer's estimate."""
        plant, p = sig.plant, sig.nominal
        X = sig.x if c.feedback == "state" else sig.xhat
        q, dq, theta, dtheta = (plant.coordinate(X, k) for k in range(4))
        drift = plant.rhs(X, ca.DM.zeros(plant.n_inputs), p)  # the input enters θ'' only; no α depends on θ'

        def d(expr):
            return total_derivative(expr, X, drift, sig.t)

        z1, alpha1 = step1(c, q, sig.yr)
        z2 = dq - alpha1
        dalpha1 = d(alpha1)
        alpha2 = step2(c, plant, p, q, dq, z1, z2, dalpha1)
        z3 = theta - alpha2
        dalpha2 = d(alpha2)
        alpha3 = step3(c, plant, p, q, z2, z3, dalpha2)
        z4 = dtheta - alpha3
        dalpha3 = d(alpha3)
        u = step4(c, plant, p, q, theta, z3, z4, dalpha3)

        internals = {}
        for j in range(plant.joints):
            sfx = plant.suffix(j)
            for name, v in (("z1", z1), ("z2", z2), ("z3", z3), ("z4", z4), ("alpha1", alpha1), ("alpha2", alpha2),
                            ("alpha3", alpha3), ("dalpha1", dalpha1), ("dalpha2", dalpha2), ("dalpha3", dalpha3)):
                internals[f"{name}{sfx}"] = v[j]
        steps = {"alpha1": alpha1, "alpha2": alpha2, "alpha3": alpha3, "u": u}
        return ControllerLaw(ca.SX.sym("no_state", 0), [], ca.SX(0, 1), u, internals, steps)
