"""Claims P1 and P2 (docs/claims.md): the observer's design and its convergence certificates.

P1, P2a and P2b need only the model (``run.mode: certify`` runs them alone);
P2c compares the certified decay rate with the simulated observer error.
Each certificate is a *sufficient* test: when it is not met the verdict says
which step of the argument broke, and only a provably impossible certificate
(an unstable system inside the Jacobian hull) is reported as ``fails`` for P2b.

These claims are about the Luenberger observer in the plant's canonical form.
A loop without it gets P1 for the estimator it has (the ESO's error matrix,
:func:`judge_eso_hurwitz`) and ``not applicable`` for P2a–c, or ``not
applicable`` throughout for state feedback (:func:`observer_not_applicable`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexlab.analysis.observer_certificate import (
    JacobianPolytope, LMICertificate, NormBound, norm_bound_test, observer_polytope, polytopic_lmi)
from flexlab.claims.claim import Claim, Verdict, not_applicable
from flexlab.config.schema import FlexlabConfig
from flexlab.model.disturbance import active
from flexlab.model.observer import error_matrix, gain_matrix, in_configured_convention
from flexlab.model.observer_design import linearisation, observer_gain
from flexlab.model.plant import CanonicalForm, PlantParams
from flexlab.runs.runfiles import jsonable
from flexlab.sim.closed_loop import realism, sampling
from flexlab.sim.result import SimResult
from flexlab.system import operating_box, plant_model

P1_STATEMENT = "The gains l_i are chosen so that A is strictly Hurwitz (Sec. 2)."
P2A_STATEMENT = "The observer error converges (eq. 5–9), by the Lyapunov argument with a Lipschitz bound on F."
P2A_CHECK = ("λmin(Q) > 2γ‖P‖ with Aᵀ P + P A = -Q, Q = I (python-control lyap), "
             "γ = sup ‖∂F/∂X‖₂ over the operating box; holds if the margin λmin(Q) - 2γ‖P‖ > 0")
P2B_STATEMENT = "The observer error converges (eq. 5–9) for every Jacobian ∂F/∂X over the operating box."
P2B_CHECK = ("polytopic LMI: P ≻ 0, (A + D_i)ᵀ P + P (A + D_i) ⪯ -2αP at the Jacobian hull's vertices, "
             "α maximised by bisection (cvxpy), certificate re-checked by eigenvalues; holds if α > 0")
P2C_STATEMENT = "The observer error decays at least at the certified rate α of P2b."
P2C_CHECK = ("‖E(t)‖_P <= ‖E(0)‖_P e^(-αt) along the simulation, where ‖E‖ > claims.decay_noise_floor "
             "and x, x̂ stay in the box; value = slowest average rate min_t -ln(‖E(t)‖_P/‖E(0)‖_P)/t; "
             "least-squares fit of ln‖E(t)‖ in the detail")
EVIDENCE_VERTICES = 16  # vertex matrices written out in the evidence (beyond: their count only)
P1_CHECK = "eigenvalues of A = A0 - L C for the gain the observer uses; holds if max Re λ(A) < 0"


@dataclass(frozen=True)
class ObserverAnalysis:
    """Everything P1/P2 are judged on, computed once from the config."""

    L: np.ndarray  # gain used per block, (blocks, block size), minus_L_in_A convention
    A: np.ndarray  # A0 - L C
    nominal: PlantParams
    form: CanonicalForm
    box: tuple[np.ndarray, np.ndarray]
    polytope: JacobianPolytope
    norm_bound: NormBound
    lmi: LMICertificate | None  # None: the hull has more vertices than claims.max_hull_vertices


_ANALYSES: dict[str, ObserverAnalysis] = {}  # this process's analyses by what they depend on
_KEPT = 8


def analyse_observer(cfg: FlexlabConfig) -> ObserverAnalysis:
    """Gain, A, Jacobian hull over the box and both certificates, from the nominal model.

    A function of ``plant``, ``observer`` and ``claims`` alone, so it is computed once per process
    for them: the jobs of a sweep over controller gains (one worker runs many) share one LMI.
    """
    key = json.dumps(jsonable({k: dataclasses.asdict(getattr(cfg, k)) for k in ("plant", "observer", "claims")}),
                     sort_keys=True)
    if key not in _ANALYSES:
        if len(_ANALYSES) >= _KEPT:
            _ANALYSES.pop(next(iter(_ANALYSES)))
        _ANALYSES[key] = _analyse(cfg)
    return _ANALYSES[key]


def _analyse(cfg: FlexlabConfig) -> ObserverAnalysis:
    c = cfg.claims
    plant = plant_model(cfg)
    form = plant.canonical_form(cfg.observer.coupling)
    nominal = plant.params(None, nominal=True)
    L = observer_gain(cfg.observer, form, nominal)
    A = error_matrix(L, form)
    box = operating_box(cfg, plant)
    polytope = observer_polytope(form, nominal, *box, grid=c.jacobian_grid, samples=c.hull_samples, seed=c.seed,
                                 max_vertices=c.max_hull_vertices)
    lmi = (polytopic_lmi(A, polytope.vertices, c.lmi_solver, c.lmi_alpha_tol, c.lmi_max_condition)
           if polytope.vertices else None)
    return ObserverAnalysis(L, A, nominal, form, box, polytope, norm_bound_test(A, polytope), lmi)


def _gain_list(L: np.ndarray) -> list:
    """One block's gain as a list; several blocks as a list of lists."""
    return L[0].tolist() if len(L) == 1 else L.tolist()


def _complex_list(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in sorted(values, key=lambda z: (-np.real(z), np.imag(z)))]


def _fmt_complex(z: complex) -> str:
    return f"{z.real:+.4g}" if abs(z.imag) < 1e-12 else f"{z.real:+.4g}{z.imag:+.4g}j"


def _char_poly(coefficients) -> str:
    """Monic polynomial [1, a1, ..., an] as 's^n + a1 s^(n-1) + ... + an'."""
    n = len(coefficients) - 1
    text = f"s^{n}"
    for k, a in enumerate(coefficients[1:], start=1):
        mono = {0: "", 1: " s"}.get(n - k, f" s^{n - k}")
        text += f" {'-' if a < 0 else '+'} {abs(a):.4g}{mono}"
    return text


def judge_hurwitz(cfg: FlexlabConfig, a: ObserverAnalysis) -> Claim:
    """P1: eigenvalues and characteristic polynomial of A for the gain used."""
    eig = np.linalg.eigvals(a.A)
    worst = eig[np.argmax(eig.real)]
    poly = np.real(np.poly(a.A))
    L_cfg = in_configured_convention(_gain_list(a.L), cfg.observer)
    source = ("observer.L" if cfg.observer.gain == "paper"
              else f"placed: eig(A0 + dF/dX(0) - L C) = {cfg.observer.poles}")
    evidence = {
        "gain": cfg.observer.gain, "sign_convention": cfg.observer.sign_convention,
        "L_minus_L_in_A": _gain_list(a.L), "L_configured_convention": L_cfg.tolist(),
        "A": a.A.tolist(), "eigenvalues": _complex_list(eig), "char_poly": poly.tolist(),
    }
    if cfg.observer.gain == "placed":
        evidence["requested_poles"] = list(cfg.observer.poles)
        evidence["placed_eigenvalues"] = _complex_list(
            np.linalg.eigvals(linearisation(a.form, a.nominal) - gain_matrix(a.L, a.form) @ a.form.C))
    holds = bool(worst.real < 0)
    verdict = Verdict.HOLDS if holds else Verdict.FAILS
    detail = (f"L = {np.round(L_cfg, 4).tolist()} ({source}); A has char. poly {_char_poly(poly)} and "
              f"eigenvalues {', '.join(_fmt_complex(z) for z in sorted(eig, key=lambda z: -z.real))}: "
              + ("A is Hurwitz" if holds
                 else f"A is NOT Hurwitz (eigenvalue {_fmt_complex(worst)} in the right half-plane)"))
    return Claim("P1", P1_STATEMENT, P1_CHECK, verdict, float(worst.real), 0.0, detail, evidence)


def _hull_evidence(a: ObserverAnalysis) -> dict:
    p = a.polytope
    return {
        "box_lower": a.box[0].tolist(), "box_upper": a.box[1].tolist(), "coordinates": list(a.form.names),
        "varying_entries": [{"entry": [i + 1, j + 1], "depends_on": [a.form.names[k] for k in p.depends_on[(i, j)]],
                             "min": float(p.lower[i, j]), "max": float(p.upper[i, j])} for i, j in p.varying],
        "vertex_count": p.vertex_count,
        "vertices": [D.tolist() for D in p.vertices] if len(p.vertices) <= EVIDENCE_VERTICES else None,
        "hull_samples": p.samples, "hull_violation": p.hull_violation,
    }


def _hull_problem(p: JacobianPolytope, cfg: FlexlabConfig) -> str | None:
    if p.hull_violation > cfg.claims.hull_tol:
        return (f"{p.samples} sampled Jacobians lie up to {p.hull_violation:.3g} outside the vertices' hull "
                f"(claims.hull_tol = {cfg.claims.hull_tol:g}): the hull is not trusted")
    return None


def judge_norm_bound(cfg: FlexlabConfig, a: ObserverAnalysis) -> Claim:
    """P2a: the paper's Lyapunov argument with the Lipschitz bound γ."""
    nb = a.norm_bound
    evidence = {"gamma": nb.gamma, "gamma_sampled": a.polytope.sampled_gamma, "lambda_min_Q": nb.lambda_min_Q,
                "P_norm": nb.P_norm, "margin": nb.margin, "rate": nb.rate,
                "P": None if nb.P is None else nb.P.tolist(), **_hull_evidence(a)}
    hull = _hull_problem(a.polytope, cfg)
    if hull:
        verdict, detail = Verdict.INCONCLUSIVE, hull
    elif not nb.hurwitz:
        verdict = Verdict.FAILS
        detail = (f"A is not Hurwitz, so no P ≻ 0 solves Aᵀ P + P A = -Q and the argument cannot start "
                  f"(γ = {nb.gamma:.4g}); a sufficient test, not a proof of divergence: see P2b")
    elif nb.margin > 0:
        verdict = Verdict.HOLDS
        detail = (f"λmin(Q) = {nb.lambda_min_Q:.4g} > 2γ‖P‖ = {2 * nb.gamma * nb.P_norm:.4g} "
                  f"(γ = {nb.gamma:.4g}, ‖P‖ = {nb.P_norm:.4g}): margin {nb.margin:.4g}, "
                  f"‖E‖ decays at >= {nb.rate:.4g}/s")
    else:
        verdict = Verdict.FAILS
        detail = (f"λmin(Q) = {nb.lambda_min_Q:.4g} <= 2γ‖P‖ = {2 * nb.gamma * nb.P_norm:.4g} "
                  f"(γ = {nb.gamma:.4g}, ‖P‖ = {nb.P_norm:.4g}): margin {nb.margin:.4g}; the norm bound does not "
                  "certify convergence (a sufficient test, not a proof of divergence: see P2b)")
    return Claim("P2a", P2A_STATEMENT, P2A_CHECK, verdict, nb.margin, 0.0, detail, evidence)


def _all(n: int) -> str:
    return "both" if n == 2 else f"all {n}"


def judge_polytopic(cfg: FlexlabConfig, a: ObserverAnalysis) -> Claim:
    """P2b: one quadratic Lyapunov function for every Jacobian in the box, with decay rate α."""
    lmi = a.lmi
    if lmi is None:
        count = a.polytope.vertex_count
        return Claim("P2b", P2B_STATEMENT, P2B_CHECK, Verdict.INCONCLUSIVE, None, 0.0,
                     f"the Jacobian's interval hull has 2^{len(a.polytope.varying)} = {count} vertices "
                     f"({len(a.polytope.varying)} entries of ∂F/∂X vary over the box), more than "
                     f"claims.max_hull_vertices = {cfg.claims.max_hull_vertices}: the LMI was not attempted",
                     {"status": "too_many_vertices", "vertex_count": count, **_hull_evidence(a)})
    systems = [a.A + D for D in a.polytope.vertices]
    evidence = {"status": lmi.status, "alpha": lmi.alpha, "alpha_solver": lmi.alpha_solver,
                "alpha_upper": lmi.alpha_upper, "solves": lmi.solves, "solver": cfg.claims.lmi_solver,
                "vertex_eigenvalues": [_complex_list(np.linalg.eigvals(M)) for M in systems],
                "vertex_max_real": lmi.vertex_max_real,
                "P": None if lmi.P is None else lmi.P.tolist(), "P_eigenvalues": lmi.P_eigenvalues,
                **_hull_evidence(a)}
    vertices = len(systems)
    hull = _hull_problem(a.polytope, cfg)
    if hull:
        verdict, detail = Verdict.INCONCLUSIVE, hull
    elif lmi.status == "vertex_unstable":
        k = int(np.argmax(lmi.vertex_max_real))
        detail = (f"A + D at vertex {k + 1} of {vertices} has max Re λ = {lmi.vertex_max_real[k]:+.4g}: an unstable "
                  "system inside the Jacobian hull, so no quadratic certificate over this box can exist")
        # With one varying entry every vertex is an attained Jacobian (an extreme of a continuous
        # function on the box); corners of a multi-entry interval hull need not be.
        attained = len(a.polytope.varying) <= 1
        verdict = Verdict.FAILS if attained else Verdict.INCONCLUSIVE
        if not attained:
            detail += "; that corner of the interval hull need not be an attained Jacobian"
    elif lmi.status == "certified":
        verdict = Verdict.HOLDS
        detail = (f"A + D_i Hurwitz at {_all(vertices)} vertices (max Re λ = {max(lmi.vertex_max_real):+.4g}); "
                  f"P found with eig(P) in [{min(lmi.P_eigenvalues):.4g}, {max(lmi.P_eigenvalues):.4g}], "
                  f"decay rate α = {lmi.alpha:.4g}/s re-checked by generalised eigenvalues "
                  f"(solver's bisection: {lmi.alpha_solver:.4g}, upper bound {lmi.alpha_upper:.4g})")
    else:
        verdict = Verdict.INCONCLUSIVE
        detail = (f"A + D_i Hurwitz at {_all(vertices)} vertices, but no common P with α > 0 was found "
                  f"(solver {cfg.claims.lmi_solver}, P ⪯ {cfg.claims.lmi_max_condition:g} I): "
                  "not certified, not refuted")
    return Claim("P2b", P2B_STATEMENT, P2B_CHECK, verdict, lmi.alpha, 0.0, detail, evidence)


def _mismatch(nominal: PlantParams, true: dict[str, float]) -> list[str]:
    def numbers(v):
        return ca.DM(v).full().ravel()

    return [f"{name} {numbers(nominal[name]).tolist()} vs {numbers(value).tolist()}" for name, value in true.items()
            if not np.allclose(numbers(nominal[name]), numbers(value), rtol=1e-12, atol=0)]


def _forcing(cfg: FlexlabConfig) -> list[str]:
    """What besides model mismatch drives E' = (A + D) E: sensor noise (- L n(t)), an unmodelled disturbance,
    a digital implementation (the observer stepped by forward Euler on held, quantised samples)."""
    noise, _, disturbance = realism(cfg)
    out = []
    if noise.std != 0:
        out.append(f"sensor noise (std {noise.std:g}) through -L n(t)")
    if active(disturbance):
        out.append(f"the {disturbance.channel} disturbance d(t)")
    digital = sampling(cfg)
    if digital is not None:
        out.append(f"the sampled-data observer ({digital.rate_hz:g} Hz, forward Euler, zero-order hold"
                   + (f", {digital.counts_per_rev}-count encoder" if digital.counts_per_rev else "") + ")")
    return out


def judge_decay(cfg: FlexlabConfig, a: ObserverAnalysis, result: SimResult, layout, true: dict[str, float]) -> Claim:
    """P2c: the simulated error against the certified envelope ‖E(t)‖_P <= ‖E(0)‖_P e^(-αt).

    ``layout`` names the estimated states, their estimates and errors; ``true`` the plant
    parameters the loop ran with.
    """
    status = a.lmi.status if a.lmi is not None else "too_many_vertices"
    alpha = a.lmi.alpha if status == "certified" else math.nan
    sig = result.signals
    pairs = layout.estimates
    E = np.column_stack([sig[pair.error] for pair in pairs])
    x = np.column_stack([sig[pair.true] for pair in pairs])
    xhat = np.column_stack([sig[pair.estimate] for pair in pairs])
    lo, hi = a.box
    inside = np.all((x >= lo) & (x <= hi) & (xhat >= lo) & (xhat <= hi) & np.isfinite(E), axis=1)
    norm = np.linalg.norm(E, axis=1)
    clean = inside & (norm > cfg.claims.decay_noise_floor)
    end = int(np.argmin(clean)) if not clean.all() else len(clean)  # the first sample that is not clean
    t, norm, E = result.t[:end], norm[:end], E[:end]
    notes = []
    if end < len(result.t):
        why = "left the operating box" if not inside[end] else "reached the noise floor"
        notes.append(f"E used up to t = {result.t[end]:.4g} s (the trajectory {why})")
    fit = float(-np.polyfit(t, np.log(norm), 1)[0]) if len(t) >= 3 else math.nan
    evidence = {"alpha_certified": alpha, "fitted_rate": fit, "t_used": float(t[-1]) if len(t) else 0.0,
                "noise_floor": cfg.claims.decay_noise_floor}
    mismatch = _mismatch(a.nominal, true)
    forcing = _forcing(cfg)
    if len(t) < 3:
        return Claim("P2c", P2C_STATEMENT, P2C_CHECK, Verdict.INCONCLUSIVE, math.nan, alpha,
                     "; ".join(["fewer than 3 samples of E above the noise floor inside the box: nothing to fit",
                                *notes]), evidence)
    if math.isnan(alpha):
        return Claim("P2c", P2C_STATEMENT, P2C_CHECK, Verdict.INCONCLUSIVE, fit, alpha,
                     "; ".join([f"no certified α (P2b: {status}) to compare with; fitted decay rate of "
                                f"‖E‖ {fit:.4g}/s", *notes]), evidence)
    P = a.lmi.P
    V = np.einsum("ti,ij,tj->t", E, P, E)
    rates = -0.5 * np.log(V[1:] / V[0]) / t[1:]
    worst = int(np.argmin(rates))
    observed = float(rates[worst])
    evidence.update(observed_rate=observed, t_slowest=float(t[1:][worst]))
    comparison = (f"slowest average decay of ‖E‖_P {observed:.4g}/s (at t = {t[1:][worst]:.4g} s) vs certified "
                  f"α = {alpha:.4g}/s; least-squares fit of ln‖E‖: {fit:.4g}/s")
    needed = cfg.claims.decay_min_time_constants / alpha
    if t[-1] - t[0] < needed:
        comparison += (f"; E is usable over {t[-1] - t[0]:.3g} s only, less than claims.decay_min_time_constants = "
                       f"{cfg.claims.decay_min_time_constants:g} certified time constants ({needed:.3g} s): too little "
                       "data to judge a decay rate")
        return Claim("P2c", P2C_STATEMENT, P2C_CHECK, Verdict.INCONCLUSIVE, observed, alpha,
                     "; ".join([comparison, *notes]), evidence)
    if mismatch or forcing:
        verdict = Verdict.INCONCLUSIVE
        if mismatch:
            comparison += ("; nominal ≠ true parameters (" + ", ".join(mismatch) + ") add a forcing term "
                           "F_true(X) - F_nominal(X) + (B_true - B_nominal) u to the error dynamics, which the "
                           "certificate does not cover")
        if forcing:
            comparison += "; " + " and ".join(forcing) + " force the error dynamics, which the certificate does not cover"
    elif observed >= alpha * (1 - cfg.claims.decay_rtol):
        verdict = Verdict.HOLDS
    else:
        verdict = Verdict.FAILS
        comparison += ": the simulated error decays slower than certified, so the simulation refutes the certificate"
    return Claim("P2c", P2C_STATEMENT, P2C_CHECK, verdict, observed, alpha, "; ".join([comparison, *notes]), evidence)


def judge_design(cfg: FlexlabConfig, analysis: ObserverAnalysis | None = None) -> list[Claim]:
    """P1, P2a, P2b of the configured Luenberger observer: the claims that need only the model."""
    plant = plant_model(cfg)
    if plant.canonical_form() is None:
        return observer_not_applicable(f"plant '{plant.name}' ({plant.kind}) has no canonical form, so there is "
                                       "no Luenberger observer to design", include_decay=False)
    a = analysis if analysis is not None else analyse_observer(cfg)
    return [judge_hurwitz(cfg, a), judge_norm_bound(cfg, a), judge_polytopic(cfg, a)]


def observer_not_applicable(reason: str, include_p1: bool = True, include_decay: bool = True) -> list[Claim]:
    """P1 (optionally), P2a, P2b (and P2c) as ``not applicable``, with the reason."""
    claims = [not_applicable("P1", P1_STATEMENT, P1_CHECK, reason)] if include_p1 else []
    claims += [not_applicable("P2a", P2A_STATEMENT, P2A_CHECK, reason),
               not_applicable("P2b", P2B_STATEMENT, P2B_CHECK, reason)]
    if include_decay:
        claims.append(not_applicable("P2c", P2C_STATEMENT, P2C_CHECK, reason))
    return claims


def judge_eso_hurwitz(A: np.ndarray) -> Claim:
    """P1 for an ESO: its linear error matrix A_e = [-β | shift] (per joint) is strictly Hurwitz."""
    eig = np.linalg.eigvals(A)
    worst = eig[np.argmax(eig.real)]
    holds = bool(worst.real < 0)
    poly = np.real(np.poly(A[:5, :5]))  # the first joint's block (the only one for a single link)
    whose = "" if A.shape[0] == 5 else " (joint 1's block)"
    detail = (f"the ESO's error matrix A_e = [-β | shift] has char. poly {_char_poly(poly)}{whose} and "
              f"eigenvalues {', '.join(_fmt_complex(z) for z in sorted(set(np.round(eig, 9)), key=lambda z: -z.real))}: "
              + ("A_e is Hurwitz" if holds else f"A_e is NOT Hurwitz (eigenvalue {_fmt_complex(worst)})"))
    evidence = {"A": A.tolist(), "eigenvalues": _complex_list(eig), "char_poly": poly.tolist()}
    return Claim("P1", "The estimator's gains make its error dynamics strictly Hurwitz (the ESO's β, ref. [7]).",
                 "eigenvalues of the ESO's error matrix A_e (ε = ξ - ẑ, lumped term held); holds if max Re λ < 0",
                 Verdict.HOLDS if holds else Verdict.FAILS, float(worst.real), 0.0, detail, evidence)


ESO_P2 = ("the loop's estimator is an extended state observer, whose error dynamics are linear "
          "(ε' = A_e ε + e5 ξ5', no mean-value polytope): P1 judges its matrix A_e, P5 its errors")


__all__ = ["ESO_P2", "ObserverAnalysis", "analyse_observer", "judge_decay", "judge_design", "judge_eso_hurwitz",
           "observer_not_applicable"]
