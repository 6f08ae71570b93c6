"""Reference trajectories yr(t) as CasADi expressions, with exact derivatives.

A reference is an expression of the symbol t; its derivatives are taken by
CasADi, so a controller asks for as many as it needs and gets them exactly.
Each reference states the highest order it honestly provides
(``max_order``): the sines are smooth (unbounded order); the smooth step is a
piecewise polynomial whose derivatives are continuous only up to its
configured ``continuity``.  A controller that needs more is refused at start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca

from flexlab.model.parameters import elements, entry

UNBOUNDED_ORDER = 10**6  # smooth references: any order a controller asks for


class ReferenceOrderError(ValueError):
    """A controller needs more derivatives of yr than the reference provides."""


@dataclass(frozen=True)
class Reference:
    """yr(t) (one entry per output) with derivatives available up to ``max_order``."""

    expr_of: Callable[[ca.SX], ca.SX]
    max_order: int
    name: str

    def derivatives(self, t: ca.SX, order: int) -> list[ca.SX]:
        """[yr, yr', ..., yr^(order)] as expressions of t."""
        if order > self.max_order:
            raise ReferenceOrderError(
                f"reference '{self.name}' provides derivatives up to order {self.max_order}, "
                f"but {order} are needed")
        out = [self.expr_of(t)]
        for _ in range(order):
            out.append(ca.jacobian(out[-1], t))
        return out


def smoothstep_coefficients(n: int) -> list[float]:
    """Coefficients a_k of S(s) = sum_k a_k s^(n+1+k), k = 0..n.

    S is the polynomial of degree 2n+1 with S(0) = 0, S(1) = 1 and its first n
    derivatives zero at both ends: a_k = (-1)^k C(n+k, k) C(2n+1, n-k).
    """
    return [(-1) ** k * math.comb(n + k, k) * math.comb(2 * n + 1, n - k) for k in range(n + 1)]


def _smooth_step(cfg, outputs: int) -> Callable[[ca.SX], ca.SX]:
    n = cfg.continuity
    coeffs = smoothstep_coefficients(n)

    def one(t, j):
        t0, span = entry(cfg.t_start, j), entry(cfg.duration, j)
        s = ca.fmin(ca.fmax((t - t0) / span, 0), 1)
        S = sum(a * s ** (n + 1 + k) for k, a in enumerate(coeffs))
        start = entry(cfg.initial, j)
        return start + (entry(cfg.final, j) - start) * S

    return lambda t: ca.vertcat(*(one(t, j) for j in range(outputs)))


def highest_frequency(cfg) -> tuple[float, str]:
    """The reference's highest angular frequency [rad/s] and where it comes from (for messages).

    Sines: their largest ``omega``; the smooth step: one cycle per transition, 2π / ``duration``
    (its spectrum has no hard edge; that is its time scale).
    """
    if cfg.kind == "sine":
        return max(elements(cfg.omega)), f"reference.omega = {cfg.omega}"
    if cfg.kind == "multisine":
        return max(elements(cfg.omegas)), f"the largest of reference.omegas = {list(cfg.omegas)}"
    if cfg.kind == "smooth_step":
        return 2 * math.pi / cfg.duration, f"2π / reference.duration = 2π / {cfg.duration:g} s"
    raise TypeError(f"unknown reference kind {cfg.kind!r}")


def make_reference(cfg, outputs: int = 1) -> Reference:
    """Reference from its config, or from a :class:`~flexlab.model.parameters.ParamView` of it
    (then its numbers are runtime parameters); one component per output.  A scalar setting
    serves every output, a list gives one entry per output."""
    kind = cfg.kind
    if kind == "sine":
        def sine(t):
            return ca.vertcat(*(entry(cfg.offset, j) + entry(cfg.amplitude, j)
                                * ca.sin(entry(cfg.omega, j) * t + entry(cfg.phase, j))
                                for j in range(outputs)))

        return Reference(sine, max_order=UNBOUNDED_ORDER, name="sine")
    if kind == "multisine":
        amplitudes, omegas = elements(cfg.amplitudes), elements(cfg.omegas)
        phases = elements(cfg.phases) if cfg.phases is not None else [0.0] * len(amplitudes)
        terms = list(zip(amplitudes, omegas, phases))

        def multisine(t):
            one = cfg.offset + sum(a * ca.sin(w * t + ph) for a, w, ph in terms)
            return ca.vertcat(*([one] * outputs))

        return Reference(multisine, max_order=UNBOUNDED_ORDER, name="multisine")
    if kind == "smooth_step":
        return Reference(_smooth_step(cfg, outputs), max_order=cfg.continuity, name="smooth_step")
    raise TypeError(f"unknown reference kind {kind!r}")
