"""Integrate a closed loop on its output grid: the integrator a name chooses, and the one-run front end.

Every integrator implements :mod:`flexlab.sim.integrator`'s interface and registers itself in
:data:`flexlab.registry.INTEGRATORS` from its own module; :class:`Simulator` and
:class:`flexlab.sim.batch.Batch` look it up by name and call only that interface.  The built-in ones:

- ``cvodes``, ``idas``: CasADi's SUNDIALS integrators (:mod:`flexlab.sim.sundials`), the reference;
  they work without a C compiler.
- ``dopri5`` (:mod:`flexlab.sim.dopri5`), ``adams``, ``bdf`` (CVODE's multistep methods,
  :mod:`flexlab.sim.multistep`) and ``rk4`` (fixed step, :mod:`flexlab.sim.rk4`): flexlab's own C
  drivers (:mod:`flexlab.sim.native`), one C call per run that also writes every logged signal;
  they need a C compiler.

A loop that is a digital implementation (``scenario=sampled``) is simulated by
:class:`flexlab.sim.sampled.Sampled` around the chosen method, which then integrates the plant between
samples (``scenario.segment_integrator``, dopri5 by default): :func:`method` decides that from the
loop, so Simulator and Batch never look at names.
"""

from __future__ import annotations

import time

import numpy as np

from flexlab.config.schema import SimConfig
from flexlab.registry import INTEGRATORS
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.compile import Compiled
from flexlab.sim.integrator import Integrator, LoopSolver, sim_result
from flexlab.sim.result import SimResult
from flexlab.sim.sampled import Sampled


def integrator(name: str) -> Integrator:
    """The registered integrator ``name`` with its default options."""
    return INTEGRATORS.lookup(name, "sim.integrator")()


def method(loop: ClosedLoop, engine: str | Integrator) -> Integrator:
    """The method that simulates ``loop``: ``engine`` itself, or, when the loop is a digital implementation, the
    sampled-data driver around the method that integrates its plant between samples
    (``scenario.segment_integrator``, or ``engine`` when that is null)."""
    inner = integrator(engine) if isinstance(engine, str) else engine
    if loop.sampling is None:
        return inner
    segments = loop.sampling.segment_integrator
    return Sampled(inner if segments is None else integrator(segments), loop.sampling)


def output_grid(cfg: SimConfig) -> np.ndarray:
    """0, dt, 2 dt, ..., T (T included when it is a whole number of steps)."""
    n = int(round(cfg.T / cfg.dt))
    return np.arange(n + 1) * cfg.dt


class Simulator:
    """A closed loop bound to the integrator ``sim.integrator``; ``run`` may be called many times."""

    def __init__(self, loop: ClosedLoop, cfg: SimConfig):
        start = time.perf_counter()
        self.loop, self.cfg = loop, cfg
        self.grid = output_grid(cfg)
        self.solver: LoopSolver = method(loop, cfg.integrator).build(loop, cfg, self.grid)
        self.build_time_s = time.perf_counter() - start

    @property
    def backend(self) -> str:
        """``compiled`` (generated C) or ``casadi`` (CasADi's evaluator)."""
        return self.solver.compiled.backend

    @property
    def compiled(self) -> Compiled:
        """How the solver's code came to be: backend, library, cache hit, build time."""
        return self.solver.compiled

    def run(self, p: np.ndarray | None = None, x0: np.ndarray | None = None) -> SimResult:
        """Simulate from x0 (default: the config's start) with the loop's runtime parameters p (default: its p0)."""
        p = self.loop.p0 if p is None else np.asarray(p, float)
        state = self.loop.x0 if x0 is None else np.asarray(x0, float)
        return sim_result(self.solver.run(p, state), self.loop, self.grid, self.cfg)


def simulate(loop: ClosedLoop, cfg: SimConfig, p: np.ndarray | None = None) -> SimResult:
    """Build the integrator and run once: the one-call entry point."""
    return Simulator(loop, cfg).run(p)
