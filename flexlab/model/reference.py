"""Reference trajectories yr(t) as CasADi expressions, with exact derivatives.

A reference is an expression of the symbol t; its derivatives are taken by
CasADi, so a controller asks for as many as it needs and gets them exactly.
Each reference states the highest order it honestly provides
(``max_order``): the sines are smooth (unbounded order); the smooth step is a
piecewise polynomial whose derivatives are continuous only up to its
configured ``continuity``.  A controller that needs more is refused at start.

Each reference kind (``reference.kind``) is a :class:`ReferenceKind` registered
with :func:`flexlab.registry.register_reference`, with its schema and rules
beside it; :func:`make_reference` and :func:`highest_frequency` ask the
registry for the kind a config names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, List, Optional

import casadi as ca

from flexlab.model.parameters import elements, entry
from flexlab.registry import REFERENCES, register_reference
from flexlab.registry.rules import Rule, nonnegative, number_per_joint, positive, positive_per_joint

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


class ReferenceKind:
    """A reference kind: its name (``reference.kind``), schema and rules, and yr(t) from its config.

    ``cfg`` is the reference's config or a :class:`~flexlab.model.parameters.ParamView` of it (its
    numbers are then runtime parameters).  ``per_joint``: settings that take one number (every output)
    or one per output; the plant's output count is checked against them when the system is resolved.
    """

    kind: ClassVar[str] = ""
    schema: ClassVar[type] = object
    rules: ClassVar[list] = []
    per_joint: ClassVar[tuple[str, ...]] = ()

    def __init__(self, cfg):
        self.cfg = cfg

    def reference(self, outputs: int) -> Reference:
        """yr(t) with one component per output."""
        raise NotImplementedError

    def highest_frequency(self) -> tuple[float, str]:
        """The highest angular frequency [rad/s] and where it comes from (for messages)."""
        raise NotImplementedError


@dataclass
class SineReferenceConfig:
    """yr(t) = offset + amplitude sin(omega t + phase)."""

    kind: str = "sine"
    # Each: one number (every output), or one per output (joint).
    amplitude: Any = 1.0
    omega: Any = 1.0  # [rad/s]
    phase: Any = 0.0
    offset: Any = 0.0


@register_reference
class Sine(ReferenceKind):
    """One sine per output: smooth, every derivative bounded."""

    kind = "sine"
    schema = SineReferenceConfig
    rules = [positive_per_joint("omega"), number_per_joint("amplitude"), number_per_joint("phase"),
             number_per_joint("offset")]
    per_joint = ("amplitude", "omega", "phase", "offset")

    def reference(self, outputs: int) -> Reference:
        """One sine per output; a scalar setting serves every output."""
        cfg = self.cfg

        def sine(t):
            return ca.vertcat(*(entry(cfg.offset, j) + entry(cfg.amplitude, j)
                                * ca.sin(entry(cfg.omega, j) * t + entry(cfg.phase, j))
                                for j in range(outputs)))

        return Reference(sine, max_order=UNBOUNDED_ORDER, name=self.kind)

    def highest_frequency(self) -> tuple[float, str]:
        """Its largest ``omega``."""
        return max(elements(self.cfg.omega)), f"reference.omega = {self.cfg.omega}"


@dataclass
class MultisineReferenceConfig:
    """yr(t) = offset + sum_k amplitudes[k] sin(omegas[k] t + phases[k]): smooth, all derivatives bounded."""

    kind: str = "multisine"
    amplitudes: List[float] = field(default_factory=lambda: [0.6, 0.3, 0.1])
    omegas: List[float] = field(default_factory=lambda: [0.5, 1.3, 2.1])  # [rad/s]
    phases: Optional[List[float]] = None  # null = zeros
    offset: float = 0.0


@register_reference
class Multisine(ReferenceKind):
    """A sum of sines, the same on every output: richer excitation than one sine, still smooth."""

    kind = "multisine"
    schema = MultisineReferenceConfig
    rules = [
        Rule("amplitudes", lambda v, _: len(v) >= 1, "must be a non-empty list"),
        Rule("omegas", lambda v, n: len(v) == len(n.amplitudes) and all(w > 0 for w in v),
             "must have one positive frequency per amplitude"),
        Rule("phases", lambda v, n: v is None or len(v) == len(n.amplitudes),
             "must have one phase per amplitude (or null: zeros)"),
    ]

    def reference(self, outputs: int) -> Reference:
        """The same sum of sines on every output."""
        cfg = self.cfg
        amplitudes, omegas = elements(cfg.amplitudes), elements(cfg.omegas)
        phases = elements(cfg.phases) if cfg.phases is not None else [0.0] * len(amplitudes)
        terms = list(zip(amplitudes, omegas, phases))

        def multisine(t):
            one = cfg.offset + sum(a * ca.sin(w * t + ph) for a, w, ph in terms)
            return ca.vertcat(*([one] * outputs))

        return Reference(multisine, max_order=UNBOUNDED_ORDER, name=self.kind)

    def highest_frequency(self) -> tuple[float, str]:
        """The largest of its ``omegas``."""
        return max(elements(self.cfg.omegas)), f"the largest of reference.omegas = {list(self.cfg.omegas)}"


@dataclass
class SmoothStepReferenceConfig:
    """A step from ``initial`` to ``final`` over [t_start, t_start + duration].

    The transition is the smoothstep polynomial of degree 2 n + 1 with
    n = ``continuity``: yr and its first n derivatives are continuous and
    bounded, the (n+1)-th jumps, so the reference provides order n exactly.
    """

    kind: str = "smooth_step"
    initial: float = 0.0
    final: float = 1.0
    t_start: float = 1.0  # [s]
    duration: float = 2.0  # [s]
    continuity: int = 4


@register_reference
class SmoothStep(ReferenceKind):
    """A set-point change whose derivatives exist only up to ``continuity``: it tests a law's reference order."""

    kind = "smooth_step"
    schema = SmoothStepReferenceConfig
    rules = [nonnegative("t_start"), positive("duration"),
             Rule("continuity", lambda v, _: 1 <= v <= 12, "must be an integer in [1, 12]")]

    def reference(self, outputs: int) -> Reference:
        """The smoothstep polynomial of degree 2 n + 1 per output: derivatives up to n = ``continuity``."""
        cfg = self.cfg
        n = cfg.continuity
        coeffs = smoothstep_coefficients(n)

        def one(t, j):
            t0, span = entry(cfg.t_start, j), entry(cfg.duration, j)
            s = ca.fmin(ca.fmax((t - t0) / span, 0), 1)
            S = sum(a * s ** (n + 1 + k) for k, a in enumerate(coeffs))
            start = entry(cfg.initial, j)
            return start + (entry(cfg.final, j) - start) * S

        return Reference(lambda t: ca.vertcat(*(one(t, j) for j in range(outputs))), max_order=n, name=self.kind)

    def highest_frequency(self) -> tuple[float, str]:
        """One cycle per transition, 2π / ``duration``: its spectrum has no hard edge; that is its time scale."""
        return 2 * math.pi / self.cfg.duration, f"2π / reference.duration = 2π / {self.cfg.duration:g} s"


def reference_kind(cfg) -> ReferenceKind:
    """The registered kind of ``reference.kind``, holding ``cfg``."""
    return REFERENCES.lookup(cfg.kind, "reference.kind")(cfg)


def highest_frequency(cfg) -> tuple[float, str]:
    """The reference's highest angular frequency [rad/s] and where it comes from (for messages)."""
    return reference_kind(cfg).highest_frequency()


def make_reference(cfg, outputs: int = 1) -> Reference:
    """Reference from its config, or from a :class:`~flexlab.model.parameters.ParamView` of it
    (then its numbers are runtime parameters); one component per output.  A scalar setting
    serves every output, a list gives one entry per output."""
    return reference_kind(cfg).reference(outputs)
