"""The result of one simulation: data on the output grid plus its own status.

Like diffrax's solution object, a SimResult says how the run ended instead of
raising: ``ok``, ``diverged`` (a state non-finite or beyond its group's bound,
with the time and, in ``crossing``, which state: :mod:`flexlab.sim.divergence`)
or ``failed`` (the solver gave up, with its message).

Why a run stopped by an estimate is ``diverged`` too, with the crossing saying which group: the status
says how the run ended (before T: no final window, nothing measured after the stop), which every
consumer reads the same way whatever crossed; the crossing says why, for the messages and for P3.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Optional

import numpy as np

from flexlab.sim.divergence import Crossing

if TYPE_CHECKING:
    import pandas as pd


class Status(str, Enum):
    """How a run ended: every grid point reached, stopped by a state beyond its bound, or given up by the solver."""

    OK = "ok"
    DIVERGED = "diverged"
    FAILED = "failed"


@dataclass
class SimResult:
    """One run on the output grid up to where it stopped: times, states, logged signals, how it ended."""

    t: np.ndarray  # (n,) output times actually reached
    states: np.ndarray  # (n, nx)
    state_names: list[str]
    signals: dict[str, np.ndarray]  # name -> (n,)
    status: Status
    message: str = ""
    t_stop: Optional[float] = None  # time of divergence / failure
    wall_time_s: float = 0.0  # integration only
    crossing: Optional[Crossing] = None  # diverged: the state that crossed its bound (None: the rhs turned non-finite)

    def frame(self) -> pd.DataFrame:
        """Time series table: t, then every logged signal."""
        import pandas as pd  # only a caller that asks for a table pays pandas' import (a batch worker does not)

        return pd.DataFrame({"t": self.t, **self.signals})

    def window(self, t_from: float) -> np.ndarray:
        """Boolean mask of samples with t >= t_from."""
        return self.t >= t_from - 1e-12
