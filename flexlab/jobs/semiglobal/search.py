"""The semiglobal claim as it is stated: for a box of starts, gains exist that keep the loop within its claim.

For each radius r, an outer search (Optuna's TPE, ``semiglobal.outer_trials`` gain settings over the declared
ranges) maximises v(gains): the least robustness of the spec that an inner falsification search
(:func:`flexlab.jobs.falsify.search.search`, ``semiglobal.method`` with ``semiglobal.budget`` simulations,
stopping at its first falsifying round) finds over the r-box with those gains.  v > 0 for some setting:
"gains found that no search of N simulations falsified" (evidence, not proof: v is an upper estimate of
the true minimum); otherwise every setting tried was falsified.  Gains are runtime parameters of the loop,
so one batch engine serves every trial.  Plain values in, a :class:`Result` out: no Hydra, no files.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from flexlab.config.schema import FalsifyConfig, FlexlabConfig, SearchRange
from flexlab.jobs.falsify.engine import Engine
from flexlab.jobs.falsify.robustness import Robustness
from flexlab.jobs.falsify.search import least_robust, search
from flexlab.jobs.falsify.space import Box
from flexlab.jobs.tune.search import gain_column, option_gains, search_space
from flexlab.registry.rules import ConfigError
from flexlab.sim import build_closed_loop


@dataclass
class Trial:
    """One gain setting and what its inner search found: least robustness, where, after how many simulations."""

    gains: dict[str, float]
    value: float  # the least robustness the inner search found (NaN: no run had one)
    simulations: int
    falsified: bool
    point: list[str]  # the least-robust start as overrides


@dataclass
class Radius:
    """The outer search of one radius: every trial, in order."""

    radius: float
    trials: list[Trial] = field(default_factory=list)

    @property
    def best(self) -> Trial:
        """The setting with the greatest least robustness (a NaN one last)."""
        return max(self.trials, key=lambda t: -math.inf if math.isnan(t.value) else t.value)

    @property
    def found(self) -> bool:
        """Gains that no inner search falsified?"""
        return self.best.value > 0


@dataclass
class Result:
    """Every radius's outer search, the spec, the gains' ranges, and the simulations it took."""

    spec: str
    formula: str
    gains: dict[str, SearchRange]
    radii: list[Radius]
    simulations: int
    wall_s: float

    @property
    def largest_found(self) -> float | None:
        """The largest radius with gains found (None: none)."""
        found = [r.radius for r in self.radii if r.found]
        return max(found) if found else None

    def summary(self) -> str:
        """The job's console line: each radius's verdict, simulations and time."""
        per = ", ".join(f"r = {r.radius:g}: {'gains found' if r.found else 'falsified'}" for r in self.radii)
        return f"{per}; {self.simulations} simulations in {self.wall_s:.1f} s"


def gain_space(cfg: FlexlabConfig, loop) -> dict[str, SearchRange]:
    """``semiglobal.gains``, or the controller option's ``search``; each a runtime parameter of the loop."""
    space = dict(cfg.semiglobal.gains) or search_space(cfg)
    for name in space:
        if gain_column(name) not in loop.param_slices:
            raise ConfigError(f"semiglobal.gains.{name}", name,
                              "must be a controller number this loop reads (a runtime parameter)")
    return space


def run(cfg: FlexlabConfig, progress=None) -> Result:
    """Every radius's outer search (``progress(radius, trial)`` after each trial)."""
    import optuna  # slow to import: only a semiglobal job pays for it

    sg = cfg.semiglobal
    start = time.perf_counter()
    loop = build_closed_loop(cfg)
    space = gain_space(cfg, loop)
    robustness = Robustness(cfg, loop, sg.spec)
    box_settings = FalsifyConfig(radii=list(sg.radii), box=sg.box)
    boxes = {r: Box(cfg, loop, r, box_settings) for r in sg.radii}
    engine = Engine(cfg, loop, [sg.spec], threads=sg.threads)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    own = option_gains(cfg, space) if sg.start_from_option else None
    radii, simulations = [], 0
    for k, radius in enumerate(sg.radii):
        sampler = optuna.samplers.TPESampler(seed=int(np.random.default_rng([sg.seed, k]).integers(2**31)),
                                             n_startup_trials=min(5, sg.outer_trials))
        study = optuna.create_study(sampler=sampler, direction="maximize")
        if own is not None:
            study.enqueue_trial(own)
        done = Radius(radius)
        for n in range(sg.outer_trials):
            trial = study.ask()
            gains = {name: trial.suggest_float(name, r.low, r.high, log=r.log) for name, r in space.items()}
            p = loop.with_params({gain_column(g): v for g, v in gains.items()})
            points, rho = search(engine, sg.spec, boxes[radius], sg.method, [sg.seed, k, n], sg.budget, sg.batch,
                                 stop_first=True, p=p)
            best = least_robust(rho)
            least = float(rho[best]) if rho[best] < math.inf else math.nan  # NaN: no run had a robustness
            simulations += len(rho)
            done.trials.append(Trial(gains, least, len(rho), bool((rho < 0).any()),
                                     boxes[radius].overrides(points[best])))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if math.isnan(least):
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                else:
                    study.tell(trial, max(least, -1e12))
            if progress is not None:
                progress(done, done.trials[-1])
        radii.append(done)
    return Result(sg.spec, robustness.formula, space, radii, simulations, time.perf_counter() - start)
