"""Every claim a run can judge, in order: P1, P2a–c, P3, P4, P5 — about the system actually in the loop —
and the user's specifications.

The estimator the controller uses decides P1, P2 and P5: the Luenberger
observer gets the full observer analysis; an ESO gets P1 on its own error
matrix and P5 on its own estimates, P2a–c ``not applicable``; a
state-feedback controller has no estimator, so P1, P2a–c and P5 are ``not
applicable``.  ``judge_design`` (from :mod:`flexlab.claims.observer`) needs
only the config, for ``run.mode: certify``.
"""

from __future__ import annotations

from flexlab.claims.claim import Claim
from flexlab.claims.observer import (
    ESO_P2, analyse_observer, judge_decay, judge_design, judge_eso_hurwitz, observer_not_applicable)
from flexlab.claims.run_claims import judge_boundedness, judge_estimation, judge_tracking
from flexlab.claims.user_specs import compile_user_specs, judge_user_specs
from flexlab.config.schema import FlexlabConfig
from flexlab.control.base import ESO, LUENBERGER
from flexlab.sim.closed_loop import ClosedLoop
from flexlab.sim.result import SimResult


def estimator_claims(cfg: FlexlabConfig, loop: ClosedLoop, result: SimResult) -> list[Claim]:
    """P1, P2a, P2b, P2c for the estimator in the loop."""
    layout = loop.layout
    if layout.estimator == LUENBERGER:
        analysis = analyse_observer(cfg)
        true = loop.system.plant.true_values()
        return [*judge_design(cfg, analysis), judge_decay(cfg, analysis, result, layout, true)]
    if layout.estimator == ESO:
        return [judge_eso_hurwitz(loop.evaluate(loop.error_matrix)), *observer_not_applicable(ESO_P2, include_p1=False)]
    return observer_not_applicable(f"controller '{layout.controller}' declares no state estimator (it reads the "
                                   "plant's state or output directly): there is no estimator in the loop to judge")


def judge_run(cfg: FlexlabConfig, loop: ClosedLoop, result: SimResult, metrics: dict) -> list[Claim]:
    """P1–P5 for one run, then the user's specifications (config ``specs``) as claims ``spec:<name>``."""
    layout = loop.layout
    return [*estimator_claims(cfg, loop, result), judge_boundedness(cfg, result, layout),
            judge_tracking(cfg, result, metrics, layout), judge_estimation(cfg, result, metrics, layout),
            *judge_user_specs(compile_user_specs(cfg, loop.signal_names), result)]


__all__ = ["judge_design", "judge_run"]
