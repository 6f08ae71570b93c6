"""The ``sampled`` scenario: a digital implementation of the observer and the controller (docs/model.md §9).

They run at ``rate_hz`` on the sampled, quantised output and u is held between
samples (zero-order hold); the plant stays continuous.  The simulation of it is
:mod:`flexlab.sim.sampled`; this module declares the scenario, its settings and
what they must satisfy before any simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from flexlab.model.reference import highest_frequency
from flexlab.model.scenario import Scenario
from flexlab.registry import INTEGRATORS, register_scenario
from flexlab.registry.budget import SAMPLE_FLOOR_S, check_time
from flexlab.registry.rules import ConfigError, Rule, positive


@dataclass
class SampledScenario:
    """A digital implementation: observer and controller run at ``rate_hz`` on the sampled, quantised
    output, u is held between samples (zero-order hold); the plant stays continuous.

    The estimator and controller states advance by forward Euler at the sample rate (docs/model.md §9).
    ``counts_per_rev``: encoder counts per revolution (the output is rounded to 2π/counts; null: exact);
    ``delay``: u computed from sample k is applied from sample k+1 on (one-sample computation delay).
    Structure, not runtime parameters: they decide the simulation's grid and its rounding.
    """

    name: str = "sampled"
    rate_hz: float = 1000.0
    counts_per_rev: Optional[int] = 4096
    delay: bool = False
    # The method that integrates the plant between samples (null: sim.integrator).  A one-step method keeps
    # its order from the first step; a multistep one restarts at order 1 at every sample, and its error then
    # accumulates over rate_hz * T restarts.
    segment_integrator: Optional[str] = "dopri5"


@register_scenario
class DigitalImplementation(Scenario):
    """Sampling, quantisation, hold and delay between the continuous plant and the estimator and controller."""

    name = "sampled"
    schema = SampledScenario
    rules = [positive("rate_hz"),
             Rule("segment_integrator", lambda v, _: v is None or v in INTEGRATORS.selectable(),
                  lambda: f"must be one of {INTEGRATORS.selectable()} or null (sim.integrator)"),
             Rule("counts_per_rev", lambda v, _: v is None or v >= 2,
                  "must be an integer >= 2 (encoder counts per revolution), or null (no quantisation)")]

    def check(self, cfg) -> None:
        """The sample rate is above twice the reference's highest frequency (Nyquist), every output sample
        is a sample instant or lies on a whole number of output steps per sample, and its samples (one Python
        step each) fit in ``run.time_budget_s``."""
        rate = self.cfg.rate_hz
        check_time(cfg.run.time_budget_s, "scenario.rate_hz", rate, rate * cfg.sim.T,
                   f"controller samples over sim.T = {cfg.sim.T:g} s", SAMPLE_FLOOR_S)
        omega, source = highest_frequency(cfg.reference)
        f_hz = omega / (2 * math.pi)
        if not rate > 2 * f_hz:
            raise ConfigError("scenario.rate_hz", rate,
                              f"must be > 2 × the reference's highest frequency {f_hz:.4g} Hz ({source} rad/s): "
                              f"a digital controller sampling below {2 * f_hz:.4g} Hz (Nyquist) cannot see the "
                              "reference it tracks")
        per_output = rate * cfg.sim.dt
        if not (_whole(per_output) or _whole(1 / per_output)):
            raise ConfigError("scenario.rate_hz", rate,
                              f"must make rate_hz · sim.dt (= {per_output:.6g}) or its inverse a whole number, so "
                              f"that the output grid (sim.dt = {cfg.sim.dt:g} s) falls on sample instants or on "
                              "whole output steps between them")


def _whole(value: float) -> bool:
    return value >= 1 - 1e-9 and abs(value - round(value)) <= 1e-9 * max(1.0, value)
