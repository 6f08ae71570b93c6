"""P1/P2: the exact Jacobian, the Jacobian hull, both certificates, and the placed gain."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexlab import config as C
from flexlab.analysis.observer_certificate import (
    certified_rate, jacobian_polytope, norm_bound_test, observer_polytope, polytopic_lmi)
from flexlab.claims import Verdict, judge_design
from flexlab.claims.observer import analyse_observer
from flexlab.model.observer import error_matrix, gain_matrix
from flexlab.model.observer_design import jacobian_F, linearisation, placed_gain
from flexlab.sim import build_closed_loop

from tests.support.configs import single_link

_, FORM, PAPER = single_link(I=1.0, J=1.0, K=40.0, MgL=5.0)
PAPER_L = np.array([12.0, 40.0, -6.0, -32.0])
BOX = ([-np.pi, -1000.0, -4 * np.pi, -1000.0], [np.pi, 1000.0, 4 * np.pi, 1000.0])


def typed(*overrides):
    return C.to_typed(C.compose(["+experiment=paper", *overrides]))


def by_id(claims):
    return {c.id: c for c in claims}


positive = st.floats(0.2, 50.0)


@settings(max_examples=60, deadline=None)
@given(x=st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4), I=positive, J=positive, K=positive,
       MgL=st.floats(0.0, 20.0))
def test_jacobian_matches_central_differences(x, I, J, K, MgL):
    _, form, p = single_link(I, J, K, MgL)
    X = ca.SX.sym("X", 4)
    F = ca.Function("F", [X], [form.F(X, p)])
    x = np.asarray(x)
    h = 1e-6
    fd = np.column_stack([(np.asarray(F(x + h * e)) - np.asarray(F(x - h * e))).ravel() / (2 * h)
                          for e in np.eye(4)])
    exact = np.asarray(jacobian_F(form, p)(x))
    assert np.allclose(exact, fd, rtol=1e-6, atol=1e-6 * (1 + np.abs(exact).max()))


def test_paper_hull_is_the_segment_in_cos_x1():
    hull = observer_polytope(FORM, PAPER, *BOX)
    # Found from the expression, not assumed: only entry (2,1) varies, and only with x1.
    assert hull.varying == [(1, 0)] and hull.depends_on == {(1, 0): [0]}
    # -(MgL/I) cos x1 - K/I over |x1| <= pi spans [-45, -35].
    assert hull.lower[1, 0] == pytest.approx(-45.0, abs=1e-9)
    assert hull.upper[1, 0] == pytest.approx(-35.0, abs=1e-9)
    assert len(hull.vertices) == 2 and hull.hull_violation == 0.0
    assert hull.sampled_gamma <= max(np.linalg.norm(D, 2) for D in hull.vertices) + 1e-12


def test_hull_of_a_function_with_several_varying_entries():
    X = ca.SX.sym("X", 3)
    F = ca.vertcat(ca.sin(X[0] + X[2]), X[1] * X[2], X[0] ** 2)
    hull = jacobian_polytope(ca.jacobian(F, X), X, [-2.0, -1.0, 0.0], [2.0, 3.0, 4.0], grid=101, samples=500)
    assert hull.depends_on == {(0, 0): [0, 2], (0, 2): [0, 2], (1, 1): [2], (1, 2): [1], (2, 0): [0]}
    assert len(hull.vertices) == 2 ** 5
    assert (hull.lower[0, 0], hull.upper[0, 0]) == pytest.approx((-1.0, 1.0), abs=1e-8)  # cos over 8 rad
    assert (hull.lower[1, 1], hull.upper[1, 1]) == pytest.approx((0.0, 4.0), abs=1e-12)  # d/dx2 = x3
    assert (hull.lower[1, 2], hull.upper[1, 2]) == pytest.approx((-1.0, 3.0), abs=1e-12)  # d/dx3 = x2
    assert (hull.lower[2, 0], hull.upper[2, 0]) == pytest.approx((-4.0, 4.0), abs=1e-12)  # 2 x1
    assert hull.hull_violation == 0.0


@pytest.mark.slow
def test_paper_gain_A_not_hurwitz_but_vertices_are_and_lmi_certifies():
    claims = by_id(judge_design(typed()))
    assert claims["P1"].verdict is Verdict.FAILS
    assert claims["P1"].value == pytest.approx(0.8534, abs=1e-3)
    assert np.allclose(claims["P1"].evidence["char_poly"], [1, 12, 40, -6, -32])
    p2b = claims["P2b"]
    assert p2b.verdict is Verdict.HOLDS and len(p2b.evidence["vertex_max_real"]) == 2
    assert max(p2b.evidence["vertex_max_real"]) < 0
    assert 0 < p2b.value <= p2b.evidence["alpha_upper"]
    # The paper's argument needs A Hurwitz: it does not start.
    assert claims["P2a"].verdict is Verdict.FAILS and "not Hurwitz" in claims["P2a"].detail


def test_lmi_certificate_rechecked_by_plain_eigenvalues():
    a = analyse_observer(typed())
    P, alpha = a.lmi.P, a.lmi.alpha
    assert np.linalg.eigvalsh(P).min() > 0

    def worst_eigenvalue(rate):
        worst = -np.inf
        for D in a.polytope.vertices:
            M = a.A + D
            S = M.T @ P + P @ M + 2 * rate * P
            worst = max(worst, np.linalg.eigvalsh((S + S.T) / 2).max())
        return worst

    assert worst_eigenvalue(alpha) <= 1e-9 * np.abs(P).max()
    assert worst_eigenvalue(1.01 * alpha) > 0  # the re-checked α is tight for this P, not a loose bound


def test_certified_rate_on_known_cases():
    assert certified_rate([np.diag([-1.0, -3.0])], np.eye(2)) == pytest.approx(1.0)
    assert certified_rate([np.diag([-1.0, -3.0]), np.diag([-2.0, -0.5])], np.eye(2)) == pytest.approx(0.5)
    assert certified_rate([np.diag([-1.0, -3.0])], np.diag([1.0, -1.0])) == -np.inf


def test_lmi_reaches_the_spectral_bound_for_one_normal_vertex():
    M = np.array([[-2.0, 1.0], [1.0, -3.0]])  # symmetric: P = I is optimal, α = -λmax
    lmi = polytopic_lmi(np.zeros((2, 2)), [M], alpha_tol=1e-6)
    assert lmi.status == "certified"
    assert lmi.alpha == pytest.approx(-np.linalg.eigvalsh(M).max(), rel=1e-4)


def test_two_hurwitz_vertices_without_a_common_lyapunov_function_are_not_certified():
    # Shorten & Narendra: no common P since A1 A2^-1 has negative real eigenvalues.
    A1, A2 = np.array([[-1.0, 3.0], [0.0, -1.0]]), np.array([[-1.0, 0.0], [3.0, -1.0]])
    assert np.all(np.linalg.eigvals(A1 @ np.linalg.inv(A2)).real < 0)
    lmi = polytopic_lmi(np.zeros((2, 2)), [A1, A2])
    assert max(lmi.vertex_max_real) < 0 and lmi.status == "infeasible"


@pytest.mark.slow
def test_norm_bound_numbers_are_those_of_the_lyapunov_equation():
    L = placed_gain([-16.0, -17.0, -18.0, -19.0], FORM, PAPER)
    A = error_matrix(L, FORM)
    nb = norm_bound_test(A, observer_polytope(FORM, PAPER, *BOX))
    assert np.allclose(A.T @ nb.P + nb.P @ A, -np.eye(4), atol=1e-9)
    vertex = np.zeros((4, 4))
    vertex[1] = [-45.0, 0.0, 39.0, 0.0]
    vertex[3] = [40.0, 0.0, -40.0, 0.0]
    assert nb.gamma == pytest.approx(np.linalg.norm(vertex, 2))
    assert nb.margin == pytest.approx(1 - 2 * nb.gamma * np.linalg.norm(nb.P, 2))


@pytest.mark.parametrize("gain_L", [[1.0, 1.0, 1.0, 1.0], [-12.0, -40.0, 6.0, 32.0]])
def test_unstable_observer_fails_without_raising(gain_L):
    claims = by_id(judge_design(typed(f"observer.L=[{','.join(map(str, gain_L))}]")))
    assert claims["P1"].verdict is Verdict.FAILS
    assert claims["P2a"].verdict is Verdict.FAILS
    # an attained Jacobian (one varying entry: every vertex is attained) gives an unstable error system
    assert claims["P2b"].verdict is Verdict.FAILS
    assert claims["P2b"].evidence["status"] == "vertex_unstable"


def test_placed_gain_puts_the_linearisation_poles_where_asked():
    poles = [-16.0, -17.0, -18.0, -19.0]
    L = placed_gain(poles, FORM, PAPER)
    eig = np.linalg.eigvals(linearisation(FORM, PAPER) - gain_matrix(L, FORM) @ FORM.C)
    assert np.allclose(np.sort(eig.real), sorted(poles), atol=1e-6) and np.allclose(eig.imag, 0, atol=1e-6)


@pytest.mark.slow
def test_placed_gain_makes_P1_hold_and_paper_gain_fails():
    assert by_id(judge_design(typed()))["P1"].verdict is Verdict.FAILS
    placed = by_id(judge_design(typed("observer.gain=placed")))
    assert placed["P1"].verdict is Verdict.HOLDS and placed["P2b"].verdict is Verdict.HOLDS
    assert placed["P1"].evidence["L_minus_L_in_A"] != PAPER_L.tolist()


def test_slow_placed_poles_leave_A_unstable_though_the_observer_is_certified():
    # A alone Hurwitz is neither what placement on the linearisation gives nor what convergence needs.
    claims = by_id(judge_design(typed("observer.gain=placed", "observer.poles=[-5,-6,-7,-8]")))
    assert claims["P1"].verdict is Verdict.FAILS
    assert claims["P2b"].verdict is Verdict.HOLDS


def test_sign_convention_only_negates_L():
    minus = by_id(judge_design(typed()))
    plus = by_id(judge_design(typed("observer.sign_convention=plus_L_in_A", "observer.L=[-12,-40,6,32]")))
    for k in ("P1", "P2a", "P2b"):
        assert plus[k].verdict is minus[k].verdict
    assert plus["P1"].value == pytest.approx(minus["P1"].value)
    assert plus["P2b"].value == pytest.approx(minus["P2b"].value, rel=1e-3)


def test_placed_gain_is_the_gain_of_the_simulated_observer():
    cfg = typed("observer.gain=placed")
    loop = build_closed_loop(cfg)
    L = placed_gain(cfg.observer.poles, FORM, PAPER)[0]
    # x̂_i' = ... + l_i y for i = 1..3 (B has zeros there, so u's dependence on y does not enter)
    dxhat_dy = ca.Function("d", [loop.t, loop.X, loop.p], [ca.jacobian(loop.rhs[4:7], loop.X[0])])
    value = np.asarray(dxhat_dy(0.3, loop.x0 + 0.1, loop.p0)).ravel()
    assert np.allclose(value, L[:3])
