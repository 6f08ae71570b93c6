"""The user's specifications (config ``specs: {name: formula}``), judged on a run as claims ``spec:<name>``.

A formula reads the loop's logged signals by the names ``timeseries.parquet`` gives them (x1, e1, y, yr,
u, s1, ...).  It is checked against them once the loop is built, before anything is simulated
(:func:`compile_user_specs`: a ConfigError naming ``specs.<name>`` and the column).  After the run its
robustness at t = 0 decides the verdict: > 0 ``holds``, < 0 ``fails``, 0 ``inconclusive`` (on the
boundary).  A run that stopped before T (diverged, failed) decides only a formula that reads no sample
after the stop; otherwise the verdict is ``inconclusive`` and the robustness on the samples the run has
is recorded with the reason.
"""

from __future__ import annotations

import math

from flexlab.claims.claim import Claim, Verdict
from flexlab.config.schema import FlexlabConfig
from flexlab.config.validate import ConfigError
from flexlab.specs import Spec, SpecSyntaxError, compile_spec
from flexlab.sim.result import SimResult, Status

PREFIX = "spec:"


def compile_user_specs(cfg: FlexlabConfig, signal_names: list[str]) -> dict[str, Spec]:
    """Every ``specs.<name>`` bound to the loop's logged signals; ConfigError for a formula that does not fit."""
    specs = {}
    for name, text in cfg.specs.items():
        try:
            specs[name] = compile_spec(text, signal_names, cfg.sim.dt)
        except SpecSyntaxError as err:
            raise ConfigError(f"specs.{name}", text, str(err)) from None
    return specs


def judge_user_specs(specs: dict[str, Spec], result: SimResult) -> list[Claim]:
    """One claim per specification, in the config's order."""
    return [judge_spec(name, spec, result) for name, spec in specs.items()]


def judge_spec(name: str, spec: Spec, result: SimResult) -> Claim:
    """The user's spec ``name`` judged on a run as the claim ``spec:<name>``: its verdict is its robustness's sign."""
    rho = spec.robustness_of(result)
    t_end = float(result.t[-1]) if result.t.size else 0.0
    grid = f"on the {spec.dt:g}-s output grid"
    check = f"{spec.text}: space robustness at t = 0 {grid} (> 0 satisfied, < 0 violated)"
    statement = f"the user's specification '{name}' (config specs.{name})"
    reads = "to the end of the run" if math.isinf(spec.horizon_s) else f"up to t = {spec.horizon_s:g} s"
    stopped = result.status is not Status.OK and spec.horizon_s > t_end + 1e-9 * spec.dt
    if math.isnan(rho):
        verdict, detail = Verdict.INCONCLUSIVE, "no robustness: a signal it reads is not finite"
    elif stopped:
        verdict = Verdict.INCONCLUSIVE
        detail = (f"the run {result.status.value} at t = {t_end:.4g} s, but the formula reads samples {reads}: "
                  f"robustness {rho:.4g} on the samples the run has")
    elif rho > 0:
        verdict, detail = Verdict.HOLDS, f"robustness {rho:.4g} > 0: satisfied {grid}"
    elif rho < 0:
        verdict, detail = Verdict.FAILS, f"robustness {rho:.4g} < 0: violated {grid}"
    else:
        verdict, detail = Verdict.INCONCLUSIVE, f"robustness 0: on the boundary {grid}"
    if not stopped and math.isfinite(spec.horizon_s) and spec.horizon_s > t_end + 1e-9 * spec.dt:
        detail += f" (it reads samples {reads}; its windows are cut at the run's end, t = {t_end:.4g} s)"
    note = f"its sign does not decide the claim: {detail}" if verdict is Verdict.INCONCLUSIVE else ""
    finite = rho if math.isfinite(rho) else None
    if finite is None and not math.isnan(rho):
        note = "; ".join(filter(None, [f"{rho}: every window of the formula is empty (the run ended before it)",
                                       note]))
    record = {"formula": spec.text, "robustness": finite, "dt": spec.dt, "unit": "the predicates' own"}
    if note:
        record["note"] = note
    return Claim(f"{PREFIX}{name}", statement, check, verdict, finite, 0.0, detail, robustness=finite, spec=record)
