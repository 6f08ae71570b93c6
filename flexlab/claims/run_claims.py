"""Claims P3–P5 (docs/claims.md), judged on one simulated run.

A finite run can refute boundedness or convergence (it diverged, a signal
left its bound, the error did not come down) but can only be *consistent*
with them; a signal still growing at the end makes P3 ``inconclusive``, not
``holds``.  A run stopped by the solver (status ``failed``) proves nothing
either way, so its claims are inconclusive; a ``diverged`` run refutes them.
P3 says what was unbounded: a run stopped by an estimate (or a filter, a
weight ...) crossing its divergence bound while the plant's states stayed within
theirs fails P3 as "estimate unbounded", not as a plant that diverged.

Each verdict comes with the robustness of the claim written as a formula
(:mod:`flexlab.claims.formulas`): the same comparison as a signed distance,
so its sign is the verdict (:func:`with_robustness`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from flexlab.claims.claim import Claim, Verdict, not_applicable
from flexlab.claims.formulas import ClaimSpec, boundedness_spec, estimation_spec, tracking_spec
from flexlab.config.schema import FlexlabConfig
from flexlab.metrics import tracking_errors
from flexlab.sim.divergence import PLANT_GROUP, group_label
from flexlab.sim.result import SimResult, Status


def _stopped(result: SimResult) -> str:
    return f"the run {result.status.value} at t = {result.t_stop:.4g} s ({result.message})"


def unbounded_what(groups) -> str:
    """"unbounded" when a plant state or the input is among ``groups`` (or none is known), else, when only
    the controller's own states are, e.g. "estimate unbounded while the plant's states stayed within their
    bounds": the distinction P3's verdict states."""
    groups = set(groups)
    if not groups or groups & {PLANT_GROUP, "input"}:
        return "unbounded"
    names = sorted(group_label(g) for g in groups)
    labels = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"
    return f"{labels} unbounded while the plant's states stayed within their bounds"


def grouped_signals(result: SimResult | None, layout) -> dict[str, list[str]]:
    """P3's groups: every loop state in the group its owner declared, plus the inputs; in logging order."""
    groups: dict[str, list[str]] = {}
    for s in layout.states:
        groups.setdefault(s.group or "ungrouped", []).append(s.name)
    groups.setdefault("input", []).extend(layout.inputs)
    return groups


def _values(result: SimResult, name: str) -> np.ndarray:
    """A state's column of the integrated states, else the logged signal (an input)."""
    if name in result.state_names:
        return result.states[:, result.state_names.index(name)]
    return result.signals[name]


def finite_sup(values: np.ndarray) -> float:
    """sup |v| over the finite entries of ``values`` (NaN if there are none).

    One pass when every entry is finite (the usual case: the max of |v| is then finite), the
    filtered pass otherwise; the same number either way.
    """
    top = np.abs(values).max(initial=-np.inf)
    if np.isfinite(top):
        return float(top)
    finite = values[np.isfinite(values)]
    return float(np.abs(finite).max()) if finite.size else math.nan


def sups_over_bounds(result: SimResult, layout, bounds: dict[str, float]):
    """Per loop state and input: its sup |.| over the run and that sup / its group's bound.

    Returns (groups, sups, ratios); a ratio is NaN for a group without a bound (the
    validation refuses such a config).  The one measurement behind P3, on a single run
    and in a Monte Carlo job alike.  A state is measured on its column of the integrated
    states (every column in one pass), an input on its logged signal.
    """
    groups = grouped_signals(result, layout)
    names = [name for members in groups.values() for name in members]
    group_bounds = np.array([bounds.get(group, math.nan) for group, members in groups.items() for _ in members])
    column = {name: k for k, name in enumerate(result.state_names)}
    state_sups = _finite_sups(result.states.T)
    values = np.array([state_sups[column[n]] if n in column else finite_sup(result.signals[n]) for n in names])
    return groups, dict(zip(names, values.tolist())), dict(zip(names, (values / group_bounds).tolist()))


def _finite_sups(rows: np.ndarray) -> np.ndarray:
    """:func:`finite_sup` of every row of ``rows``, all finite rows in one pass."""
    if rows.size == 0 and rows.ndim < 2:
        return np.zeros(0)
    top = np.abs(rows).max(axis=1, initial=-np.inf)
    for i in np.flatnonzero(~np.isfinite(top)):
        top[i] = finite_sup(rows[i])
    return top


def worst_signal(result: SimResult, layout, bounds: dict[str, float], measured=None) -> dict[str, object]:
    """The state or input with the largest sup |.| / its group's bound: group, name, sup, bound.

    Beyond its bound (sup > bound) it is what makes a run unbounded; within, how close the run came.
    Empty strings and NaN when no signal has a finite sup and a bound.  ``measured``: this run's
    :func:`sups_over_bounds`, when already at hand.
    """
    groups, sups, ratios = measured or sups_over_bounds(result, layout, bounds)
    finite = [n for n, r in ratios.items() if not math.isnan(r)]
    if not finite:
        return {"worst_group": "", "worst_signal": "", "worst_sup": math.nan, "worst_bound": math.nan}
    name = max(finite, key=lambda n: ratios[n])
    group = next(g for g, names in groups.items() if name in names)
    return {"worst_group": group, "worst_signal": name, "worst_sup": sups[name], "worst_bound": float(bounds[group])}


def within_bounds(result: SimResult, layout, bounds: dict[str, float], measured=None) -> bool:
    """Did every state and input stay within its group's bound over the run? (``measured``: as in worst_signal.)"""
    _, _, ratios = measured or sups_over_bounds(result, layout, bounds)
    return all(r <= 1 for r in ratios.values() if not math.isnan(r))


def growth(values: np.ndarray, t: np.ndarray, window: float, floor: float) -> float | None:
    """Relative rise of the peak of |v| over the last window against the window before.

    None when the run is shorter than two windows or the last peak is below ``floor``.
    """
    if t.size == 0 or t[-1] - t[0] < 2 * window - 1e-9:
        return None
    last = np.abs(values[t >= t[-1] - window - 1e-12]).max()
    before = np.abs(values[(t >= t[-1] - 2 * window - 1e-12) & (t < t[-1] - window - 1e-12)]).max()
    if last < floor:
        return None
    return math.inf if before == 0 else float(last / before - 1)


def signal_names(result: SimResult) -> list[str]:
    """The names a claim's formula may read on this run: its states, then its logged signals."""
    return [*result.state_names, *(n for n in result.signals if n not in result.state_names)]


def claim_specs(cfg: FlexlabConfig, layout, names) -> dict[str, ClaimSpec]:
    """P3, P4 and P5 (when the loop has an estimator) as formulas over ``names`` (the states and logged
    signals of the loop: :func:`signal_names` of a run, or ``loop.state_names + loop.signal_names``).

    What a search for counterexamples evaluates: ``specs["P4"].spec.signals`` are the rows it reads,
    ``.spec.robustness(values)`` the number on one trajectory or a batch, and
    ``.robustness(result)`` the claim's number on a run (capped by its divergence crossing).
    """
    specs = {"P3": boundedness_spec(cfg, grouped_signals(None, layout), names),
             "P4": tracking_spec(cfg, layout, names), "P5": estimation_spec(cfg, layout, names)}
    return {k: v for k, v in specs.items() if v is not None}


def with_robustness(claim: Claim, spec: ClaimSpec | None, result: SimResult, cfg: FlexlabConfig) -> Claim:
    """``claim`` with the robustness of its formula on ``result`` and the formula's record beside it.

    The sign is the verdict for ``holds`` (>= 0) and ``fails`` (< 0); for an ``inconclusive`` claim the
    number is recorded with the reason its sign does not decide the claim (the verdict's detail).
    """
    if spec is None:
        return claim
    note = f"its sign does not decide the claim ({claim.verdict.value}): {claim.detail}" \
        if claim.verdict is Verdict.INCONCLUSIVE else ""
    _, record = spec.record(result, note)
    return dataclasses.replace(claim, robustness=record["robustness"], spec=record)


def judge_boundedness(cfg: FlexlabConfig, result: SimResult, layout) -> Claim:
    """P3 (see :func:`boundedness_verdict`), with the robustness of its formula."""
    spec = boundedness_spec(cfg, grouped_signals(result, layout), signal_names(result))
    return with_robustness(boundedness_verdict(cfg, result, layout), spec, result, cfg)


def boundedness_verdict(cfg: FlexlabConfig, result: SimResult, layout) -> Claim:
    """P3: sup-norm of every loop state and input against its group's bound, plus growth at the end."""
    c = cfg.claims
    statement = "All closed-loop signals are semiglobally uniformly ultimately bounded (Sec. 4)."
    check = (f"sup |.| over the run of every loop state and input against its group's bound in "
             f"claims.signal_bounds; peak over the last {c.growth_window_s:.4g} s against the "
             f"{c.growth_window_s:.4g} s before (claims.growth_tol = {c.growth_tol:g})")
    groups, sups, ratios = sups_over_bounds(result, layout, c.signal_bounds)
    rises = {name: growth(_values(result, name), result.t, c.growth_window_s, c.growth_floor) for name in sups}
    checked = {n: r for n, r in ratios.items() if not math.isnan(r)}
    worst = max(checked, key=checked.get) if checked else None
    value = checked[worst] if worst else math.nan
    evidence = {"sup": sups, "sup_over_bound": ratios, "growth": rises, "bounds": dict(c.signal_bounds),
                "groups": groups}
    growing = {n: g for n, g in rises.items() if g is not None and g > c.growth_tol}
    if result.status is Status.DIVERGED:
        crossed = [result.crossing.group] if result.crossing is not None else []
        verdict, detail = Verdict.FAILS, f"{unbounded_what(crossed)}: {_stopped(result)}"
    elif worst is not None and value > 1:  # refuted by the data, even if the solver stopped later
        over = [n for n, r in checked.items() if r > 1]
        verdict = Verdict.FAILS
        over_groups = [g for g, names in groups.items() if set(names) & set(over)]
        kind = unbounded_what(over_groups)
        detail = ("" if kind == "unbounded" else f"{kind}: ") + "beyond their bounds: " + ", ".join(
            f"sup|{n}| = {sups[n]:.4g} > {sups[n] / ratios[n]:.4g}" for n in over)
        if result.status is Status.FAILED:
            detail += f"; then {_stopped(result)}"
    elif result.status is Status.FAILED:
        verdict, detail = Verdict.INCONCLUSIVE, f"within bounds until {_stopped(result)}; nothing is known after that"
    elif worst is None:
        verdict, detail = Verdict.INCONCLUSIVE, "no signal has a configured bound (claims.signal_bounds)"
    elif growing:
        verdict = Verdict.INCONCLUSIVE
        detail = (f"all within bounds (worst sup|{worst}| = {sups[worst]:.4g}, {value:.0%} of its bound) but still "
                  "growing at the end: " + ", ".join(f"{n} peak +{g:.1%}" for n, g in growing.items())
                  + f" over the last {c.growth_window_s:.4g} s; a {cfg.sim.T:g}-s run cannot show these are bounded")
    elif result.t[-1] - result.t[0] < 2 * c.growth_window_s - 1e-9:
        verdict = Verdict.INCONCLUSIVE
        detail = (f"within bounds (worst sup|{worst}| = {sups[worst]:.4g}), but the run is shorter than two "
                  f"growth windows (2 x {c.growth_window_s:.4g} s): growth not checked")
    else:
        verdict = Verdict.HOLDS
        detail = (f"every signal within its bound (worst sup|{worst}| = {sups[worst]:.4g}, {value:.0%} of its bound) "
                  f"and none growing over the last {c.growth_window_s:.4g} s")
    return Claim("P3", statement, check, verdict, value, 1.0, detail, evidence)


def settling_time(t: np.ndarray, s: np.ndarray, tol: float) -> float | None:
    """First sample time after which |s| stays <= tol to the end (None: it never does)."""
    above = np.flatnonzero(~(np.abs(s) <= tol))
    if above.size == 0:
        return float(t[0])
    return None if above[-1] == t.size - 1 else float(t[above[-1] + 1])


def judge_tracking(cfg: FlexlabConfig, result: SimResult, metrics: dict, layout) -> Claim:
    """P4 (see :func:`tracking_verdict`), with the robustness of its formula."""
    spec = tracking_spec(cfg, layout, signal_names(result))
    return with_robustness(tracking_verdict(cfg, result, metrics, layout), spec, result, cfg)


def tracking_verdict(cfg: FlexlabConfig, result: SimResult, metrics: dict, layout) -> Claim:
    """P4: ultimate bound of |s1| over the final window (worst output), and the settling time."""
    tol = cfg.claims.tracking_tol
    statement = "The tracking error s1 = y - yr converges to a small neighbourhood of zero (Sec. 4)."
    check = (f"max |s1| over the final {cfg.metrics.final_window_s:g} s (worst output) against "
             "claims.tracking_tol; settling time after which |s1| stays below it")
    value = metrics["max_abs_s1_final"]
    s1 = np.max(np.abs(np.vstack(tracking_errors(result, layout))), axis=0) if result.t.size else np.zeros(0)
    settle = settling_time(result.t, s1, tol) if result.t.size else None
    evidence = {"settling_time": settle, "rms_s1_final": metrics.get("rms_s1_final")}
    if result.status is Status.DIVERGED:
        return Claim("P4", statement, check, Verdict.FAILS, value, tol, f"tracking lost: {_stopped(result)}", evidence)
    if result.status is Status.FAILED or value is None or math.isnan(value):
        return Claim("P4", statement, check, Verdict.INCONCLUSIVE, value, tol,
                     f"the final window was not reached: {_stopped(result)}", evidence)
    settled = (f"|s1| <= {tol:g} from t = {settle:.4g} s on" if settle is not None
               else f"|s1| still exceeds {tol:g} at the end")
    if value <= tol:
        return Claim("P4", statement, check, Verdict.HOLDS, value, tol,
                     f"max |s1| over the final window {value:.4g} <= {tol:g} rad; {settled}", evidence)
    return Claim("P4", statement, check, Verdict.FAILS, value, tol,
                 f"max |s1| over the final window {value:.4g} > {tol:g} rad; {settled}", evidence)


P5_STATEMENT = "The estimates track the actual states with small errors (Figs. 2–5)."


def judge_estimation(cfg: FlexlabConfig, result: SimResult, metrics: dict, layout) -> Claim:
    """P5 (see :func:`estimation_verdict`), with the robustness of its formula."""
    spec = estimation_spec(cfg, layout, signal_names(result))
    return with_robustness(estimation_verdict(cfg, result, metrics, layout), spec, result, cfg)


def estimation_verdict(cfg: FlexlabConfig, result: SimResult, metrics: dict, layout) -> Claim:
    """P5: ultimate bound of every estimation error of the loop's estimator over the final window."""
    tol = cfg.claims.estimation_tol
    statement = P5_STATEMENT
    errors = layout.estimation_errors
    what = ", ".join(f"{p.error} = {p.true} - {p.estimate}" for p in layout.estimates)
    check = (f"max |error| over the final {cfg.metrics.final_window_s:g} s of every estimate of the "
             f"{layout.estimator} estimator ({what}) against claims.estimation_tol")
    if not errors:
        return not_applicable("P5", statement, check, "no estimator in the loop")
    bounds = {e: metrics[f"max_abs_{e}_final"] for e in errors}
    evidence = {"max_abs_final": bounds}
    if result.status is Status.DIVERGED:
        return Claim("P5", statement, check, Verdict.FAILS, None, tol, f"estimation lost: {_stopped(result)}", evidence)
    if result.status is Status.FAILED or any(b is None or math.isnan(b) for b in bounds.values()):
        return Claim("P5", statement, check, Verdict.INCONCLUSIVE, None, tol,
                     f"the final window was not reached: {_stopped(result)}", evidence)
    worst = max(bounds, key=bounds.get)
    listing = ", ".join(f"{n} {b:.3g}" for n, b in bounds.items())
    verdict = Verdict.HOLDS if bounds[worst] <= tol else Verdict.FAILS
    relation = "<=" if verdict is Verdict.HOLDS else ">"
    return Claim("P5", statement, check, verdict, bounds[worst], tol,
                 f"worst max|{worst}| = {bounds[worst]:.3g} {relation} {tol:g} ({listing})", evidence)
