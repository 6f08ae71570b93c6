"""The accuracy floor of a reported error: below it a number is the integrator's, not the system's.

A run's final-window errors are known only as well as its integrator resolves them.  The floor of a
metric is estimated, best route first:

- from the cross-check (``sim.crosscheck``: the run again at 100 x tighter tolerances): the difference
  |a - b| estimates the first run's own error, and the floor is ``FACTOR`` times it, so a number above
  its floor is known to about 1/``FACTOR`` of itself; never below what the second run resolves;
- from the tolerances alone: ``FACTOR * (rtol * SCALE + atol)``, ``SCALE`` = 1 in the metric's unit
  (the outputs and references are angles of order 1 rad).

A value below its floor is written ``< floor`` and is never ranked: two such values are a tie, and a
comparison decided only by such ties is inconclusive.  Only the errors are floored (tracking and
estimation); efforts are large numbers the integrator resolves to its relative tolerance.
"""

from __future__ import annotations

import dataclasses
import math

from flexlab.config.schema import SimConfig

FACTOR = 10.0  # a number above its floor has at most ~1/FACTOR relative error
SCALE = 1.0  # [rad] the magnitude the relative tolerance applies to
FLOORED = ("max_abs_s1_final", "rms_s1_final")


def tolerance_floor(sim: SimConfig) -> float:
    """What a run at ``sim``'s tolerances resolves, without a second run."""
    return FACTOR * (sim.rtol * SCALE + sim.atol)


def crosscheck_floor(a, b, second: SimConfig) -> float:
    """FACTOR x |a - b| (the first run's error, the second being 100 x tighter), at least what the second
    run resolves; the tolerance floor of the second run when a value is missing."""
    own = tolerance_floor(second)
    if _missing(a) or _missing(b):
        return own
    return max(FACTOR * abs(float(a) - float(b)), own)


def floors(sim: SimConfig, crosscheck=None, names=FLOORED) -> dict[str, float]:
    """Each floored metric's floor for a run at ``sim``, from its cross-check record when it has one."""
    if crosscheck is None:
        return {name: tolerance_floor(sim) for name in names}
    second = _second_sim(sim, crosscheck)
    rows = {r["metric"]: r for r in crosscheck.metrics}
    return {name: crosscheck_floor(rows[name]["value"], rows[name]["crosscheck"], second) if name in rows
            else tolerance_floor(sim) for name in names}


def _second_sim(sim: SimConfig, crosscheck) -> SimConfig:
    return dataclasses.replace(sim, rtol=crosscheck.rtol, atol=crosscheck.atol)


def below(value, floor: float | None) -> bool:
    """A finite value under its floor (unresolved)."""
    return floor is not None and not _missing(value) and abs(float(value)) < floor


def interval(value, floor: float | None) -> tuple[float, float]:
    """What a value tells: [0, floor] below the floor, the value itself above it (NaN: no value)."""
    if _missing(value):
        return (math.nan, math.nan)
    if below(value, floor):
        return (0.0, float(floor))
    return (float(value), float(value))


def compare(a, b, floor_a: float | None, floor_b: float | None) -> str:
    """'a', 'b' or 'tie' for lower-is-better errors; a value below its floor is any number under it, so it
    beats another only when the other lies above that floor; NaN (no value) always loses."""
    if _missing(a) and _missing(b):
        return "tie"
    if _missing(b):
        return "a"
    if _missing(a):
        return "b"
    lo_a, hi_a = interval(a, floor_a)
    lo_b, hi_b = interval(b, floor_b)
    if hi_a < lo_b:
        return "a"
    if hi_b < lo_a:
        return "b"
    if below(a, floor_a) or below(b, floor_b):
        return "tie"
    return "a" if a < b else "b" if b < a else "tie"


def shown(value, floor: float | None, fmt) -> str:
    """``fmt(value)``, or ``< floor`` when the value is below its floor."""
    return f"< {fmt(floor)}" if below(value, floor) else fmt(value)


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


__all__ = ["FACTOR", "FLOORED", "below", "compare", "crosscheck_floor", "floors", "interval", "shown",
           "tolerance_floor"]
