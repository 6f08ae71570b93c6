"""The benchmark's NumPy 2-link arm under ESO control is the same system as flexlab's CasADi loop."""

from __future__ import annotations

import numpy as np
import pytest

from flexlab.bench.numpy_arm import NumpyArmESO
from flexlab.config import compose, to_typed
from flexlab.sim import build_closed_loop


@pytest.mark.parametrize("overrides", [
    [],
    ["plant.nominal.k=[90.0,110.0]", "plant.nominal.m=[1.2,0.9]", "controller.omega0=90.0",
     "controller.omegac=8.0", "reference.phase=[0.3,-0.2]", "reference.offset=0.1"],
])
def test_same_start_and_right_hand_side(overrides):
    cfg = to_typed(compose(["+experiment=twolink", "controller=eso_twolink", *overrides]))
    loop, numpy_loop = build_closed_loop(cfg), NumpyArmESO(cfg)
    assert loop.layout.estimator == "eso" and loop.x0.size == 18
    np.testing.assert_allclose(numpy_loop.x0, loop.x0, rtol=0, atol=0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        X, t = rng.normal(scale=[0.5] * 8 + [0.5, 1, 5, 20, 100] * 2), rng.uniform(0, 20)
        np.testing.assert_allclose(numpy_loop.rhs(t, X), np.asarray(loop.ode(t, X, loop.p0)).ravel(),
                                   rtol=1e-11, atol=1e-9)


def test_other_loops_are_refused():
    with pytest.raises(TypeError, match="2-link planar arm"):
        NumpyArmESO(to_typed(compose(["+experiment=twolink"])))  # the NN-DSC controller
