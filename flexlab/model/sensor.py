"""The measured output y_meas = y + n(t), with seeded, deterministic noise.

n(t) is drawn once: Gaussian samples of standard deviation ``std`` on the grid
0, sample_s, 2 sample_s, ... (from ``seed``; output j > 0 of a multi-output
plant from the stream ``[seed, j]``), linearly interpolated by a CasADi
interpolant.  It is a fixed function of t, so the closed loop stays an ODE the
integrator can step through, and two runs with one seed see the same noise.
The samples are part of the loop's structure (not runtime parameters).
The ``noise`` scenario (:class:`Noise`) adds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from flexlab.model.scenario import Scenario
from flexlab.registry import register_scenario
from flexlab.registry.rules import Rule, nonnegative, positive, within


@dataclass
class MeasurementNoiseConfig:
    """Seeded noise on y = q1: Gaussian samples every ``sample_s``, linearly interpolated.

    A fixed function of t (drawn once from ``seed``), so the closed loop stays
    a deterministic ODE; ``std: 0`` turns it off.
    """

    std: float = 0.0  # [rad]
    seed: int = 0
    sample_s: float = 0.01  # [s]


RULES = [nonnegative("std"), positive("sample_s"), Rule("seed", lambda v, _: v >= 0, "must be >= 0")]


@dataclass
class NoiseScenario:
    """Seeded measurement noise on every output (``noise``: see MeasurementNoiseConfig)."""

    name: str = "noise"
    noise: MeasurementNoiseConfig = field(default_factory=MeasurementNoiseConfig)


@register_scenario
class Noise(Scenario):
    """The observer and the controllers see y + n(t); the metrics use the true y."""

    name = "noise"
    schema = NoiseScenario
    rules = within("noise", RULES)


def noise_samples(cfg: MeasurementNoiseConfig, horizon: float, output: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(grid, samples) covering [0, horizon] and one sample beyond it."""
    n = int(np.ceil(horizon / cfg.sample_s)) + 2
    grid = np.arange(n) * cfg.sample_s
    rng = np.random.default_rng(cfg.seed if output == 0 else [cfg.seed, output])
    return grid, rng.normal(0.0, cfg.std, n)


def noise(t: ca.SX, cfg: MeasurementNoiseConfig, horizon: float, outputs: int = 1) -> ca.SX:
    """n(t), one entry per output (identically 0 when ``std`` is 0)."""
    if cfg.std == 0:
        return ca.SX.zeros(outputs)
    parts = []
    for j in range(outputs):
        grid, samples = noise_samples(cfg, horizon, j)
        parts.append(ca.interpolant(f"measurement_noise_{j}", "linear", [grid], samples)(t))
    return ca.vertcat(*parts)
