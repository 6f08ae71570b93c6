"""References: exact derivatives, the smooth step's stated order, refusal, validation."""

import casadi as ca
import numpy as np
import pytest

from flexlab import config
from flexlab.config.validate import ConfigError
from flexlab.model.reference import (
    MultisineReferenceConfig, ReferenceOrderError, SmoothStepReferenceConfig, make_reference)

t = ca.SX.sym("t")


def evaluate(exprs, times):
    f = ca.Function("f", [t], [ca.vertcat(*exprs)])
    return np.array([np.asarray(f(v)).ravel() for v in times])


def test_multisine_derivatives_are_exact():
    cfg = MultisineReferenceConfig(amplitudes=[0.6, 0.3], omegas=[0.5, 1.3], phases=[0.2, -1.0], offset=0.1)
    times = np.linspace(0, 7, 15)
    got = evaluate(make_reference(cfg).derivatives(t, 4), times)
    for order in range(5):
        # d^n/dt^n a sin(w t + ph) = a w^n sin(w t + ph + n pi/2)
        expected = sum(a * w**order * np.sin(w * times + ph + order * np.pi / 2)
                       for a, w, ph in zip(cfg.amplitudes, cfg.omegas, cfg.phases)) + (cfg.offset if order == 0 else 0)
        np.testing.assert_allclose(got[:, order], expected, atol=1e-12)


@pytest.mark.parametrize("n", [2, 4, 6])
def test_smooth_step_is_smooth_to_its_order_and_no_further(n):
    cfg = SmoothStepReferenceConfig(initial=0.2, final=1.2, t_start=1.0, duration=2.0, continuity=n)
    ref = make_reference(cfg)
    assert ref.max_order == n
    derivs = ref.derivatives(t, n)
    h = 1e-9
    for edge in (1.0, 3.0):
        left, right = evaluate(derivs, [edge - h])[0], evaluate(derivs, [edge + h])[0]
        np.testing.assert_allclose(left, right, atol=1e-5 * 10**n)  # continuous up to order n
    ends = evaluate(derivs, [0.5, 1.0, 3.0, 4.0])
    np.testing.assert_allclose(ends[:, 0], [0.2, 0.2, 1.2, 1.2], atol=1e-12)
    np.testing.assert_allclose(ends[:, 1:], 0, atol=1e-9)
    # the (n+1)-th derivative jumps at the start: that is why the order stops at n
    jump = ca.jacobian(derivs[-1], t)
    before, after = evaluate([jump], [1.0 - h, 1.0 + h])[:, 0]
    assert abs(after - before) > 1e-3
    # monotone, between the two levels
    mid = evaluate(derivs[:2], np.linspace(1, 3, 101))
    assert np.all(mid[:, 1] >= -1e-12) and mid[:, 0].min() >= 0.2 - 1e-12 and mid[:, 0].max() <= 1.2 + 1e-12


def test_order_beyond_max_is_refused():
    ref = make_reference(SmoothStepReferenceConfig(continuity=2))
    with pytest.raises(ReferenceOrderError, match="up to order 2, but 4 are needed"):
        ref.derivatives(t, 4)


@pytest.mark.parametrize("overrides, key", [
    (["reference=multisine", "reference.omegas=[1.0]"], "reference.omegas"),
    (["reference=multisine", "reference.phases=[0.0]"], "reference.phases"),
    (["reference=smooth_step", "reference.duration=0"], "reference.duration"),
    (["reference=smooth_step", "reference.continuity=0"], "reference.continuity"),
])
def test_invalid_reference_names_the_key(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config.to_typed(config.compose(overrides))
