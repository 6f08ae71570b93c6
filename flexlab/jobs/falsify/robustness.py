"""The robustness of one spec on runs of a loop: a claim's (P3, P4, P5, capped by a divergence crossing as in
claims.json) or a formula's, evaluated a few runs at a time on (trajectories, signals, samples) arrays."""

from __future__ import annotations

import math
from itertools import islice
from typing import Iterable

import numpy as np

from flexlab.claims.formulas import ClaimSpec, stop_margin
from flexlab.claims.run_claims import claim_specs
from flexlab.config.schema import FlexlabConfig
from flexlab.config.validate import CLAIM_SPECS
from flexlab.registry.rules import ConfigError
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.integrate import output_grid
from flexlab.sim.result import SimResult
from flexlab.specs import Spec, SpecSyntaxError, compile_spec
from flexlab.specs.monitor import CHUNK_VALUES

USER_SPEC = "falsify"  # the name a formula's replay gives it (claim "spec:falsify")


class Robustness:
    """The robustness of one spec on runs of ``loop``: a claim's (capped by a divergence crossing, as in
    claims.json) or a formula's (on the samples the run has, as a ``specs`` entry is judged)."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop, text: str):
        self.samples = output_grid(cfg.sim).size  # a run's samples at most
        names = [*loop.state_names, *(n for n in loop.signal_names if n not in loop.state_names)]
        self.text = text
        self.claim: ClaimSpec | None = None
        if text in CLAIM_SPECS:
            self.claim = claim_specs(cfg, loop.layout, names).get(text)
            if self.claim is None:
                raise ConfigError("falsify.spec", text, "does not apply to this loop (P5 needs an estimator)")
            self.spec: Spec = self.claim.spec
        else:
            try:
                self.spec = compile_spec(text, names, cfg.sim.dt)
            except SpecSyntaxError as err:
                raise ConfigError("falsify.spec", text, str(err)) from None

    @property
    def formula(self) -> str:
        """The formula searched, as compiled (a claim's in full)."""
        return self.spec.text

    def of(self, results: Iterable[SimResult]) -> np.ndarray:
        """One robustness per run, the runs' signals evaluated as (trajectories, signals, samples) arrays of a
        few trajectories each (as many as the monitor evaluates at once in cache); a run is dropped once it
        is measured, so an iterator of runs is measured without holding them all."""
        rho, results = [], iter(results)
        while group := list(islice(results, self._group)):
            rho.append(self._of(group))
        return np.concatenate(rho) if rho else np.zeros(0)

    @property
    def _group(self) -> int:
        return max(1, CHUNK_VALUES // (max(1, len(self.spec.signals)) * self.samples))

    def _of(self, results: list[SimResult]) -> np.ndarray:
        sizes = np.array([r.t.size for r in results])
        rho = np.full(len(results), math.nan)
        ran = np.flatnonzero(sizes > 0)
        if ran.size:
            X = np.empty((ran.size, len(self.spec.signals), sizes.max()))
            for row, i in enumerate(ran):
                X[row, :, :sizes[i]] = self.spec.rows_of(results[i])
            rho[ran] = self.spec.robustness(X, sizes[ran])
        if self.claim is not None:
            caps = np.array([self.claim.scale * stop_margin(r) for r in results])
            rho = np.where(np.isnan(rho), rho, np.minimum(rho, caps))
        return rho
