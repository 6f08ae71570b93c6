"""The search box of a falsification job: its dimensions, and a point of it as loop inputs and as overrides.

A point is a vector of values, one per :class:`Dimension`: initial plant states (and observer states with
``falsify.box = plant_and_observer``) in the box of radius r around the configured start, true-parameter
scales of the ``mismatch`` scenario, the ``disturbance`` scenario's and the reference's runtime parameters.
:meth:`Box.inputs` gives the rows of runtime parameters and start states the batch engine runs;
:meth:`Box.overrides` the config overrides under which a single run simulates the same loop from the same
start (the replay of a counterexample).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.montecarlo.runner import starts
from flexlab.registry.rules import ConfigError
from flexlab.sim.closed_loop import ClosedLoop


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the box: its name in the tables, its range, and the loop parameter it sets
    (``column``; None for an initial state)."""

    name: str
    low: float
    high: float
    column: str | None = None


def number(x: float) -> str:
    """A float as an override writes it: the shortest text that reads back to the same float."""
    return repr(float(x))


class Box:
    """The search box of one radius (None: the configured start) over ``loop``, from ``cfg.falsify``."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop, radius: float | None, f=None):
        f = cfg.falsify if f is None else f  # the section declaring the box (a semiglobal job lends its own)
        self.loop, self.radius = loop, radius
        self.x_centre, self.xhat_centre = (np.asarray(v, float) for v in starts(cfg))
        self.observer_box = radius is not None and f.box == "plant_and_observer" and self.xhat_centre.size > 0
        dims: list[Dimension] = []
        if radius is not None:
            dims += [Dimension(f"x0[{i + 1}]", c - radius, c + radius) for i, c in enumerate(self.x_centre)]
            if self.observer_box:
                dims += [Dimension(f"xhat0[{i + 1}]", c - radius, c + radius) for i, c in enumerate(self.xhat_centre)]
        for key, prefix in (("scale", "plant"), ("disturbance", "scenario.disturbance"), ("reference", "reference")):
            for name, (low, high) in sorted(getattr(f, key).items()):
                column = f"{prefix}.{name}"
                params = loop.param_slices  # a vector parameter (an arm's k) is one key: every entry scaled alike
                if column not in params or (key == "scale" and f"plant.nominal.{name}" not in params):
                    known = sorted(n.removeprefix(prefix + ".") for n in params
                                   if n.startswith(prefix + ".") and "nominal" not in n)
                    raise ConfigError(f"falsify.{key}.{name}", [low, high],
                                      f"must name a runtime parameter of the loop's {prefix}: one of {known}")
                dims.append(Dimension(f"{key}.{name}", float(low), float(high), column))
        self.dims = dims

    @property
    def names(self) -> list[str]:
        """The dimensions' names, in the order of a point's values."""
        return [d.name for d in self.dims]

    def values(self, U: np.ndarray) -> np.ndarray:
        """Points of the unit cube (rows) -> points of the box."""
        low = np.array([d.low for d in self.dims])
        high = np.array([d.high for d in self.dims])
        return low + np.asarray(U, float) * (high - low)

    def _starts(self, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, nx = len(V), self.x_centre.size
        x0 = np.tile(self.x_centre, (n, 1))
        xhat0 = np.tile(self.xhat_centre, (n, 1))
        if self.radius is not None:
            x0 = V[:, :nx].copy()
            if self.observer_box:
                xhat0 = V[:, nx:nx + self.xhat_centre.size].copy()
        return x0, xhat0

    def inputs(self, V: np.ndarray, p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The rows of runtime parameters P and start states X0 the batch engine runs for the points ``V``
        (the other parameters those of ``p``, default the configured ones)."""
        loop = self.loop
        V = np.atleast_2d(np.asarray(V, float))
        P = np.tile(loop.p0 if p is None else p, (len(V), 1))
        for k, d in enumerate(self.dims):
            if d.column is None:
                continue
            if d.name.startswith("scale."):  # true = nominal x scale, as the mismatch scenario sets it
                P[:, loop.param(d.column)] = P[:, loop.param(d.column.replace("plant.", "plant.nominal.", 1))] \
                    * V[:, k][:, None]
            else:
                P[:, loop.param(d.column)] = V[:, k][:, None]
        x0, xhat0 = self._starts(V)
        X0 = np.asarray(loop.start.map(len(V))(x0.T, xhat0.T, P.T)).reshape(-1, len(V)).T
        return P, np.ascontiguousarray(X0)

    def overrides(self, v: np.ndarray) -> list[str]:
        """The overrides under which a single run is the point ``v``'s simulation."""
        v = np.asarray(v, float)
        out = []
        x0, xhat0 = self._starts(v[None])
        if self.radius is not None:
            out.append(f"plant.x0=[{','.join(number(x) for x in x0[0])}]")
            if self.observer_box:
                out.append(f"observer.xhat0=[{','.join(number(x) for x in xhat0[0])}]")
        for k, d in enumerate(self.dims):
            if d.name.startswith("scale."):
                out.append(f"++scenario.{d.name}={number(v[k])}")
            elif d.column is not None:
                out.append(f"{d.column}={number(v[k])}")
        return out
