"""A claim of the paper, judged: statement, check, measured value, threshold, verdict.

A verdict is always computed from a measurement and a threshold; the
``detail`` says in one line what was compared and why the verdict follows.
A claim about a part the loop does not have (an observer claim for a
state-feedback controller) is ``not applicable``, with the reason in
``detail``: never a verdict borrowed from another part of the loop.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum
from typing import Any


class Verdict(str, Enum):
    """A claim's outcome on the system in the loop; ``not applicable`` where the claim does not concern it."""
    HOLDS = "holds"
    FAILS = "fails"
    INCONCLUSIVE = "inconclusive"
    NOT_APPLICABLE = "not applicable"


@dataclass(frozen=True)
class Claim:
    """One claim judged: the paper's statement, how it is checked, the verdict, the measured value against its
    threshold, why, and the evidence behind it."""
    id: str  # "P1", "P2a", ...
    statement: str  # what the paper says
    check: str  # how it is checked here
    verdict: Verdict
    value: Any  # the measured number (or small structure)
    threshold: Any  # what it was compared with
    detail: str  # one line: the comparison and its outcome
    # The numbers behind the verdict (eigenvalues, P, vertices ...), plain JSON values.
    evidence: dict = field(default_factory=dict)
    # With sim.crosscheck: the same claim judged on the run repeated by a second integrator at 100 x
    # tighter tolerances (integrator, rtol, atol, status, verdict, value; flexlab.claims.crosscheck).
    crosscheck: dict | None = None
    # A trajectory claim (P3-P5) or a user's spec is also a formula over the run's signals: its space
    # robustness (> 0 satisfied, < 0 violated; None when it is not a finite number, with the reason in
    # ``spec["note"]``) and the record of the formula (flexlab.claims.formulas: formula, dt, unit, parts).
    robustness: float | None = None
    spec: dict | None = None

    def _differs(self) -> bool:
        return self.crosscheck is not None and self.crosscheck["verdict"] != self.verdict.value

    @property
    def fragile(self) -> bool:
        """Does the verdict change with the numerics (a second run that completed or diverged says otherwise)?"""
        return self._differs() and self.crosscheck.get("status") != "failed"

    @property
    def unconfirmed(self) -> bool:
        """Could the cross-check not judge it (its solver gave up, so its verdict differs for want of data)?"""
        return self._differs() and self.crosscheck.get("status") == "failed"

    def to_dict(self) -> dict:
        """The claim as claims.json keeps it (the verdict as its text)."""
        d = asdict(self)
        d["verdict"] = self.verdict.value
        if self.crosscheck is None:
            del d["crosscheck"]
        else:
            d["fragile"], d["unconfirmed"] = self.fragile, self.unconfirmed
        if self.spec is None:
            del d["robustness"], d["spec"]
        else:  # the robustness beside the verdict and value
            d = {k: d[k] for k in ("id", "statement", "check", "verdict", "value", "threshold", "robustness")} | d
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Claim":
        """The claim :meth:`to_dict` wrote (as read back from ``claims.json``)."""
        return cls(id=d["id"], statement=d["statement"], check=d["check"], verdict=Verdict(d["verdict"]),
                   value=d.get("value"), threshold=d.get("threshold"), detail=d.get("detail", ""),
                   evidence=d.get("evidence") or {}, crosscheck=d.get("crosscheck"), robustness=d.get("robustness"),
                   spec=d.get("spec"))


def not_applicable(claim_id: str, statement: str, check: str, reason: str) -> Claim:
    """A claim that does not apply to the system in the loop, and why."""
    return Claim(claim_id, statement, check, Verdict.NOT_APPLICABLE, None, None, reason)
