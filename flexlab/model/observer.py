"""The Luenberger observer in the plant's canonical form (docs/model.md §2).

The plant is written as X' = A X + L y + F(X) + B u with A = A0 − L C (A0
the shift inside each joint's block, C picking q per joint).  The observer
copies that form with the nominal parameters:

    X̂' = A X̂ + L y + F(X̂) + B u

L has one column per output; output j's gain l_j = [l_j1 .. l_j4] fills the
rows of joint j's block.  **[choice]** ``sign_convention``: with
``plus_L_in_A`` (A = [L3 I3; l4 0], −L y) every statement holds with L
negated, so that convention is handled by negating L once, in
:func:`effective_gain`.

The observer group's options (``conf/observer/*.yaml``) configure this
observer: its schema :class:`ObserverConfig` and rules sit here, on
:class:`LuenbergerObserver`, because this module and
:mod:`flexlab.model.observer_design` are what read every one of its keys; a
controller only decides whether the observer is in the loop
(:meth:`flexlab.control.base.Controller.estimator`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional

import casadi as ca
import numpy as np
from omegaconf import MISSING

from flexlab.model.plant import CanonicalForm
from flexlab.registry import register_observer
from flexlab.registry.rules import Rule, one_of


@dataclass
class ObserverConfig:
    """Luenberger observer in the plant's canonical form (docs/model.md §2)."""

    name: str = "luenberger"
    L: Any = MISSING  # [l1, l2, l3, l4], used for every joint, or one such list per joint
    # [choice] "minus_L_in_A": A = [-L | shift], observer adds +L y (the default);
    # "plus_L_in_A": A = [L3 I3; l4 0], observer adds -L y (every result with L negated).
    sign_convention: str = "minus_L_in_A"
    xhat0: Any = MISSING  # [x̂1, x̂2, x̂3, x̂4](0), for every joint, or one such list per joint
    # "paper": use L above; "placed": python-control `place` on the linearisation
    # (A0 + dF/dX(0), C) with `poles` (L above is then ignored).
    gain: str = "paper"
    # Distinct real poles of A0 + dF/dX(0) - L C for gain=placed.  Fast enough that
    # A itself is also Hurwitz (slower poles leave A unstable: see the P1 claim).
    poles: List[float] = field(default_factory=lambda: [-16.0, -17.0, -18.0, -19.0])
    # [choice] on an arm, the known nonlinearity F of each joint's block: "full" (the whole nominal
    # model, D(x̂1)^-1 (K (x̂3 - x̂1) - C x̂2 - g) - x̂3) | "decentralised" (the joint's own states only,
    # with D_ii(0), the other joints' terms dropped).
    coupling: str = "full"
    # The plant option these values were designed for (null: any plant); another plant is refused.
    tuned_for: Optional[str] = None


@register_observer
class LuenbergerObserver:
    """The observer the ``observer`` group configures; the loop holds it when the controller asks for it.

    Its equations are this module's functions; the class declares the name, schema and rules the registry
    stores, as every kind does.
    """

    name = "luenberger"
    schema = ObserverConfig
    rules = [one_of("sign_convention", ["minus_L_in_A", "plus_L_in_A"]),
             one_of("coupling", ["full", "decentralised"]),
             one_of("gain", ["paper", "placed"]),
             Rule("poles", lambda v, _: len(v) == 4 and len(set(v)) == 4,
                  "must be a list of 4 distinct real poles (python-control place)")]


def per_block(values, blocks: int, block_size: int, key: str) -> np.ndarray:
    """(blocks, block_size) from one block's list (used for every block) or a list of one list per block."""
    arr = np.asarray(values, float)
    if arr.ndim == 1:
        arr = np.tile(arr, (blocks, 1))
    if arr.shape != (blocks, block_size):
        raise ValueError(f"{key} must be {block_size} numbers or {blocks} lists of {block_size}")
    return arr


def effective_gain(cfg: ObserverConfig, form: CanonicalForm) -> np.ndarray:
    """The configured gain per block, (blocks, block_size), in the minus_L_in_A convention."""
    L = per_block(cfg.L, form.blocks, form.block_size, "observer.L")
    return L if cfg.sign_convention == "minus_L_in_A" else -L


def in_configured_convention(L: np.ndarray, cfg: ObserverConfig) -> np.ndarray:
    """L as ``observer.L`` would write it under ``observer.sign_convention``."""
    return np.asarray(L, float) if cfg.sign_convention == "minus_L_in_A" else -np.asarray(L, float)


def gain_matrix(L_blocks, form: CanonicalForm):
    """The (n x n_out) gain from per-block gains: column j holds block j's gain in block j's rows.

    Works on numbers (NumPy, returns an array) and on CasADi expressions (one SX vector of
    ``blocks * block_size`` entries, block after block)."""
    n = form.blocks * form.block_size
    if isinstance(L_blocks, (ca.SX, ca.DM, ca.MX)):
        cols = []
        for j in range(form.blocks):
            col = [0] * n
            for i in range(form.block_size):
                col[j * form.block_size + i] = L_blocks[j * form.block_size + i]
            cols.append(ca.vertcat(*col))
        return ca.horzcat(*cols)
    L_blocks = np.asarray(L_blocks, float).reshape(form.blocks, form.block_size)
    M = np.zeros((n, form.blocks))
    for j in range(form.blocks):
        M[j * form.block_size:(j + 1) * form.block_size, j] = L_blocks[j]
    return M


def error_matrix(L_blocks, form: CanonicalForm) -> np.ndarray:
    """A = A0 − L C: the observer error's linear part (numbers)."""
    return form.A0 - gain_matrix(L_blocks, form) @ form.C


def observer_rhs(form: CanonicalForm, xhat, y, u, L, p) -> ca.SX:
    """X̂' = A X̂ + L y + F(X̂) + B u with A = A0 − L C (eq. 4); L the (n x n_out) gain, p the nominal parameters."""
    A = ca.DM(form.A0) - ca.mtimes(L, ca.DM(form.C))
    return ca.mtimes(A, xhat) + ca.mtimes(L, y) + form.F(xhat, p) + ca.mtimes(form.B(p), u)
