"""Claims P6–P8: the paper's scheme against the baselines it cites (docs/claims.md).

- P6 (complexity): DSC avoids backstepping's "explosion of complexity".
- P7 (superiority): the scheme is superior, metric by metric, to each baseline.
- P8 (robustness): the scheme handles model uncertainty (nominal ≠ true).

Each function takes measurements already made (law sizes, metrics, the
robustness grid) and returns judged :class:`Claim` objects; nothing here
simulates.
"""

from __future__ import annotations

import math
from typing import Sequence

from flexlab.claims import floor as accuracy
from flexlab.claims.claim import Claim, Verdict
from flexlab.analysis.complexity import StepSize

# Metrics P7 compares (lower is better), and whether they decide the verdict.
TRACKING_METRICS = ("max_abs_s1_final", "rms_s1_final")
EFFORT_METRICS = ("max_abs_u", "control_energy")
METRIC_LABELS = {
    "max_abs_s1_final": "final-window max |s1|",
    "rms_s1_final": "final-window RMS s1",
    "max_abs_u": "max |u|",
    "control_energy": "∫u² dt",
}


def _strictly_increasing(values: Sequence[float]) -> bool:
    return all(b > a for a, b in zip(values, values[1:]))


def p6_complexity(dsc: Sequence[StepSize] | None, backstepping: Sequence[StepSize] | None) -> Claim:
    """Holds when backstepping's marginal step cost grows at every step while DSC's stops growing.

    "Stops growing": DSC's last step adds no more operations than its most
    expensive earlier step (its cost per step is bounded, not increasing with
    the depth of the recursion); "grows": backstepping's marginal operations
    strictly increase from each step to the next.
    """
    statement = "DSC avoids the explosion of complexity of backstepping (Sec. 1, 3)"
    check = ("operations each design step adds (CasADi SX graph after CSE), α1, α2, α3, u: "
             "DSC vs backstepping with every α_i' taken symbolically")
    threshold = "backstepping: marginal ops strictly increasing; DSC: last step ≤ max of earlier steps"
    if not dsc or not backstepping:
        return Claim("P6", statement, check, Verdict.INCONCLUSIVE, None, threshold,
                     "needs both an nn_dsc and a backstepping variant in the comparison")
    d = [s.marginal_ops for s in dsc]
    b = [s.marginal_ops for s in backstepping]
    dsc_flat = len(d) >= 2 and d[-1] <= max(d[:-1])
    bs_grows = _strictly_increasing(b)
    verdict = Verdict.HOLDS if dsc_flat and bs_grows else Verdict.FAILS
    total_d, total_b = dsc[-1].ops, backstepping[-1].ops
    detail = (f"marginal ops per step: DSC {d} ({'bounded' if dsc_flat else 'growing'}), "
              f"backstepping {b} ({'grows at every step' if bs_grows else 'does not grow at every step'}); "
              f"whole law u: DSC {total_d} ops vs backstepping {total_b} ops "
              f"({'DSC larger' if total_d > total_b else 'backstepping larger'} in absolute size)")
    value = {"dsc_marginal_ops": d, "backstepping_marginal_ops": b,
             "dsc_u_ops": total_d, "backstepping_u_ops": total_b}
    return Claim("P6", statement, check, verdict, value, threshold, detail)


def _better(a: float, b: float) -> str:
    """'a', 'b' or 'tie' for lower-is-better numbers; NaN (no data) always loses."""
    if math.isnan(a) and math.isnan(b):
        return "tie"
    if math.isnan(b) or (not math.isnan(a) and a < b):
        return "a"
    if math.isnan(a) or b < a:
        return "b"
    return "tie"


def _num(metrics: dict, key: str) -> float:
    v = metrics.get(key)
    return math.nan if v is None else float(v)


def p7_superiority(claimed: str, metrics: dict[str, dict],
                   floors: dict[str, dict[str, float]] | None = None) -> list[Claim]:
    """One claim per baseline: does ``claimed`` beat it on tracking (final-window max and RMS of s1)?

    Holds if it is better on both tracking metrics, fails if worse on both,
    inconclusive if split.  Effort (max |u|, ∫u² dt) is reported, not judged:
    the paper's claim is about tracking.  A run that did not finish has no
    final-window numbers and loses every comparison.  ``floors`` (variant ->
    metric -> accuracy floor, :mod:`flexlab.claims.floor`): a tracking number
    below its floor is any number under it; a metric it leaves undecided is a
    tie that makes the verdict inconclusive, never a loss.
    """
    floors = floors or {}
    ours = metrics[claimed]
    claims = []
    for k, (label, theirs) in enumerate((lbl, m) for lbl, m in metrics.items() if lbl != claimed):
        wins, parts, unresolved = {}, [], []
        for key in TRACKING_METRICS + EFFORT_METRICS:
            a, b = _num(ours, key), _num(theirs, key)
            fa, fb = floors.get(claimed, {}).get(key), floors.get(label, {}).get(key)
            w = accuracy.compare(a, b, fa, fb) if key in TRACKING_METRICS else _better(a, b)
            wins[key] = {"a": claimed, "b": label, "tie": "tie"}[w]
            low = accuracy.below(a, fa) or accuracy.below(b, fb)
            if key in TRACKING_METRICS and w == "tie" and low:
                unresolved.append(key)
            ratio = b / a if a and not math.isnan(a) and not math.isnan(b) and not low else math.nan
            parts.append(f"{METRIC_LABELS[key]}: {_floored(a, fa)} vs {_floored(b, fb)} → {wins[key]}"
                         + (" (below the integrator's floor)" if w == "tie" and low else "")
                         + (f" (baseline/ours = {ratio:.3g})" if not math.isnan(ratio) else ""))
        tracking_wins = [wins[key] == claimed for key in TRACKING_METRICS]
        if unresolved:
            verdict = Verdict.INCONCLUSIVE
        elif all(tracking_wins):
            verdict = Verdict.HOLDS
        elif not any(tracking_wins):
            verdict = Verdict.FAILS
        else:
            verdict = Verdict.INCONCLUSIVE
        value = {key: {"ours": _num(ours, key), "baseline": _num(theirs, key), "winner": wins[key]}
                 for key in wins}
        for key in TRACKING_METRICS:
            value[key]["floor_ours"] = floors.get(claimed, {}).get(key)
            value[key]["floor_baseline"] = floors.get(label, {}).get(key)
        claims.append(Claim(
            f"P7{chr(ord('a') + k)}", f"the scheme is superior (Sec. 5): {claimed} vs {label}",
            "same plant, reference, horizon and metrics; lower is better",
            verdict, value, f"{claimed} lower on both {', '.join(METRIC_LABELS[k] for k in TRACKING_METRICS)}",
            "; ".join(parts)))
    return claims


def _floored(v: float, floor: float | None) -> str:
    return accuracy.shown(v, floor, lambda x: f"{x:.3g}")


def p8_robustness(claimed: str, grid: Sequence[dict], tolerance: float) -> Claim:
    """Where does ``claimed`` keep the final-window max |s1| within ``tolerance`` under mismatch?

    ``grid`` rows: label, param, mismatch (true = nominal * (1 + mismatch)),
    status, max_abs_s1_final.  Holds if within tolerance at every point,
    fails otherwise; the detail lists the points inside and outside, and how
    many points each other controller keeps within the same tolerance.
    """
    rows = [r for r in grid if r["label"] == claimed]
    statement = "the NN handles model uncertainty (Sec. 1, 4)"
    check = "true K, MgL = nominal · (1 + m); final-window max |s1| of every run"
    threshold = f"final-window max |s1| ≤ {tolerance:g} rad at every mismatch"
    if not rows:
        return Claim("P8", statement, check, Verdict.INCONCLUSIVE, None, threshold, f"no robustness runs for {claimed}")

    def within(r):
        v = r["max_abs_s1_final"]
        return r["status"] == "ok" and v is not None and not math.isnan(v) and v <= tolerance

    def name(r):
        return f"{r['param']} {r['mismatch']:+.0%}"

    inside = [name(r) for r in rows if within(r)]
    outside = [f"{name(r)} ({r['status']}, {_fmt(r['max_abs_s1_final'])})" for r in rows if not within(r)]
    verdict = Verdict.HOLDS if not outside else Verdict.FAILS
    others = {r["label"] for r in grid} - {claimed}
    context = [f"{lbl} {sum(within(r) for r in grid if r['label'] == lbl)}/"
               f"{sum(r['label'] == lbl for r in grid)}" for lbl in sorted(others)]
    detail = (f"{claimed}: within {tolerance:g} rad at {len(inside)}/{len(rows)} points"
              + (f" [{', '.join(inside)}]" if inside else "")
              + (f"; outside at {', '.join(outside)}" if outside else "")
              + (f"; for comparison, within tolerance: {', '.join(context)}" if context else ""))
    finished = [_num(r, "max_abs_s1_final") for r in rows
                if r["status"] == "ok" and not math.isnan(_num(r, "max_abs_s1_final"))]
    value = {"within": len(inside), "points": len(rows), "lost": len(rows) - len(finished),
             "worst_finished": max(finished, default=math.nan)}
    return Claim("P8", statement, check, verdict, value, threshold, detail)


def _fmt(v) -> str:
    return "no final window" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3g}"
