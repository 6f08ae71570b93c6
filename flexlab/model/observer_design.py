"""The observer gain L actually used: the configured one, or placed on the linearisation.

The error of the canonical-form observer obeys E' = A E + F(X) − F(X̂) with
A = A0 − L C (the minus_L_in_A convention of :mod:`flexlab.model.observer`).
Linearised at x = 0 this is E' = (A0 + ∂F/∂X(0) − L C) E, so
``observer.gain: placed`` is the classical output-injection design:
python-control's ``place`` on the pair (A0 + ∂F/∂X(0), C) of each joint's
block, by duality (``place`` returns K with eig(Aᵀ − Cᵀ K) = poles, L = Kᵀ).
The Jacobian is CasADi's exact one of the canonical F with the nominal
parameters, since the observer only knows those.  (For several joints the
blocks are placed one by one on the diagonal of the linearisation; the
couplings between joints stay in the error dynamics and the certificate
judges them.)

Every consumer (closed loop, the controllers' l_i terms, claims) gets L from
:func:`observer_gain`, always per block and in the minus_L_in_A convention.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from flexlab.model.observer import ObserverConfig, effective_gain
from flexlab.model.plant import CanonicalForm, PlantParams


def jacobian_F(form: CanonicalForm, p: PlantParams) -> ca.Function:
    """X -> ∂F/∂X, CasADi's exact symbolic Jacobian of the canonical F."""
    X = ca.SX.sym("X", form.A0.shape[0])
    return ca.Function("dF_dX", [X], [ca.jacobian(form.F(X, p), X)], ["X"], ["dF_dX"])


def linearisation(form: CanonicalForm, p: PlantParams) -> np.ndarray:
    """A0 + ∂F/∂X(0): the error dynamics at the origin before output injection."""
    return form.A0 + np.asarray(jacobian_F(form, p)(np.zeros(form.A0.shape[0])))


def placed_gain(poles, form: CanonicalForm, p: PlantParams) -> np.ndarray:
    """Per-block L with eig(block of A0 + ∂F/∂X(0) − l C) = poles (minus_L_in_A convention)."""
    import control  # python-control is slow to import; only a placed gain needs it

    lin = linearisation(form, p)
    size = form.block_size
    c = np.eye(1, size)
    out = []
    for j in range(form.blocks):
        block = lin[j * size:(j + 1) * size, j * size:(j + 1) * size]
        K = control.place(block.T, c.T, np.asarray(poles, dtype=float))
        out.append(np.asarray(K, dtype=float).ravel())
    return np.array(out)


def observer_gain(cfg: ObserverConfig, form: CanonicalForm, nominal: PlantParams) -> np.ndarray:
    """The gain the observer uses, (blocks, block_size), minus_L_in_A convention: ``observer.L`` or placed."""
    if cfg.gain == "placed":
        return placed_gain(cfg.poles, form, nominal)
    return effective_gain(cfg, form)
