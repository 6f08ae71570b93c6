"""Gaussian radial-basis-function network (paper eq. 19).

    phi_j(Z) = exp(-||Z - c_j||^2 / den),   den = 2 b^2  (**[choice]**: or b^2)

The config may be a :class:`~flexlab.model.parameters.ParamView`: centres and
width are then runtime parameters; the number of centres is structure.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from flexlab.model.parameters import elements, entry


def _raw(cfg, name: str):
    return cfg.raw(name) if hasattr(cfg, "raw") else getattr(cfg, name)


def per_joint_centres(raw) -> bool:
    """Are the centres given as one list of centres per joint (rather than one list for all)?"""
    return raw is not None and not all(isinstance(x, (int, float)) for x in raw[0])


def size(cfg) -> int:
    """Number of centres of each network: the length of (each joint's) list of centres, else ``nodes``."""
    raw = _raw(cfg, "centres")
    if raw is None:
        return cfg.nodes
    return len(raw[0]) if per_joint_centres(raw) else len(raw)


def centres(cfg, joint: int = 0, dim: int = 2) -> list:
    """N centres of ``dim`` coordinates for one joint's networks: explicit (shared, or that joint's),
    or ``nodes`` points on the diagonal c_j = [v_j, ..., v_j] over ``span``."""
    raw = _raw(cfg, "centres")
    if raw is not None:
        C = cfg.item("centres", joint) if per_joint_centres(raw) and hasattr(cfg, "item") else (
            np.asarray(raw[joint], float) if per_joint_centres(raw) else cfg.centres)
        if isinstance(C, (ca.SX, ca.DM)):
            return [C[j, :].T for j in range(C.size1())]
        return [ca.DM(c) for c in np.asarray(C, float)]
    n = cfg.nodes
    low, high = elements(cfg.span)
    if isinstance(low, float) and isinstance(high, float):
        return [ca.DM([v] * dim) for v in np.linspace(low, high, n)]
    values = [low + (high - low) * (k / (n - 1)) for k in range(n)] if n > 1 else [low]
    return [ca.vertcat(*([v] * dim)) for v in values]


def basis(Z: ca.SX, cfg, joint: int = 0) -> ca.SX:
    """phi(Z), an N-vector of Gaussian activations for the input Z, with joint ``joint``'s centres and width."""
    width = entry(cfg.width, joint)
    den = 2 * width**2 if cfg.denominator == "2b2" else width**2
    return ca.vertcat(*(ca.exp(-ca.sumsqr(Z - c) / den) for c in centres(cfg, joint, Z.numel())))
