"""A comparison job: several controllers on one plant and reference, same metrics (P6–P8).

Each variant is a complete, validated config (the caller composes them; no
Hydra here).  The job runs every variant with :func:`flexlab.jobs.run.simulate.execute`,
measures the size of each controller's step laws, runs the robustness grid
(a true plant parameter = nominal * (1 + m), the design model unchanged: one
built loop per controller, re-run with other runtime parameters), judges P6–P8
and :mod:`flexlab.jobs.compare.report` writes one comparison folder (``runfiles.ComparisonFolder``).  Which
variant is the DSC and which the backstepping design (P6) and what estimator
each uses is what their controllers declare.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from flexlab.analysis.complexity import StepSize, law_sizes
from flexlab.claims import floor as accuracy
from flexlab.claims.claim import Claim
from flexlab.claims.comparison import p6_complexity, p7_superiority, p8_robustness
from flexlab.claims.crosscheck import crosscheck_sim, recheck
from flexlab.config.schema import ComparisonConfig, FlexlabConfig
from flexlab.config.validate import ConfigError
from flexlab.jobs.phases import phase
from flexlab.jobs.run import simulate
from flexlab.metrics import compute_metrics
from flexlab.sim.integrate import Simulator
from flexlab.system import resolve


@dataclass
class Comparison:
    """Everything a comparison measured and judged."""

    settings: ComparisonConfig
    outcomes: dict[str, simulate.RunOutcome]
    sizes: dict[str, list[StepSize]]
    robustness: list[dict]
    claims: list[Claim]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def claimed(self) -> str:
        """The variant the claims speak about (the first one)."""
        return next(iter(self.outcomes))

    def floors(self) -> dict[str, dict[str, float]]:
        """Each variant's accuracy floor per tracking metric (:mod:`flexlab.claims.floor`)."""
        return {label: outcome_floors(o) for label, o in self.outcomes.items()}

    def variant_metrics(self) -> dict[str, dict]:
        """Each variant's run metrics plus the errors of the estimator its controller uses."""
        return {label: {**o.metrics, **estimator_errors(o)} for label, o in self.outcomes.items()}


def outcome_floors(outcome: simulate.RunOutcome) -> dict[str, float]:
    """A run's accuracy floors: from its cross-check when it ran one, else from its tolerances."""
    return accuracy.floors(outcome.cfg.sim, outcome.crosscheck)


def check_variants(configs: dict[str, FlexlabConfig]) -> None:
    """Refuse, before any simulation, a variant whose parts do not fit together (e.g. the reference's order)."""
    for label, cfg in configs.items():
        try:
            resolve(cfg)
        except ConfigError as err:
            raise ConfigError(f"comparison variant '{label}': {err.key}", err.value, err.allowed) from None


def estimator_errors(outcome: simulate.RunOutcome) -> dict[str, float | None]:
    """Final-window max error of the first two quantities the loop's estimator estimates (position,
    velocity: the Luenberger x̂1, x̂2 or the ESO's ẑ1, ẑ2); None for state feedback."""
    pairs = outcome.loop.layout.estimates
    return {f"est_e{i + 1}_final": outcome.metrics[f"max_abs_{pairs[i].error}_final"] if len(pairs) > i else None
            for i in range(2)}


def robustness_grid(label: str, outcome: simulate.RunOutcome, settings: ComparisonConfig) -> list[dict]:
    """Final-window tracking with the true parameter = nominal * (1 + m), one parameter at a time.

    The nominal run (m = 0) is included once per parameter, so every curve
    passes through the matched model.
    """
    cfg, loop = outcome.cfg, outcome.loop
    simulator = Simulator(loop, cfg.sim)
    plant = loop.system.plant
    nominal, true = plant.nominal_values(), plant.true_values()
    rows = []
    for param in settings.mismatch_params:
        for m in sorted({0.0, *settings.mismatch}):
            if m == 0.0 and np.array_equal(true[param], nominal[param]):
                metrics, true_value = outcome.metrics, np.asarray(true[param], float)
            else:  # a parameter with one value per joint (an arm's k, m) is scaled on every joint
                true_value = np.asarray(nominal[param], float) * (1 + m)
                p = loop.with_params({f"plant.{param}": true_value})
                metrics = compute_metrics(simulator.run(p), cfg, loop.layout)
            rows.append({"label": label, "param": param, "mismatch": m,
                         "true_value": true_value.tolist() if true_value.ndim else float(true_value),
                         "status": metrics["status"], "t_stop": metrics["t_stop"],
                         "max_abs_s1_final": metrics["max_abs_s1_final"], "rms_s1_final": metrics["rms_s1_final"],
                         "max_abs_s1": metrics["max_abs_s1"], "max_abs_u": metrics["max_abs_u"]})
    return rows


def _first(outcomes: dict[str, simulate.RunOutcome], role: str, sizes: dict[str, list[StepSize]]):
    """The step sizes of the first variant whose controller declares ``role`` for P6."""
    return next((sizes[label] for label, o in outcomes.items()
                 if o.loop.system.controller.complexity_role == role), None)


def run(settings: ComparisonConfig, configs: dict[str, FlexlabConfig]) -> Comparison:
    """Run every variant, the complexity measurement and the robustness grid; judge P6–P8."""
    labels = [v.label for v in settings.variants]
    if list(configs) != labels:
        raise ValueError(f"variant configs {list(configs)} do not match comparison.variants {labels}")
    check_variants(configs)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    talk = next(iter(configs.values())).run.progress
    outcomes = {}
    for label, cfg in configs.items():
        with phase(f"comparison: variant {label}", talk):
            outcomes[label] = simulate.execute(cfg)
    timings["variants"] = time.perf_counter() - start
    start = time.perf_counter()
    with phase("comparison: measuring the laws' sizes (P6)", talk):
        sizes = {label: law_sizes(o.cfg) for label, o in outcomes.items()}
    timings["law sizes (P6)"] = time.perf_counter() - start
    start = time.perf_counter()
    with phase("comparison: robustness grid (P8)", talk):
        grid = [row for label, o in outcomes.items() for row in robustness_grid(label, o, settings)]
    timings[f"robustness grid (P8, {sum(r['mismatch'] != 0 for r in grid)} runs)"] = time.perf_counter() - start

    claimed = next(iter(configs))
    claims = [p6_complexity(_first(outcomes, "dsc", sizes), _first(outcomes, "backstepping", sizes)),
              *crosschecked_p7(claimed, outcomes),
              p8_robustness(claimed, grid, settings.tracking_tolerance)]
    return Comparison(settings, outcomes, sizes, grid, claims, timings)


def crosschecked_p7(claimed: str, outcomes: dict[str, simulate.RunOutcome]) -> list[Claim]:
    """P7 on the variants' runs; with ``sim.crosscheck`` on every variant, judged again on their second
    runs too, so a P7 verdict that hangs on the integrator is fragile like a run's claim."""
    claims = p7_superiority(claimed, {label: o.metrics for label, o in outcomes.items()},
                            {label: outcome_floors(o) for label, o in outcomes.items()})
    checks = [o.crosscheck for o in outcomes.values()]
    if not checks or any(c is None for c in checks):
        return claims
    second_sim = crosscheck_sim(next(iter(outcomes.values())).cfg.sim)
    second = p7_superiority(claimed, {label: o.crosscheck.second_metrics for label, o in outcomes.items()},
                            {label: accuracy.floors(second_sim) for label in outcomes})
    statuses = {c.status for c in checks}
    status = "failed" if "failed" in statuses else next(iter(sorted(statuses - {"ok"})), "ok")
    return recheck(claims, second, second_sim, status)


def read_tuned_gains(settings: ComparisonConfig) -> dict[str, dict[str, float]]:
    """``comparison.tuned_gains``: {variant label: {config key: value}}; every label must be a variant's."""
    if settings.tuned_gains is None:
        return {}
    path = Path(settings.tuned_gains)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as err:
        raise ConfigError("comparison.tuned_gains", settings.tuned_gains, f"cannot be read: {err.strerror}") from None
    labels = [v.label for v in settings.variants]
    if not isinstance(data, dict) or not all(isinstance(g, dict) for g in data.values()):
        raise ConfigError("comparison.tuned_gains", settings.tuned_gains,
                          "must map variant labels to {config key: number} (a fair comparison's gains/*.yaml)")
    unknown = sorted(set(data) - set(labels))
    if unknown:
        raise ConfigError("comparison.tuned_gains", settings.tuned_gains,
                          f"names {unknown}, which are not variants of this comparison ({labels})")
    return {label: {str(k): float(v) for k, v in gains.items()} for label, gains in data.items()}


def gain_overrides(gains: dict[str, float]) -> list[str]:
    """Tuned gains as overrides, every digit kept (``controller.c1=12.477...``)."""
    return [f"{key}={value!r}" for key, value in gains.items()]


def summary(comparison: Comparison) -> dict:
    """The comparison's numbers as plain data (metrics, law sizes, robustness grid, claims)."""
    return {
        "claimed": comparison.claimed,
        "metrics": comparison.variant_metrics(),
        "floors": comparison.floors(),
        "law_sizes": {label: [s.__dict__ for s in sizes] for label, sizes in comparison.sizes.items()},
        "robustness": comparison.robustness,
        "claims": [c.to_dict() for c in comparison.claims],
        "crosscheck": {label: o.crosscheck.to_dict() for label, o in comparison.outcomes.items()
                       if o.crosscheck is not None},
        "timings_s": comparison.timings,
    }
