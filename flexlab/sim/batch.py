"""Many simulations of one closed loop: sampled parameters (and start states) in, results out.

:meth:`Batch.results` is an iterator of SimResults in sample order, so a Monte Carlo run streams
instead of holding every trajectory (:func:`flexlab.metrics.batch_metrics` measures them as they come:
the simulation layer does not import the metrics, data flows one way).  The engine is any registered integrator
(:data:`flexlab.sim.integrate.INTEGRATORS`, by name, or an :class:`~flexlab.sim.integrator.Integrator`
with its options such as ``RK4(substeps=4)``), and each sample gets the full SimResult
``Simulator.run`` would give with that integrator.  How the samples share the machine is the
integrator's own batch entry point: ``cvodes``/``idas`` map the whole-horizon integrator over blocks of
samples on ``workers`` threads inside CasADi; the compiled drivers (``dopri5``, ``adams``, ``bdf``,
``rk4``) run one C call per sample on ``workers`` threads (the call releases the GIL), ``block``
samples in flight.

Divergence is decided as in ``Simulator``: the first output sample with a state non-finite or beyond
its group's bound (``sim.divergence_bounds``) stops the run there.
"""

from __future__ import annotations

import time
from typing import Iterator

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.compile import Compiled
from flexlab.sim.integrate import INTEGRATORS, method, output_grid
from flexlab.sim.integrator import Integrator, LoopSolver, sim_result
from flexlab.sim.result import SimResult


class Batch:
    """A closed loop prepared for many runs; ``results(P, X0)`` streams one SimResult per sample.

    ``block``: samples per mapped call or in flight (the memory held at once: ``block`` trajectories).
    """

    def __init__(self, loop: ClosedLoop, cfg: FlexlabConfig, engine: str | Integrator = "cvodes",
                 workers: int = 2, block: int = 64):
        if isinstance(engine, str) and engine not in INTEGRATORS:
            raise ValueError(f"engine = {engine!r} is invalid: must be one of {list(INTEGRATORS)} or an Integrator")
        if workers < 1 or block < 1:
            raise ValueError(f"workers and block must be >= 1 (got {workers}, {block})")
        start = time.perf_counter()
        integrator = method(loop, INTEGRATORS[engine]() if isinstance(engine, str) else engine)
        self.loop, self.cfg, self.engine = loop, cfg, integrator.NAME
        self.workers, self.block = workers, block
        self.grid = output_grid(cfg.sim)
        self.solver: LoopSolver = integrator.build(loop, cfg.sim, self.grid)
        self.build_time_s = time.perf_counter() - start

    @property
    def compiled(self) -> Compiled:
        """How the solver's code came to be: backend, library, cache hit."""
        return self.solver.compiled

    def results(self, P: np.ndarray, X0: np.ndarray | None = None) -> Iterator[SimResult]:
        """One SimResult per row of P (the loop's runtime parameters) and X0 (start states, default the
        config's), in order."""
        P = np.atleast_2d(np.asarray(P, float))
        n_p = self.loop.p.numel()
        if P.shape[1] != n_p:
            raise ValueError(f"P must have {n_p} columns, the loop's runtime parameters "
                             f"[{', '.join(self.loop.param_names)}], got shape {P.shape}")
        X0 = np.tile(self.loop.x0, (len(P), 1)) if X0 is None else np.atleast_2d(np.asarray(X0, float))
        if X0.shape != (len(P), self.loop.X.numel()):
            raise ValueError(f"X0 must have shape ({len(P)}, {self.loop.X.numel()}), got {X0.shape}")
        for trajectory in self.solver.batch(P, X0, self.workers, self.block):
            yield sim_result(trajectory, self.loop, self.grid, self.cfg.sim)
