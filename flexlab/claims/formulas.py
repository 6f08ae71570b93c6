"""The trajectory claims P3, P4, P5 stated as formulas over a run's signals, and their robustness.

Each is the claim's own check written in signal temporal logic (docs/claims.md, "The claims as
formulas"), so the sign of its robustness is the verdict the check gives:

- P4: ``always[T-w, T] (abs(y - yr) <= tol)`` for every output (the tracking error s1 = y - yr of the
  true output); the claim's formula is their conjunction (the worst output);
- P5: ``always[T-w, T] (abs(e) <= eps)`` for every estimation error of the estimator in the loop;
- P3: per signal group g, ``always[0, T] (abs(x) <= B_g and ...)`` over the group's states (and u) in the
  group's units; the claim's formula is the same with every bound normalised, ``abs(x)/B_g <= 1``, whose
  robustness min_g (1 - sup_g |x| / B_g) is dimensionless (one group's units cannot hide another's).

A run stopped by divergence had a state x leave its bound D (its group's, ``sim.divergence_bounds``) at its
last sample (the run's crossing); its robustness is capped by that crossing, ``scale * (1 - |x_stop| / D)``
(< 0; -inf when the state was no longer finite),
``scale`` being the bound the formula's predicates compare with (1 for the normalised P3), so a diverged
run's robustness is negative, as its verdict is ``fails``, however well the signals did before the stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from flexlab.config.schema import FlexlabConfig
from flexlab.specs import Spec, compile_spec
from flexlab.sim.result import SimResult, Status


def number(x: float) -> str:
    """A number as a formula writes it (shortest text that reads back to the same float)."""
    return repr(float(x)).removesuffix(".0")


def stop_margin(result: SimResult) -> float:
    """1 - |x| / bound for the state x that stopped a diverged run (its crossing), -inf if it was not finite
    or the run names no crossing (its right-hand side became non-finite); +inf for a run that did not diverge."""
    if result.status is not Status.DIVERGED:
        return math.inf
    crossed = result.crossing
    if crossed is None or not math.isfinite(crossed.value):
        return -math.inf
    return 1 - abs(crossed.value) / crossed.bound


@dataclass(frozen=True)
class ClaimSpec:
    """One trajectory claim as a formula: the compiled ``spec`` its verdict is judged on, its ``parts``
    (per group, output or error, with the bound each compares with), and the ``scale`` and ``unit`` of its
    robustness.  The parts are measured on the samples the run has (not capped by a divergence): they show
    which group, output or error is short of its bound."""

    claim: str
    spec: Spec
    scale: float
    unit: str
    parts: dict[str, tuple[Spec, float]] = field(default_factory=dict)

    def robustness(self, result: SimResult) -> float:
        """Robustness at 0 on ``result``, capped by its divergence crossing."""
        return min(self.spec.robustness_of(result), self.scale * stop_margin(result))

    def record(self, result: SimResult, note: str = "") -> tuple[float, dict]:
        """(robustness, the record claims.json keeps: formula, robustness, grid, unit, parts, note)."""
        rho = self.robustness(result)
        parts = {name: {"formula": spec.text, "robustness": _finite(spec.robustness_of(result))}
                 for name, (spec, _) in self.parts.items()}
        margin = stop_margin(result)
        if not math.isfinite(rho):
            note = "; ".join(filter(None, [_infinite(rho, margin), note]))
        elif rho == self.scale * margin:
            crossed = result.crossing
            note = "; ".join(filter(None, [f"capped by the divergence crossing: {number(self.scale)} x "
                                           f"(1 - |{crossed.signal}|/{number(crossed.bound)}) = {rho:.4g}", note]))
        record = {"formula": self.spec.text, "robustness": _finite(rho), "dt": self.spec.dt, "unit": self.unit}
        if parts:
            record["parts"] = parts
        if note:
            record["note"] = note
        return rho, record


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _infinite(rho: float, margin: float) -> str:
    if math.isnan(rho):
        return "no robustness: the signals it reads are not finite"
    if rho == -math.inf and margin == -math.inf:
        return "-inf: the run diverged with a state that was no longer finite"
    return f"{rho}: every window of the formula is empty (the run ended before it)"


def _always(window: str, predicates) -> str:
    """always<window> (p1 and p2 and ...): the same robustness as the conjunction of always<window> pi."""
    return f"always{window} ({' and '.join(predicates)})"


def final_window(cfg: FlexlabConfig) -> str:
    """The final window [T - w, T] of P4 and P5 as a formula's interval."""
    return f"[{number(cfg.sim.T - cfg.metrics.final_window_s)}, {number(cfg.sim.T)}]"


def tracking_spec(cfg: FlexlabConfig, layout, names) -> ClaimSpec:
    """P4: |y - yr| <= claims.tracking_tol over the final window, for every output."""
    tol, dt = cfg.claims.tracking_tol, cfg.sim.dt
    bounds = {y: f"abs({y} - {r}) <= {number(tol)}" for y, r in zip(layout.outputs, layout.references)}
    parts = {y: (compile_spec(f"always{final_window(cfg)} ({b})", names, dt), tol) for y, b in bounds.items()} \
        if len(bounds) > 1 else {}
    return ClaimSpec("P4", compile_spec(_always(final_window(cfg), bounds.values()), names, dt), tol, "rad", parts)


def estimation_spec(cfg: FlexlabConfig, layout, names) -> ClaimSpec | None:
    """P5: |e| <= claims.estimation_tol over the final window, for every estimation error (None: no estimator)."""
    errors = layout.estimation_errors
    if not errors:
        return None
    eps, dt = cfg.claims.estimation_tol, cfg.sim.dt
    bounds = {e: f"abs({e}) <= {number(eps)}" for e in errors}
    parts = {e: (compile_spec(f"always{final_window(cfg)} ({b})", names, dt), eps) for e, b in bounds.items()}
    return ClaimSpec("P5", compile_spec(_always(final_window(cfg), bounds.values()), names, dt), eps,
                     "the error's own (rad, rad/s, ...)", parts)


def boundedness_spec(cfg: FlexlabConfig, groups: dict[str, list[str]], names) -> ClaimSpec | None:
    """P3: every state and input within its group's bound over [0, T]: normalised, and raw per group.

    ``groups``: group -> its signals (:func:`flexlab.claims.run_claims.grouped_signals`); a group without a
    bound in claims.signal_bounds is left out (validation refuses such a config); None if none has one.
    """
    bounds, dt, whole = cfg.claims.signal_bounds, cfg.sim.dt, f"[0, {number(cfg.sim.T)}]"
    bounded = {g: members for g, members in groups.items() if g in bounds and members}
    if not bounded:
        return None
    raw = {g: _always(whole, (f"abs({x}) <= {number(bounds[g])}" for x in members)) for g, members in bounded.items()}
    normalised = _always(whole, (f"abs({x})/{number(bounds[g])} <= 1" for g, members in bounded.items()
                                 for x in members))
    parts = {g: (compile_spec(text, names, dt), bounds[g]) for g, text in raw.items()}
    return ClaimSpec("P3", compile_spec(normalised, names, dt), 1.0,
                     "normalised: min over groups of 1 - sup|x|/B_g (parts: B_g - sup|x| in the group's units)",
                     parts)
