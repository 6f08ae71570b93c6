"""Gaussian radial-basis-function network (paper eq. 19).

    phi_j(Z) = exp(-||Z - c_j||^2 / den),   den = 2 b^2  (**[choice]**: or b^2)

The config may be a :class:`~flexlab.model.parameters.ParamView`: centres and
width are then runtime parameters; the number of centres is structure.
:class:`RBFConfig` is the network's part of a controller's schema and
:data:`RULES` its checks; a controller that holds the network lists them among
its own (``within("rbf", rbf.RULES)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional

import casadi as ca
import numpy as np

from flexlab.model.parameters import elements, entry
from flexlab.registry.rules import Rule, numbers, one_of, positive_per_joint


@dataclass
class RBFConfig:
    """Gaussian RBF network phi_j(Z) = exp(-||Z - c_j||^2 / den), Z = [xhat1, xhat3]."""

    # Explicit centres (N x 2); null = `nodes` centres evenly on the diagonal
    # c_j = [v_j, v_j], v_j spanning `span` (the paper's printed [-3 ... 3]).
    # On an arm: the same centres for every joint, or one list of centres per joint.
    centres: Optional[Any] = None
    nodes: int = 7
    span: List[float] = field(default_factory=lambda: [-3.0, 3.0])
    width: Any = 0.5  # b: one number, or one per joint
    # [choice] "2b2": den = 2 b^2 (the default); "b2": den = b^2.
    denominator: str = "2b2"


def _centre_sets(v: Any) -> list | None:
    """Centres as one list of sets: a list of [c ...] points (shared), or one such list per joint."""
    if v is None:
        return None
    if all(numbers(c) is not None for c in v):
        return [v]
    return list(v)


def _valid_centres(v: Any) -> bool:
    """Null, or non-empty lists of points of at least two numbers, shared or one list per joint, of one length."""
    if v is None:
        return True
    if not isinstance(v, (list, tuple)) or not v:
        return False
    sets = _centre_sets(v)
    return all(isinstance(c, (list, tuple)) and c and all(numbers(p) is not None and len(p) == len(c[0]) >= 2
                                                          for p in c) for c in sets) \
        and len({len(c) for c in sets}) == 1


RULES = [
    Rule("centres", lambda v, _: _valid_centres(v),
         "must be a non-empty list of centres [c_x1, c_x3] (or one such list per joint, all of one length), or null"),
    Rule("nodes", lambda v, _: v >= 1, "must be >= 1"),
    Rule("span", lambda v, _: len(v) == 2 and v[0] <= v[1], "must be [low, high] with low <= high"),
    positive_per_joint("width"),
    one_of("denominator", ["2b2", "b2"]),
]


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
