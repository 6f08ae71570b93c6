"""CasADi's exact Jacobian of the canonical F against central finite differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from tests.support.configs import single_link


@pytest.mark.parametrize("values", [(1.0, 1.0, 40.0, 5.0), (0.005, 0.002, 1.4, 0.3)])
def test_jacobian_of_F_matches_central_differences(values):
    _, form, params = single_link(*values)
    X = ca.SX.sym("X", 4)
    F = ca.Function("F", [X], [form.F(X, params)])
    dF = ca.Function("dF", [X], [ca.jacobian(form.F(X, params), X)])
    rng = np.random.default_rng(7)
    h = 1e-6
    for point in rng.uniform(-4, 4, size=(25, 4)):
        exact = np.asarray(dF(point))
        fd = np.column_stack([
            (np.asarray(F(point + h * e)).ravel() - np.asarray(F(point - h * e)).ravel()) / (2 * h)
            for e in np.eye(4)])
        scale = max(1.0, np.abs(exact).max())
        np.testing.assert_allclose(exact, fd, atol=1e-7 * scale)


def test_jacobian_has_the_spec_structure():
    """Rows per docs/model.md §2: f2 row [-(MgL/I) cos x1 - K/I, 0, K/I - 1, 0], f4 row [K/J, 0, -K/J, 0]."""
    _, form, p = single_link(1.0, 2.0, 40.0, 5.0)
    X = ca.SX.sym("X", 4)
    dF = ca.Function("dF", [X], [ca.jacobian(form.F(X, p), X)])
    x1 = 0.7
    J = np.asarray(dF([x1, 0.3, -0.2, 1.1]))
    np.testing.assert_allclose(J[1], [-(5.0 / 1.0) * np.cos(x1) - 40.0, 0, 40.0 - 1, 0], atol=1e-12)
    np.testing.assert_allclose(J[3], [20.0, 0, -20.0, 0], atol=1e-12)
    np.testing.assert_allclose(J[[0, 2]], 0, atol=0)
