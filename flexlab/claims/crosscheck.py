"""Verdicts that check their own numerics: the run again with a second integrator, 100 x tighter.

With ``sim.crosscheck: <integrator>`` the run is repeated by that integrator at ``sim.rtol / 100`` and
``sim.atol / 100`` (same loop, parameters, start and grid).  Two things are compared:

- the headline metrics (final-window max |s1| and RMS s1, max |u|, the final-window max of every
  estimation error): they *agree* when |a - b| <= max(``claims.crosscheck_rtol`` * max(|a|, |b|),
  ``claims.crosscheck_atol``) — relative agreement 1e-4 by default, the agreement the benchmark asks
  of every route (the reference integrators agree to ~1e-7 on the paper's runs), with an absolute
  floor of 1e-8 below which differences are rounding (an exact observer's errors are ~1e-13 and
  differ between integrators by tens of percent) — or when neither run reached the final window;
- every claim's verdict, judged again on the second run: a verdict that differs is *fragile* (it
  depends on the numerics, not on the system), unless the second run's solver gave up (status
  ``failed``): then the claim is *unconfirmed* (the second run could not judge it).  Such a claim keeps
  its own verdict and value and carries the second run's in ``crosscheck``, with ``fragile`` and
  ``unconfirmed`` (``claims.json``, the verdict table).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

from flexlab.claims.claim import Claim
from flexlab.config.schema import FlexlabConfig, SimConfig

TIGHTER = 100.0  # the second run's tolerances are the run's divided by this
TRACKING = ("max_abs_s1_final", "rms_s1_final", "max_abs_u")


def crosscheck_sim(sim: SimConfig) -> SimConfig:
    """The second run's settings: integrator ``sim.crosscheck``, tolerances 100 x tighter, no further cross-check."""
    return dataclasses.replace(sim, integrator=sim.crosscheck, rtol=sim.rtol / TIGHTER, atol=sim.atol / TIGHTER,
                               crosscheck=None)


def headline_metrics(layout) -> list[str]:
    """The metrics compared: tracking, effort, and the final-window max of each estimation error."""
    return [*TRACKING, *(f"max_abs_{e}_final" for e in layout.estimation_errors)]


def agree(a, b, rtol: float, atol: float) -> bool:
    """|a - b| <= max(rtol * max(|a|, |b|), atol); two missing values agree, one missing does not."""
    if _missing(a) or _missing(b):
        return _missing(a) and _missing(b)
    return abs(a - b) <= max(rtol * max(abs(a), abs(b)), atol)


def relative_difference(a, b) -> float | None:
    """|a - b| / max(|a|, |b|) (0 when both are 0); None when a run has no value (NaN or None)."""
    if _missing(a) or _missing(b):
        return None
    scale = max(abs(a), abs(b))
    return 0.0 if scale == 0 else abs(a - b) / scale


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


@dataclass(frozen=True)
class CrossCheck:
    """The second run and how it compares with the first."""

    integrator: str  # the second run's
    rtol: float
    atol: float
    reference: str  # the first run's integrator and tolerance, for the reader
    status: str  # the second run's status
    threshold: float  # claims.crosscheck_rtol
    floor: float  # claims.crosscheck_atol
    metrics: list[dict]  # metric, value, crosscheck, rel_diff, agree
    claims: list[dict]  # id, verdict, crosscheck_verdict, value, crosscheck_value, fragile
    second_metrics: dict = dataclasses.field(default_factory=dict)  # every metric of the second run

    @property
    def fragile(self) -> list[str]:
        """The claims whose verdict the second integrator changed."""
        return [c["id"] for c in self.claims if c["fragile"]]

    @property
    def unconfirmed(self) -> list[str]:
        """The claims the second integrator could not confirm (its run did not finish)."""
        return [c["id"] for c in self.claims if c.get("unconfirmed")]

    @property
    def disagreeing(self) -> list[str]:
        """The metrics on which the two integrators disagree beyond their tolerance."""
        return [m["metric"] for m in self.metrics if not m["agree"]]

    def to_dict(self) -> dict:
        """The cross-check as crosscheck.json keeps it, with the lists above."""
        return {**dataclasses.asdict(self), "fragile_claims": self.fragile, "unconfirmed_claims": self.unconfirmed,
                "disagreeing_metrics": self.disagreeing}

    @classmethod
    def from_dict(cls, d: dict) -> "CrossCheck":
        """The record :meth:`to_dict` wrote (``crosscheck.json`` read back)."""
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls) if f.name in d})


def compare(cfg: FlexlabConfig, layout, metrics: dict, second: dict, claims: Sequence[Claim],
            second_claims: Sequence[Claim], second_status: str) -> tuple[CrossCheck, list[Claim]]:
    """The cross-check record, and the claims with the second run's verdict and value attached."""
    threshold, floor, sim = cfg.claims.crosscheck_rtol, cfg.claims.crosscheck_atol, crosscheck_sim(cfg.sim)
    rows = []
    for name in headline_metrics(layout):
        a, b = metrics.get(name), second.get(name)
        rows.append({"metric": name, "value": a, "crosscheck": b, "rel_diff": relative_difference(a, b),
                     "agree": agree(a, b, threshold, floor)})
    annotated = recheck(claims, second_claims, sim, second_status)
    verdicts = [{"id": c.id, "verdict": c.verdict.value, "crosscheck_verdict": c.crosscheck["verdict"],
                 "value": c.value, "crosscheck_value": c.crosscheck["value"], "fragile": c.fragile,
                 "unconfirmed": c.unconfirmed} for c in annotated]
    reference = f"{cfg.sim.integrator} rtol {cfg.sim.rtol:g}"
    return (CrossCheck(sim.integrator, sim.rtol, sim.atol, reference, second_status, threshold, floor, rows,
                       verdicts, dict(second)), annotated)


def recheck(claims: Sequence[Claim], second_claims: Sequence[Claim], sim: SimConfig, status: str) -> list[Claim]:
    """``claims`` with the verdict and value (and robustness) of the same claims judged on the second run(s)
    (a run's claims, or a comparison's P7 on its variants' cross-check runs); ``status``: the worst of those
    runs' statuses."""
    by_id = {c.id: c for c in second_claims}
    return [dataclasses.replace(c, crosscheck={"integrator": sim.integrator, "rtol": sim.rtol, "atol": sim.atol,
                                               "status": status, "verdict": by_id[c.id].verdict.value,
                                               "value": by_id[c.id].value,
                                               **({"robustness": by_id[c.id].robustness} if c.spec else {})})
            for c in claims]
