"""Certificates for the observer error E' = A E + F(X) - F(X̂) over an operating box.

If X and X̂ stay in a box (convex), F(X) - F(X̂) = D̄ E with
D̄ = ∫₀¹ ∂F/∂X(X̂ + s E) ds, an average of Jacobians over the box.  (This is the
correct vector form of the paper's "mean-value theorem" step, eq. 8.)  So any
convex set holding every Jacobian over the box holds D̄ too, and a Lyapunov
inequality that holds at the set's vertices holds for the error system.

Three pieces, each with a plain numeric result:

* :func:`jacobian_polytope` -- the interval hull of ∂F/∂X over the box, found
  from the symbolic Jacobian (which entries depend on X is read off the
  expression; each such entry's range is found by a grid plus a bounded local
  polish), and checked against Jacobians sampled at random points.
* :func:`norm_bound_test` -- the paper's argument: Aᵀ P + P A = -Q (Q = I,
  which maximises λmin(Q)/λmax(P)) and the Lipschitz bound γ = sup ‖∂F/∂X‖₂;
  E → 0 if λmin(Q) > 2 γ ‖P‖.  ‖·‖₂ is convex, so its sup over the hull is at
  a vertex.
* :func:`polytopic_lmi` -- one P ≻ 0 with (A + D_i)ᵀ P + P (A + D_i) ⪯ -2αP at
  every vertex, α maximised by bisection (cvxpy), and the certificate re-checked
  by generalised eigenvalues (:func:`certified_rate`) rather than by trusting
  the solver's status.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexlab.model.plant import CanonicalForm, PlantParams



@dataclass(frozen=True)
class JacobianPolytope:
    """Interval hull {D : lower <= D <= upper} of ∂F/∂X over the box, and its check."""

    lower: np.ndarray  # (n, n) entrywise minimum over the box
    upper: np.ndarray  # (n, n) entrywise maximum over the box
    varying: list[tuple[int, int]]  # entries that depend on X
    depends_on: dict[tuple[int, int], list[int]]  # entry -> indices of X it depends on
    vertices: list[np.ndarray]  # the 2**len(varying) corner matrices (empty: more than max_vertices)
    samples: int  # random Jacobians checked against the hull
    hull_violation: float  # largest distance of a sampled entry outside [lower, upper]
    sampled_gamma: float  # largest ‖∂F/∂X‖₂ seen at the samples (<= the vertices' max)

    @property
    def vertex_count(self) -> int:
        """The hull's vertices: every combination of the varying entries' extremes."""
        return 2 ** len(self.varying)

    @property
    def entrywise_bound(self) -> np.ndarray:
        """M with |D_ij| <= M_ij for every D in the hull: ‖D‖₂ <= ‖M‖₂ bounds the norm without the vertices."""
        return np.maximum(np.abs(self.lower), np.abs(self.upper))


@dataclass(frozen=True)
class NormBound:
    """The Lipschitz/norm-bound test λmin(Q) > 2 γ ‖P‖ with Aᵀ P + P A = -Q."""

    hurwitz: bool  # the test needs A Hurwitz (otherwise no P > 0 exists)
    P: np.ndarray | None
    lambda_min_Q: float
    P_norm: float  # ‖P‖₂ (nan if A is not Hurwitz)
    gamma: float  # max over the hull's vertices of ‖D_i‖₂
    margin: float  # λmin(Q) - 2 γ ‖P‖ (nan if A is not Hurwitz)

    @property
    def rate(self) -> float:
        """Decay rate of ‖E‖ the test certifies: margin / (2 λmax(P)), if margin > 0."""
        return self.margin / (2 * self.P_norm) if self.margin > 0 else math.nan


@dataclass(frozen=True)
class LMICertificate:
    """Result of the polytopic LMI with bisection on the decay rate α."""

    status: str  # "certified" | "vertex_unstable" | "infeasible"
    vertex_max_real: list[float]  # max Re λ(A + D_i), one per vertex
    alpha_upper: float  # min_i of -max Re λ(A + D_i): no α above this can exist
    alpha_solver: float  # largest α the solver reported feasible (nan if none)
    alpha: float  # α certified by the eigenvalue re-check of P (nan if no P)
    P: np.ndarray | None
    solves: int

    @property
    def P_eigenvalues(self) -> list[float]:
        """The eigenvalues of P (empty without a P): all positive for a certificate."""
        return [] if self.P is None else np.linalg.eigvalsh(self.P).tolist()


def _entry_range(expr: ca.SX, X: ca.SX, deps: list[int], lower: np.ndarray, upper: np.ndarray,
                 grid: int, samples: int, rng: np.random.Generator) -> tuple[float, float]:
    """Min and max of one Jacobian entry over the box: grid (or samples), then a bounded polish."""
    import scipy.optimize  # slow to import: only a varying Jacobian entry needs it

    centre = (lower + upper) / 2
    sub = ca.SX.sym("v", len(deps))
    full = ca.vertcat(*[sub[deps.index(k)] if k in deps else centre[k] for k in range(X.numel())])
    value = ca.substitute(expr, X, full)
    f = ca.Function("entry", [sub], [value, ca.gradient(value, sub)])
    lo, hi = lower[deps], upper[deps]
    if len(deps) <= 2:
        axes = np.meshgrid(*(np.linspace(a, b, grid) for a, b in zip(lo, hi)), indexing="ij")
        points = np.column_stack([a.ravel() for a in axes])
    else:
        points = lo + (hi - lo) * rng.random((samples, len(deps)))
    values = np.asarray(f.map(len(points))(points.T)[0]).ravel()
    extremes = []
    for sign in (1.0, -1.0):  # minimise sign * entry: first the minimum, then the maximum
        k = int(np.argmin(sign * values))

        def objective(v, sign=sign):
            val, grad = f(v)
            return sign * float(val), sign * np.asarray(grad).ravel()

        polished = scipy.optimize.minimize(objective, points[k], jac=True, method="L-BFGS-B",
                                           bounds=list(zip(lo, hi)))
        extremes.append(sign * min(float(polished.fun), sign * values[k]))
    return extremes[0], extremes[1]


def jacobian_polytope(J: ca.SX, X: ca.SX, lower, upper, grid: int = 401, samples: int = 2000,
                      seed: int = 0, max_vertices: int = 1024) -> JacobianPolytope:
    """The interval hull of the symbolic Jacobian ``J(X)`` over the box [lower, upper]."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    n_rows, n_cols = J.shape
    rng = np.random.default_rng(seed)
    J_of = ca.Function("J", [X], [J])
    centre_value = np.asarray(J_of((lower + upper) / 2))
    lo, hi = centre_value.copy(), centre_value.copy()
    depends: dict[tuple[int, int], list[int]] = {}
    for i, j in itertools.product(range(n_rows), range(n_cols)):
        deps = [k for k in range(X.numel()) if ca.depends_on(J[i, j], X[k])]
        if deps:
            depends[(i, j)] = deps
            lo[i, j], hi[i, j] = _entry_range(J[i, j], X, deps, lower, upper, grid, samples, rng)
    varying = list(depends)
    vertices = []
    corners = itertools.product((0, 1), repeat=len(varying)) if 2 ** len(varying) <= max_vertices else ()
    for corner in corners:
        D = centre_value.copy()
        for (i, j), pick in zip(varying, corner):
            D[i, j] = hi[i, j] if pick else lo[i, j]
        vertices.append(D)
    points = lower + (upper - lower) * rng.random((samples, X.numel()))
    sampled = np.asarray(J_of.map(samples)(points.T)).reshape(n_rows, samples, n_cols)  # [J(p1) | J(p2) | ...]
    sampled = np.transpose(sampled, (1, 0, 2))  # (samples, n_rows, n_cols)
    violation = float(np.max(np.maximum(sampled - hi, lo - sampled)))
    sampled_gamma = float(max(np.linalg.norm(Ds, 2) for Ds in sampled))
    return JacobianPolytope(lo, hi, varying, depends, vertices, samples, max(violation, 0.0), sampled_gamma)


def observer_polytope(form: CanonicalForm, p: PlantParams, lower, upper, **options) -> JacobianPolytope:
    """The hull of ∂F/∂X of the plant's canonical F (nominal parameters) over the box."""
    X = ca.SX.sym("X", form.A0.shape[0])
    return jacobian_polytope(ca.jacobian(form.F(X, p), X), X, lower, upper, **options)


def is_hurwitz(M: np.ndarray) -> bool:
    """Do all eigenvalues of ``M`` have a negative real part?"""
    return bool(np.max(np.linalg.eigvals(M).real) < 0)


def norm_bound_test(A: np.ndarray, polytope: JacobianPolytope) -> NormBound:
    """λmin(Q) > 2 γ ‖P‖ with Aᵀ P + P A = -Q, Q = I, P from python-control's ``lyap``."""
    gamma = float(max(np.linalg.norm(D, 2) for D in polytope.vertices) if polytope.vertices
                  else np.linalg.norm(polytope.entrywise_bound, 2))
    Q = np.eye(A.shape[0])
    if not is_hurwitz(A):
        return NormBound(False, None, 1.0, math.nan, gamma, math.nan)
    import control  # slow to import (scipy.signal, matplotlib): only a Hurwitz A needs it

    P = np.asarray(control.lyap(A.T, Q))  # lyap(a, q) solves a X + X aᵀ + q = 0
    P = (P + P.T) / 2
    P_norm = float(np.linalg.norm(P, 2))
    lambda_min_Q = float(np.linalg.eigvalsh(Q).min())
    return NormBound(True, P, lambda_min_Q, P_norm, gamma, lambda_min_Q - 2 * gamma * P_norm)


def certified_rate(matrices: list[np.ndarray], P: np.ndarray) -> float:
    """Largest α with Mᵢᵀ P + P Mᵢ ⪯ -2αP for every Mᵢ, by generalised eigenvalues.

    Independent of any solver: the largest μ with (Mᵀ P + P M) v = μ P v gives
    α = -μ/2.  Returns -inf if P is not positive definite.
    """
    import scipy.linalg  # slow to import: only the LMI's re-check needs it

    P = (P + P.T) / 2
    if np.linalg.eigvalsh(P).min() <= 0:
        return -math.inf
    rates = []
    for M in matrices:
        S = M.T @ P + P @ M
        mu = scipy.linalg.eigh((S + S.T) / 2, P, eigvals_only=True).max()
        rates.append(-mu / 2)
    return float(min(rates))


def polytopic_lmi(A: np.ndarray, vertices: list[np.ndarray], solver: str = "CLARABEL",
                  alpha_tol: float = 1e-4, max_condition: float = 1e6) -> LMICertificate:
    """Maximise α s.t. I ⪯ P ⪯ κI and (A + D_i)ᵀ P + P (A + D_i) ⪯ -2αP at every vertex."""
    import cvxpy as cp  # slow to import: only the LMI needs it

    systems = [A + D for D in vertices]
    vertex_max_real = [float(np.max(np.linalg.eigvals(M).real)) for M in systems]
    alpha_upper = -max(vertex_max_real)
    if alpha_upper <= 0:
        return LMICertificate("vertex_unstable", vertex_max_real, alpha_upper, math.nan, math.nan, None, 0)
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    alpha = cp.Parameter(nonneg=True)
    constraints = [P >> np.eye(n), P << max_condition * np.eye(n)]
    for M in systems:
        S = M.T @ P + P @ M
        constraints.append((S + S.T) / 2 + 2 * alpha * P << 0)
    problem = cp.Problem(cp.Minimize(0), constraints)

    def feasible(a: float) -> np.ndarray | None:
        alpha.value = a
        try:
            with warnings.catch_warnings():  # "inaccurate" is judged below, by eigenvalues
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver)
        except cp.error.SolverError:
            return None
        return P.value if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and P.value is not None else None

    solves, lo, hi = 1, 0.0, alpha_upper
    best = feasible(0.0)
    if best is None:
        return LMICertificate("infeasible", vertex_max_real, alpha_upper, math.nan, math.nan, None, solves)
    best_rate = certified_rate(systems, best)
    while hi - lo > alpha_tol:
        mid = (lo + hi) / 2
        candidate = feasible(mid)
        solves += 1
        if candidate is None:
            hi = mid
            continue
        lo = mid
        rate = certified_rate(systems, candidate)
        if rate > best_rate:
            best, best_rate = candidate, rate
    status = "certified" if best_rate > 0 else "infeasible"
    return LMICertificate(status, vertex_max_real, alpha_upper, lo, best_rate, (best + best.T) / 2, solves)
