"""When a run stops as ``diverged``, and what diverged: every loop state against its group's bound.

Each state of a closed loop belongs to the P3 group its owner declares (plant ``states``, the
observer's or ESO's ``estimates``, DSC ``filters``, NN ``weights``, ``robust_terms``, the ESO's
``lumped`` term).  ``sim.divergence_bounds`` gives each group its bound; ``sim.divergence_bound``, when
set, is one bound for every group (what it meant before the groups had their own).  Every route
(SUNDIALS, the compiled drivers, the sampled-data loop, batches) stops at the first output sample where
a state is non-finite or beyond its bound, and reports that state as a :class:`Crossing`: its group,
name, value, bound and time.

Why per group: an estimate may pass a bound the plant never reaches (the ESO's lumped term under noise
grows to many times the plant's states while the plant tracks).  One bound for everything stops such
a run and calls it diverged when it is the estimate that is unbounded; a group's own bound lets the
run go on, and a run that is stopped says which kind of signal stopped it.  The bound stops the
integration; whether a signal is *bounded* in P3's sense is judged by ``claims.signal_bounds``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

PLANT_GROUP = "states"
GROUP_LABELS = {"states": "plant state", "estimates": "estimate", "filters": "filter", "weights": "weight",
                "robust_terms": "robust term", "lumped": "lumped-term estimate"}


def group_label(group: str) -> str:
    """How a message names a member of ``group`` ("plant state", "estimate", ...; else the group itself)."""
    return GROUP_LABELS.get(group, group)


@dataclass(frozen=True)
class StateBounds:
    """Every state's divergence bound, name and group, and the config key the bounds come from."""

    values: np.ndarray  # (nx,) bound of each state
    names: tuple[str, ...]
    groups: tuple[str, ...]
    key: str  # "sim.divergence_bounds" (per group) or "sim.divergence_bound" (one for all)

    def key_of(self, group: str) -> str:
        """The config key that sets ``group``'s bound."""
        return self.key if self.key == "sim.divergence_bound" else f"{self.key}.{group}"


def state_bounds(loop, sim_cfg) -> StateBounds:
    """The bound of each state of ``loop`` from ``sim.divergence_bounds`` (or the one ``sim.divergence_bound``).

    ``loop`` declares its states' names and groups (``state_names``, ``state_groups``); a bare ODE that
    declares no groups (a test's or a benchmark's system) has plant states only.
    """
    nx = loop.X.numel()
    names = tuple(getattr(loop, "state_names", None) or (f"X{i}" for i in range(nx)))
    groups = tuple(getattr(loop, "state_groups", None) or (PLANT_GROUP,) * nx)
    if sim_cfg.divergence_bound is not None:
        return StateBounds(np.full(nx, float(sim_cfg.divergence_bound)), names, groups, "sim.divergence_bound")
    table = sim_cfg.divergence_bounds
    missing = sorted({g for g in groups if g not in table})
    if missing:
        raise KeyError(f"sim.divergence_bounds has no bound for the group(s) {missing}")
    return StateBounds(np.array([float(table[g]) for g in groups]), names, groups, "sim.divergence_bounds")


@dataclass(frozen=True)
class Crossing:
    """The state that stopped a run: its group, name, value (non-finite or beyond its bound), bound and time."""

    group: str
    signal: str
    value: float
    bound: float
    t: float
    key: str  # the config key of its bound

    @property
    def plant(self) -> bool:
        """Did a plant state stop the run (else an estimate, filter, weight ... of the controller)?"""
        return self.group == PLANT_GROUP

    def message(self) -> str:
        """E.g. "plant state x2 exceeded 1e4 at t = 4.39 s (x2 = -1.2e4; sim.divergence_bounds.states)"."""
        what = f"{group_label(self.group)} {self.signal}"
        if not np.isfinite(self.value):
            return f"{what} became non-finite ({self.value}) at t = {self.t:.4g} s"
        return (f"{what} exceeded {_short(self.bound)} at t = {self.t:.4g} s "
                f"({self.signal} = {self.value:.4g}; {self.key})")

    def record(self) -> dict[str, object]:
        """The crossing as flat metrics: ``crossing_group``, ``_signal``, ``_value``, ``_bound``, ``_t``."""
        return {"crossing_group": self.group, "crossing_signal": self.signal, "crossing_value": self.value,
                "crossing_bound": self.bound, "crossing_t": self.t}


def _short(bound: float) -> str:
    """A bound as a reader writes it: 2, 500, 1e4, 2.5e7 (not 10000 or 1e+04)."""
    if bound == 0 or 1e-3 <= abs(bound) < 1e3:
        return f"{bound:g}"
    mantissa, exponent = f"{bound:.3e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def beyond(rows: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Per row of ``rows`` (samples x states): is some state non-finite or beyond its bound?"""
    with np.errstate(invalid="ignore"):
        return ~(np.abs(rows) <= bounds).all(axis=1)


def first_divergence(rows: np.ndarray, bounds: np.ndarray) -> tuple[int, int] | None:
    """Where a run diverged: (first bad sample, samples to keep), or None if no sample is bad.

    The first output sample with a state non-finite or beyond its bound ends the run; it is kept when
    it is finite (it shows the excursion).  Every route decides divergence with this one rule.
    """
    rows = np.atleast_2d(rows)
    bad = beyond(rows, bounds)
    if not bad.any():
        return None
    first = int(np.argmax(bad))
    return first, first + 1 if np.isfinite(rows[first]).all() else first


def crossing(row: np.ndarray, t: float, bounds: StateBounds) -> Crossing:
    """The state that makes ``row`` (a sample first_divergence found bad) a divergence.

    A plant state first, if one is non-finite or beyond its bound: the plant leaving its bound is the
    loop's fate whatever its estimates do at the same sample.  Else a non-finite state, else the state
    furthest beyond its bound relative to it.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(row), np.abs(row) / bounds.values, np.inf)
    over = np.flatnonzero(~(ratio <= 1))
    if over.size == 0:
        raise ValueError("no state of this sample is non-finite or beyond its bound")
    plant = [i for i in over if bounds.groups[i] == PLANT_GROUP]
    candidates = plant or list(over)
    k = max(candidates, key=lambda i: ratio[i])
    group = bounds.groups[k]
    return Crossing(group, bounds.names[k], float(row[k]), float(bounds.values[k]), float(t), bounds.key_of(group))


def nearest_bound(row: np.ndarray, bounds: StateBounds) -> str:
    """Which state was nearest its bound in a sample (where a run stopped without crossing one): a hint.

    Why: a right-hand side that turns non-finite (a run leaving the loop's domain) stops a run before
    any state crosses its bound; the state nearest to its bound says where it was heading.
    """
    bad = [name for name, v in zip(bounds.names, row) if not np.isfinite(v)]
    if bad:
        return f"non-finite: {', '.join(bad[:4])}" + (f" and {len(bad) - 4} more" if len(bad) > 4 else "")
    if not len(row):
        return "no state"
    k = int(np.argmax(np.abs(row) / bounds.values))
    return (f"nearest its bound there: {group_label(bounds.groups[k])} {bounds.names[k]} = {row[k]:.4g} "
            f"({abs(row[k]) / bounds.values[k]:.2g} of {_short(bounds.values[k])})")
