"""The paper's adaptive neural output-feedback DSC controller (docs/model.md §3).

One function per design step, with the paper's names.  Each filter
τ_i z_i' + z_i = α_{i-1} supplies z_i' = (α_{i-1} - z_i)/τ_i from its own state,
so no α is ever differentiated: that is the point of dynamic surface control.
On an arm with several joints every joint runs the four steps on its own
coordinates, filters, networks and robust terms (a decentralised extension,
not in the paper); a gain given as one number serves every joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import casadi as ca
from omegaconf import MISSING

from flexlab.config.schema import SearchRange
from flexlab.control.base import LUENBERGER, Controller, ControllerLaw, LoopSignals
from flexlab.model import rbf
from flexlab.model.flexible_joint import FlexibleJointArm
from flexlab.model.parameters import elements, entry
from flexlab.model.plant import Signal
from flexlab.registry import register_controller
from flexlab.registry.rules import Rule, number_per_joint, one_of, positive_per_joint, within


@dataclass
class NNDSCConfig:
    """The keys of ``controller`` when controller=nn_dsc (docs/model.md §3); the values live in its YAML options."""

    name: str = "nn_dsc"
    # Gains, filter constants and robust terms: one number (every joint) or one per joint.
    c1: Any = MISSING
    c2: Any = MISSING
    c3: Any = MISSING
    c4: Any = MISSING
    # [choice] the printed r2 = r4 = 0.2 read as both adaptation gains gamma and eta.
    gamma2: Any = MISSING
    gamma4: Any = MISSING
    eta2: Any = MISSING
    eta4: Any = MISSING
    sigma2: Any = MISSING
    sigma4: Any = MISSING
    delta2: Any = MISSING
    delta4: Any = MISSING  # not printed: taken equal to delta2
    # [choice] printed tau1, tau2, tau3 = 0.01, 3, 2 shifted by one index onto
    # the filters of alpha1, alpha2, alpha3 (tau2, tau3, tau4).
    tau2: Any = MISSING
    tau3: Any = MISSING
    tau4: Any = MISSING
    rbf: rbf.RBFConfig = field(default_factory=rbf.RBFConfig)
    # Initial weights; null = `weight_init` in every entry (the paper: ones).
    W0: Optional[List[float]] = None
    theta0: Optional[List[float]] = None
    weight_init: float = 1.0
    eps2_0: Any = MISSING
    eps4_0: Any = MISSING
    # [choice] "full": the networks stand in for all of f2, f4 (the default);
    # "residual": nominal f2, f4 are compensated, the networks learn the mismatch.
    nn_target: str = "full"
    # [choice] RBF inputs on an arm: "own" (x̂1, x̂3 of the joint, as in the paper) | "all" (every joint's).
    rbf_inputs: str = "own"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = field(default_factory=dict)


def one_weight_per_centre(name: str) -> Rule:
    """``name`` (initial weights) is null or has one entry per RBF centre; checked after the centres' own rules."""
    return Rule(name, lambda v, node: v is None or len(v) == rbf.size(node.rbf),
                "must have one entry per RBF centre (rbf.nodes, or len(rbf.centres))")


def step1(c, j: int, y, yr, z2, xhat2):
    """s1 = y - yr, α1 = -c1 s1 + ẏr, filter τ2 z2' + z2 = α1, s2 = x̂2 - z2."""
    s1 = y - yr[0]
    alpha1 = -entry(c.c1, j) * s1 + yr[1]
    dz2 = (alpha1 - z2) / entry(c.tau2, j)
    s2 = xhat2 - z2
    return s1, alpha1, dz2, s2


def step2(c, j: int, l, e1, s1, s2, dz2, z3, xhat3, W_hat, eps2_hat, phi, f2_known):
    """α2 = -c2 s2 - s1 - Ŵᵀφ - ε̂2 tanh(s2/δ2) - l2 e1 + z2', with its adaptive laws."""
    delta2, sigma2 = entry(c.delta2, j), entry(c.sigma2, j)
    alpha2 = (-entry(c.c2, j) * s2 - s1 - f2_known - ca.dot(W_hat, phi)
              - eps2_hat * ca.tanh(s2 / delta2) - l[1] * e1 + dz2)
    dW_hat = entry(c.gamma2, j) * (s2 * phi - sigma2 * W_hat)
    deps2_hat = entry(c.eta2, j) * (s2 * ca.tanh(s2 / delta2) - sigma2 * eps2_hat)
    dz3 = (alpha2 - z3) / entry(c.tau3, j)
    s3 = xhat3 - z3
    return alpha2, dW_hat, deps2_hat, dz3, s3


def step3(c, j: int, l, e1, s2, s3, dz3, z4, xhat4):
    """α3 = -c3 s3 - s2 - l3 e1 + z3', filter τ4 z4' + z4 = α3, s4 = x̂4 - z4."""
    alpha3 = -entry(c.c3, j) * s3 - s2 - l[2] * e1 + dz3
    dz4 = (alpha3 - z4) / entry(c.tau4, j)
    s4 = xhat4 - z4
    return alpha3, dz4, s4


def step4(c, j: int, l, e1, J, s3, s4, dz4, theta_hat, eps4_hat, phi, f4_known):
    """u = J(-c4 s4 - s3 - θ̂ᵀφ - ε̂4 tanh(s4/δ4) - l4 e1 + z4'), with its adaptive laws."""
    delta4, sigma4 = entry(c.delta4, j), entry(c.sigma4, j)
    u = J * (-entry(c.c4, j) * s4 - s3 - f4_known - ca.dot(theta_hat, phi)
             - eps4_hat * ca.tanh(s4 / delta4) - l[3] * e1 + dz4)
    dtheta_hat = entry(c.gamma4, j) * (s4 * phi - sigma4 * theta_hat)
    deps4_hat = entry(c.eta4, j) * (s4 * ca.tanh(s4 / delta4) - sigma4 * eps4_hat)
    return u, dtheta_hat, deps4_hat


@register_controller
class NNDSC(Controller):
    """Output feedback through the Luenberger observer; RBF networks for f2, f4; DSC filters."""

    name = "nn_dsc"
    schema = NNDSCConfig
    rules = [
        *within("rbf", rbf.RULES),
        *(positive_per_joint(k) for k in ("c1", "c2", "c3", "c4", "gamma2", "gamma4", "eta2", "eta4",
                                          "sigma2", "sigma4", "delta2", "delta4", "tau2", "tau3", "tau4")),
        number_per_joint("eps2_0"), number_per_joint("eps4_0"),
        one_weight_per_centre("W0"), one_weight_per_centre("theta0"),
        one_of("nn_target", ["full", "residual"]), one_of("rbf_inputs", ["own", "all"]),
    ]
    reference_order = 1  # yr and yr'
    complexity_role = "dsc"
    per_joint = ("c1", "c2", "c3", "c4", "gamma2", "gamma4", "eta2", "eta4", "sigma2", "sigma4", "delta2", "delta4",
                 "tau2", "tau3", "tau4", "eps2_0", "eps4_0", "rbf.width")

    @classmethod
    def supports(cls, plant):
        """Flexible-joint arms only: the four steps are the paper's canonical form, four states per joint."""
        if not isinstance(plant, FlexibleJointArm):
            return "it is designed for flexible-joint arms (four states per joint, the paper's canonical form)"
        return None

    def estimator(self):
        """The Luenberger observer: the law is output feedback on its estimate."""
        return LUENBERGER

    def describe(self) -> str:
        """'NN-DSC, c = [..], τ = [..], N RBF centres, nn_target = ..'."""
        c = self.cfg
        return (f"NN-DSC, c = [{c.c1}, {c.c2}, {c.c3}, {c.c4}], τ = [{c.tau2}, {c.tau3}, {c.tau4}], "
                f"{rbf.size(c.rbf)} RBF centres, nn_target = {c.nn_target}")

    def build(self, c, sig: LoopSignals) -> ControllerLaw:
        """The four steps per joint over the states [z2, z3, z4, Ŵ, ε̂2, θ̂, ε̂4] (joint after joint)."""
        plant = sig.plant
        n, N = plant.joints, rbf.size(c.rbf)
        form = sig.form
        coord = [plant.coordinate(sig.xhat, k) for k in range(4)]  # x̂1 .. x̂4, one entry per joint
        e1 = sig.e1
        J = elements(plant.motor_inertia(sig.nominal)) if n > 1 else [plant.motor_inertia(sig.nominal)]
        F_known = form.F(sig.xhat, sig.nominal) if c.nn_target == "residual" else None
        if c.rbf_inputs == "all":
            Z_all = ca.vertcat(*(ca.vertcat(coord[0][j], coord[2][j]) for j in range(n)))

        states, symbols, rhs, start, u = [], [], [], [], []
        internals, steps, alphas = {}, {}, []
        for j in range(n):
            sfx = plant.suffix(j)
            z2, z3, z4 = (ca.SX.sym(f"z{k}{sfx}") for k in (2, 3, 4))
            W_hat, eps2_hat = ca.SX.sym(f"W_hat{sfx}", N), ca.SX.sym(f"eps2_hat{sfx}")
            theta_hat, eps4_hat = ca.SX.sym(f"theta_hat{sfx}", N), ca.SX.sym(f"eps4_hat{sfx}")
            Z = Z_all if c.rbf_inputs == "all" else ca.vertcat(coord[0][j], coord[2][j])
            phi = rbf.basis(Z, c.rbf, j)
            f2_known = F_known[4 * j + 1] if F_known is not None else 0
            f4_known = F_known[4 * j + 3] if F_known is not None else 0
            yr = [d[j] for d in sig.yr]
            l = sig.gain(j)

            s1, alpha1, dz2, s2 = step1(c, j, sig.y[j], yr, z2, coord[1][j])
            alpha2, dW_hat, deps2_hat, dz3, s3 = step2(c, j, l, e1[j], s1, s2, dz2, z3, coord[2][j], W_hat,
                                                       eps2_hat, phi, f2_known)
            alpha3, dz4, s4 = step3(c, j, l, e1[j], s2, s3, dz3, z4, coord[3][j])
            u_j, dtheta_hat, deps4_hat = step4(c, j, l, e1[j], J[j], s3, s4, dz4, theta_hat, eps4_hat, phi,
                                               f4_known)

            symbols += [z2, z3, z4, W_hat, eps2_hat, theta_hat, eps4_hat]
            rhs += [dz2, dz3, dz4, dW_hat, deps2_hat, dtheta_hat, deps4_hat]
            states += ([Signal(f"z{k}{sfx}", "", f"filter $z_{k}$", "filters") for k in (2, 3, 4)]
                       + [Signal(f"W_hat{i + 1}{sfx}", "", f"$\\hat W_{i + 1}$", "weights") for i in range(N)]
                       + [Signal(f"eps2_hat{sfx}", "", "$\\hat\\varepsilon_2$", "robust_terms")]
                       + [Signal(f"theta_hat{i + 1}{sfx}", "", f"$\\hat\\theta_{i + 1}$", "weights") for i in range(N)]
                       + [Signal(f"eps4_hat{sfx}", "", "$\\hat\\varepsilon_4$", "robust_terms")])
            W0 = c.W0 if c.W0 is not None else c.weight_init * ca.DM.ones(N)
            theta0 = c.theta0 if c.theta0 is not None else c.weight_init * ca.DM.ones(N)
            start += [0, 0, 0, W0, c.eps2_0, theta0, c.eps4_0]
            alphas.append((alpha1, alpha2, alpha3))
            u.append(u_j)
            internals.update({
                f"s1{sfx}": s1, f"s2{sfx}": s2, f"s3{sfx}": s3, f"s4{sfx}": s4,
                f"z2{sfx}": z2, f"z3{sfx}": z3, f"z4{sfx}": z4,
                f"alpha1{sfx}": alpha1, f"alpha2{sfx}": alpha2, f"alpha3{sfx}": alpha3,
                f"W_hat_norm{sfx}": ca.norm_2(W_hat), f"theta_hat_norm{sfx}": ca.norm_2(theta_hat),
                f"eps2_hat{sfx}": eps2_hat, f"eps4_hat{sfx}": eps4_hat,
            })
        state = ca.vertcat(*symbols)
        steps = {f"alpha{k + 1}": ca.vertcat(*(a[k] for a in alphas)) for k in range(3)}
        steps["u"] = ca.vertcat(*u)
        return ControllerLaw(state, states, ca.vertcat(*rhs), ca.vertcat(*u), internals, steps,
                             _filter_start(state, ca.vertcat(*start), alphas, 3 + 2 * N + 2))


def _filter_start(state, start, alphas, per_joint: int):
    """z2 = α1(0); then z3 = α2(0) with that z2 (so z2' = 0); then z4 = α3(0) — for every joint, in order."""
    start = ca.SX(start)
    for k in range(3):
        values = [ca.substitute(a[k], state, start) for a in alphas]
        for j, v in enumerate(values):
            start[per_joint * j + k] = v
    return start
