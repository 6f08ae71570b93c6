"""Budgets: a job whose size alone says it would outrun its time or memory is refused before any work.

A size-driving key (a sample rate, a number of samples, trials or sweep jobs) can ask for more than a
machine will ever finish: ``scenario.rate_hz=1e9`` is two billion Python steps over 2 s, and
``montecarlo.samples=1e9`` fills the memory while the samples are drawn.  Each such key is estimated
here from its size times a *floor*: the least one unit of its work costs (one controller sample, one
simulation, one sweep job), chosen well below what any unit costs on a fast machine, so an estimate
is a lower bound and a refused job would certainly take longer.  Two budgets bound the estimates:

- ``run.time_budget_s``: the time one job (a run, a study, a sweep) may be estimated to take;
- ``sim.memory_budget_mib``: the memory one job may be estimated to hold: a Monte Carlo job's drawn
  samples and its local worker processes (also the output grid's and the noise samples' budget,
  checked by :mod:`flexlab.sim.closed_loop`).

A refusal is a :class:`ConfigError` naming the key, the estimate and the budget, e.g.
``scenario.rate_hz = 1e+09 is invalid: needs at least 2e+04 s for 2e+09 controller samples ... beyond
run.time_budget_s = 3600``; raising the budget on the command line lets the job run.
"""

from __future__ import annotations

from flexlab.registry.rules import ConfigError

# The least one unit of work costs [s]: floors, not measurements (see the module's docstring).
SAMPLE_FLOOR_S = 1e-5  # one controller sample of the sampled scenario (a Python step and a plant segment)
SIMULATION_FLOOR_S = 1e-3  # one simulation of a loop (a Monte Carlo sample, a tuning trial)
SWEEP_JOB_FLOOR_S = 0.05  # one job of a sweep (composing its config and writing its folder)
# The least memory one drawn Monte Carlo sample holds before it is simulated [bytes].
SAMPLE_BYTES = 200
# The least memory one worker process of a local Monte Carlo job holds (Python, NumPy, CasADi, its loop) [bytes].
WORKER_BYTES = 50 * 2**20


def check_time(budget_s: float, key: str, value, units: float, what: str, floor_s: float) -> None:
    """Refuse ``key = value`` when ``units`` of work at ``floor_s`` each exceed ``run.time_budget_s``."""
    seconds = units * floor_s
    if seconds > budget_s:
        raise ConfigError(key, value, f"needs at least {seconds:.3g} s for {units:.3g} {what} (at least "
                          f"{floor_s:g} s each), beyond run.time_budget_s = {budget_s:g} (raise it to run anyway)")


def check_memory(budget_mib: float, key: str, value, units: float, what: str, unit_bytes: float) -> None:
    """Refuse ``key = value`` when ``units`` of ``unit_bytes`` each exceed ``sim.memory_budget_mib``."""
    mib = units * unit_bytes / 2**20
    if mib > budget_mib:
        raise ConfigError(key, value, f"needs at least {mib:.3g} MiB for {units:.3g} {what}, beyond "
                          f"sim.memory_budget_mib = {budget_mib:g} (raise it to run anyway)")
