"""The seeded samples of a Monte Carlo job: true plant parameters and initial states.

Sample i draws from ``numpy.random.default_rng([seed, i])`` alone, so every
sample is reproducible on its own, whatever the number of workers or the
order they finish in.  With radii, ``samples`` are drawn per radius r,
uniformly in the box |x(0) - plant.x0|_inf <= r (and the same for x̂(0) when
``box = plant_and_observer``); parameter ranges are uniform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlab.config.schema import FlexlabConfig


@dataclass(frozen=True)
class Sample:
    """One simulation of the job: its number, the radius of the box it was drawn from, its true parameters and start."""
    index: int
    radius: float | None  # None: no box, the configured start
    params: dict[str, float]  # sampled true plant parameters (the others as configured)
    x0: tuple[float, ...]  # plant start x(0)
    xhat0: tuple[float, ...]  # observer start x̂(0) (empty without an observer in the loop)


def draw_samples(cfg: FlexlabConfig, x_centre: np.ndarray, xhat_centre: np.ndarray) -> list[Sample]:
    """Every sample of the job, in index order; the boxes are around the given starts."""
    mc = cfg.montecarlo
    radii: list[float | None] = list(mc.radii) or [None]
    x_c, xhat_c = np.asarray(x_centre, float), np.asarray(xhat_centre, float)
    out = []
    for r_index, radius in enumerate(radii):
        for k in range(mc.samples):
            index = r_index * mc.samples + k
            rng = np.random.default_rng([mc.seed, index])
            params = {name: float(rng.uniform(low, high)) for name, (low, high) in sorted(mc.params.items())}
            x0, xhat0 = x_c.copy(), xhat_c.copy()
            if radius is not None:
                x0 = x_c + rng.uniform(-radius, radius, size=x_c.size)
                if mc.box == "plant_and_observer":
                    xhat0 = xhat_c + rng.uniform(-radius, radius, size=xhat_c.size)
            out.append(Sample(index, radius, params, tuple(x0), tuple(xhat0)))
    return out
