"""The result of one simulation: data on the output grid plus its own status.

Like diffrax's solution object, a SimResult says how the run ended instead of
raising: ``ok``, ``diverged`` (state non-finite or beyond the configured bound,
with the time) or ``failed`` (the solver gave up, with its message).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Optional

import numpy as np

if TYPE_CHECKING:
    import pandas as pd


class Status(str, Enum):
    OK = "ok"
    DIVERGED = "diverged"
    FAILED = "failed"


def first_divergence(max_abs: np.ndarray, finite: np.ndarray, bound: float) -> tuple[int, int] | None:
    """Where a run diverged, from per-sample max |X| and finiteness: (first bad sample, samples to keep).

    The first output sample that is non-finite or beyond ``bound`` ends the run;
    it is kept when it is finite (it shows the excursion).  None: no such sample.
    Every engine decides divergence with this one rule.
    """
    with np.errstate(invalid="ignore"):
        bad = ~(finite & (max_abs <= bound))
    if not bad.any():
        return None
    first = int(np.argmax(bad))
    return first, first + 1 if finite[first] else first


def beyond_bound_message(bound: float, t_stop: float) -> str:
    return f"closed-loop state left |X| <= {bound:g} (sim.divergence_bound) at t = {t_stop:.4g} s"


def rows_divergence(rows: np.ndarray, bound: float) -> tuple[int, int] | None:
    """:func:`first_divergence` of a (samples x states) array."""
    with np.errstate(invalid="ignore"):
        return first_divergence(np.abs(rows).max(axis=1, initial=0.0), np.isfinite(rows).all(axis=1), bound)


@dataclass
class SimResult:
    t: np.ndarray  # (n,) output times actually reached
    states: np.ndarray  # (n, nx)
    state_names: list[str]
    signals: dict[str, np.ndarray]  # name -> (n,)
    status: Status
    message: str = ""
    t_stop: Optional[float] = None  # time of divergence / failure
    wall_time_s: float = 0.0  # integration only

    def frame(self) -> pd.DataFrame:
        """Time series table: t, then every logged signal."""
        import pandas as pd

        return pd.DataFrame({"t": self.t, **self.signals})

    def window(self, t_from: float) -> np.ndarray:
        """Boolean mask of samples with t >= t_from."""
        return self.t >= t_from - 1e-12
