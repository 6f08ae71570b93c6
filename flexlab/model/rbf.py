"""Gaussian radial-basis-function network (paper eq. 19).

    phi_j(Z) = exp(-||Z - c_j||^2 / den),   den = 2 b^2  (**[choice]**: or b^2)

The config may be a :class:`~flexlab.model.parameters.ParamView`: centres and
width are then runtime parameters; the number of centres is structure.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from flexlab.model.parameters import elements


def size(cfg) -> int:
    """Number of centres: ``len(centres)`` if given, else ``nodes``."""
    centres = cfg.raw("centres") if hasattr(cfg, "raw") else cfg.centres
    return len(centres) if centres is not None else cfg.nodes


def centres(cfg) -> list:
    """N centres [c_x1, c_x3]: explicit, or ``nodes`` points on the diagonal over ``span``."""
    if cfg.centres is not None:
        C = cfg.centres
        if isinstance(C, (ca.SX, ca.DM)):
            return [C[j, :].T for j in range(C.size1())]
        return [ca.DM(c) for c in np.asarray(C, float)]
    n = cfg.nodes
    low, high = elements(cfg.span)
    if isinstance(low, float) and isinstance(high, float):
        return [ca.DM([v, v]) for v in np.linspace(low, high, n)]
    values = [low + (high - low) * (k / (n - 1)) for k in range(n)] if n > 1 else [low]
    return [ca.vertcat(v, v) for v in values]


def basis(Z: ca.SX, cfg) -> ca.SX:
    """phi(Z), an N-vector of Gaussian activations for the input Z (2-vector)."""
    den = 2 * cfg.width**2 if cfg.denominator == "2b2" else cfg.width**2
    return ca.vertcat(*(ca.exp(-ca.sumsqr(Z - c) / den) for c in centres(cfg)))
