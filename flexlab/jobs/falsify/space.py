"""The search box of a falsification job: its dimensions, and a point of it as loop inputs and as overrides.

A point is a vector of values, one per :class:`Dimension`: initial plant states (and observer states with
``falsify.box = plant_and_observer``) in the box of radius r around the configured start, true-parameter
scales of the ``mismatch`` scenario, the ``disturbance`` scenario's and the reference's runtime parameters,
and the ``noise`` scenario's seed (an integer: each seed is a loop of its own, :meth:`Box.seeds`).
:meth:`Box.inputs` gives the rows of runtime parameters and start states the batch engine runs;
:meth:`Box.overrides` the config overrides under which a single run simulates the same loop from the same
start (the replay of a counterexample).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.montecarlo.runner import starts
from flexlab.registry.rules import ConfigError
from flexlab.sim import build_closed_loop
from flexlab.sim.closed_loop import ClosedLoop


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the box: its name in the tables, its range, and the loop parameter it sets
    (``column``; None for an initial state)."""

    name: str
    low: float
    high: float
    column: str | None = None
    integer: bool = False  # the noise seed: the integers low .. high, each an equal share of [0, 1)


SEED = "noise.seed"  # the dimension of the noise seed


def with_seed(cfg: FlexlabConfig, seed: int) -> FlexlabConfig:
    """``cfg`` with the measurement noise drawn from ``seed`` (a loop of its own: the noise is in its structure)."""
    noise = dataclasses.replace(cfg.scenario.noise, seed=int(seed))
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, noise=noise))


def number(x: float) -> str:
    """A float as an override writes it: the shortest text that reads back to the same float."""
    return repr(float(x))


class Box:
    """The search box of one radius (None: the configured start) over ``loop``, from ``cfg.falsify``."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop, radius: float | None, f=None):
        f = cfg.falsify if f is None else f  # the section declaring the box (a semiglobal job lends its own)
        self.cfg, self.loop, self.radius, self._loops = cfg, loop, radius, {}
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
        if f.noise_seed:
            dims.append(Dimension(SEED, float(f.noise_seed[0]), float(f.noise_seed[1]), integer=True))
        self.dims = dims

    @property
    def names(self) -> list[str]:
        """The dimensions' names, in the order of a point's values."""
        return [d.name for d in self.dims]

    def values(self, U: np.ndarray) -> np.ndarray:
        """Points of the unit cube (rows) -> points of the box.  An integer dimension of n values cuts [0, 1]
        into n equal parts, the k-th the k-th integer (1.0 the last): every sampler, continuous as it is,
        proposes each seed with the same chance, and a CMA-ES or TPE step moves between neighbouring seeds."""
        low = np.array([d.low for d in self.dims])
        high = np.array([d.high for d in self.dims])
        U = np.asarray(U, float)
        V = low + U * (high - low)
        for k, d in enumerate(self.dims):
            if d.integer:
                V[..., k] = np.minimum(d.low + np.floor(U[..., k] * (d.high - d.low + 1)), d.high)
        return V

    def unit(self, V: np.ndarray) -> np.ndarray:
        """Points of the box -> the unit cube, the inverse of :meth:`values` (an integer dimension's value to
        the middle of its part of [0, 1])."""
        low = np.array([d.low for d in self.dims])
        high = np.array([d.high for d in self.dims])
        V = np.asarray(V, float)
        U = (V - low) / (high - low)
        for k, d in enumerate(self.dims):
            if d.integer:
                U[..., k] = (V[..., k] - d.low + 0.5) / (d.high - d.low + 1)
        return U

    def seeds(self, V: np.ndarray) -> np.ndarray | None:
        """The noise seed of each point (None: the box does not search it)."""
        names = self.names
        return None if SEED not in names else np.atleast_2d(V)[:, names.index(SEED)].astype(int)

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
        seeds = self.seeds(V)
        X0 = np.empty((len(V), loop.X.numel()))
        for seed in [None] if seeds is None else np.unique(seeds):  # a start may read y_meas(0): its seed's
            rows = slice(None) if seed is None else np.flatnonzero(seeds == seed)
            start = loop.start if seed is None else self._seeded(int(seed)).start
            n = len(V) if seed is None else len(rows)
            X0[rows] = np.asarray(start.map(n)(x0[rows].T, xhat0[rows].T, P[rows].T)).reshape(-1, n).T
        return P, np.ascontiguousarray(X0)

    def _seeded(self, seed: int) -> ClosedLoop:
        """The loop with its measurement noise drawn from ``seed`` (built once)."""
        if seed not in self._loops:
            self._loops[seed] = build_closed_loop(with_seed(self.cfg, seed))
        return self._loops[seed]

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
            if d.integer:
                out.append(f"scenario.noise.seed={int(v[k])}")
            elif d.name.startswith("scale."):
                out.append(f"++scenario.{d.name}={number(v[k])}")
            elif d.column is not None:
                out.append(f"{d.column}={number(v[k])}")
        return out
