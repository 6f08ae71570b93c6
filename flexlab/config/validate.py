"""Physical validation of a typed config, before any simulation.

Hydra's schemas catch misspelled keys and wrong types; this module catches
values that are well-typed but meaningless (a negative inertia, a filter time
constant of zero, a gain vector of the wrong length, a NaN).  Every error
names the full key and the allowed range, e.g.
``plant.K = -1.0 is invalid: must be > 0``.

The rule machinery is :mod:`flexlab.registry.rules`; every kind adds its rules
there when it registers, and this module adds those of the run-level sections.
:func:`validate` walks the config tree and applies the rules of every dataclass
it meets.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from flexlab.config import schema as S
from flexlab.registry import INTEGRATORS, SCENARIOS
from flexlab.registry.budget import SAMPLE_BYTES, SIMULATION_FLOOR_S, WORKER_BYTES, check_memory, check_time
from flexlab.registry.rules import (
    ConfigError,
    Rule,
    add_rules,
    apply_rules,
    nonnegative,
    numbers,
    one_of,
    positive,
)
from flexlab.specs import SpecSyntaxError, check


FALSIFY_METHODS = ["uniform", "sobol", "cmaes", "tpe"]
FALSIFY_BACKENDS = ["serial", "processes", "ray"]
CLAIM_SPECS = ("P3", "P4", "P5")


def _words(names: list[str], conjunction: str) -> str:
    """'a, b or c' (``conjunction`` "or") for a message that lists registered names in a sentence."""
    return f" {conjunction} ".join(filter(None, [", ".join(names[:-1]), names[-1]])) if names else "(none)"


RUN_NAME = ("must be a name of letters, digits, '_', '.' or '-' (it names the run's folder: no path separators, "
            "no '..')")


def valid_run_name(name: Any) -> bool:
    """Can ``name`` name a run's folder (the run guard checks it before Hydra makes the folder, too)?"""
    return isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9_.-]+", name) is not None and ".." not in name


# The run-level sections' rules (each kind's come with its class, from the registry).
_RULES: dict[type, list[Rule]] = {
    S.ComparisonVariant: [Rule("label", lambda v, _: re.fullmatch(r"[A-Za-z0-9_.-]+", v) is not None,
                               "must be a non-empty name of letters, digits, '_', '.' or '-' (it names a folder)")],
    S.ComparisonConfig: [
        Rule("variants", lambda v, _: len(v) >= 2 and len({x.label for x in v}) == len(v),
             "must list at least two variants with distinct labels"),
        Rule("mismatch", lambda v, _: all(m > -1 for m in v), "every entry must be > -1 (true = nominal * (1 + m))"),
        positive("tracking_tolerance"),
        Rule("scenarios", lambda v, _: len(set(v)) == len(v) and all(re.fullmatch(r"[A-Za-z0-9_.-]+", x) for x in v),
             "must list distinct scenario options (names of conf/scenario/*.yaml)"),
        Rule("budget", lambda v, _: v is None or v > 0, "must be > 0 [N m] (or null: no effort budget)"),
    ],
    S.SimConfig: [
        positive("T"), positive("dt"), Rule("dt", lambda v, n: v <= n.T, "must be <= sim.T"),
        Rule("dt", lambda v, n: abs(n.T / v - round(n.T / v)) <= 1e-9 * max(1.0, n.T / v),
             "must divide sim.T into a whole number of output steps (the last sample is at T)"),
        one_of("integrator", INTEGRATORS.selectable),
        Rule("rtol", lambda v, _: 0 < v <= S.LOOSEST_RTOL,
             f"must be in (0, {S.LOOSEST_RTOL:g}]: looser tolerances move the reported metrics in their third "
             "significant digit"),
        Rule("atol", lambda v, _: 0 < v <= S.LOOSEST_ATOL, f"must be in (0, {S.LOOSEST_ATOL:g}]"),
        positive("memory_budget_mib"),
        Rule("compile", lambda v, n: not (v == "never" and n.integrator in INTEGRATORS.compiled()),
             lambda: f"must be 'auto' with sim.integrator = {_words(INTEGRATORS.compiled(), 'or')} (they run only as "
                     "compiled C)"),
        Rule("max_num_steps", lambda v, _: v >= 1, "must be >= 1"),
        Rule("divergence_bound", lambda v, _: v is None or (math.isfinite(v) and v > 0), "must be null or a number > 0"),
        Rule("divergence_bound", lambda v, n: v is None or dict(n.divergence_bounds) == S.DIVERGENCE_BOUNDS,
             "must be null when sim.divergence_bounds is set (one bound for every group, or a bound per group)"),
        Rule("divergence_bounds", lambda v, _: all(math.isfinite(b) and b > 0 for b in v.values()),
             "must map signal groups to bounds > 0 (the groups are checked against the loop's states)"),
        positive("chunk_s"),
        one_of("compile", ["auto", "never"]), one_of("linear_solver", ["lapacklu", "csparse", "qr"]),
        Rule("crosscheck", lambda v, _: v is None or v in INTEGRATORS.selectable(),
             lambda: f"must be null or one of {INTEGRATORS.selectable()}"),
        Rule("crosscheck", lambda v, n: not (v in INTEGRATORS.compiled() and n.compile == "never"),
             lambda: f"must be null, {_words(INTEGRATORS.uncompiled(), 'or')} with sim.compile = never "
                     f"({_words(INTEGRATORS.compiled(), 'and')} run only as compiled C)"),
    ],
    S.MetricsConfig: [positive("final_window_s")],
    S.SearchRange: [Rule("high", lambda v, n: v > n.low, "must be > its low (a range [low, high] with low < high)"),
                    Rule("low", lambda v, n: not n.log or v > 0, "must be > 0 for a log-scale range (log: true)")],
    S.FairCase: [Rule("label", lambda v, _: re.fullmatch(r"[A-Za-z0-9_.-]+", v) is not None and ".." not in v,
                      "must be a name of letters, digits, '_', '.' or '-' (it names a folder)"),
                 Rule("budgets", lambda v, _: len(v) >= 1 and all(b > 0 for b in v) and len(set(v)) == len(v),
                      "must list at least one budget, each > 0 and distinct")],
    S.FairConfig: [Rule("cases", lambda v, _: len(v) >= 1 and len({c.label for c in v}) == len(v),
                        "must list at least one case, with distinct labels"),
                   Rule("trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("startup_trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("seed", lambda v, _: v >= 0, "must be >= 0"),
                   Rule("seeds", lambda v, _: 1 <= v <= 100, "must be in [1, 100]"),
                   Rule("converged_tol", lambda v, _: 0 < v < 1, "must be in (0, 1)"),
                   Rule("refine_trials", lambda v, _: v >= 0, "must be >= 0")],
    S.TuneConfig: [positive("budget"), Rule("trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("startup_trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("seed", lambda v, _: v >= 0, "must be >= 0"),
                   Rule("seeds", lambda v, _: 1 <= v <= 100, "must be in [1, 100]"),
                   Rule("converged_tol", lambda v, _: 0 < v < 1, "must be in (0, 1)"),
                   Rule("refine_trials", lambda v, _: v >= 0, "must be >= 0")],
    S.ClaimsConfig: [
        *(positive(k) for k in ("tracking_tol", "estimation_tol", "growth_window_s", "growth_floor",
                                "lmi_alpha_tol", "decay_noise_floor", "decay_min_time_constants", "crosscheck_rtol",
                                "crosscheck_atol")),
        *(nonnegative(k) for k in ("growth_tol", "hull_tol", "decay_rtol")),
        Rule("signal_bounds", lambda v, _: all(math.isfinite(b) and b > 0 for b in v.values()),
             "must map signal groups to bounds > 0 (the groups are checked against the loop's states)"),
        Rule("box_upper", lambda v, n: len(v) == len(n.box_lower) and all(hi > lo for lo, hi in zip(n.box_lower, v)),
             "must have as many entries as claims.box_lower, each > its entry there"),
        Rule("jacobian_grid", lambda v, _: v >= 3, "must be >= 3"),
        Rule("hull_samples", lambda v, _: v >= 1, "must be >= 1"),
        Rule("max_hull_vertices", lambda v, _: v >= 2, "must be >= 2"),
        one_of("lmi_solver", ["CLARABEL", "SCS"]),
        Rule("lmi_max_condition", lambda v, _: v > 1, "must be > 1"),
    ],
    S.RunConfig: [one_of("mode", ["simulate", "certify"]), positive("time_budget_s"),
                  Rule("name", lambda v, _: valid_run_name(v), RUN_NAME)],
    S.FalsifyConfig: [
        Rule("spec", lambda v, _: len(v) >= 1 and len(set(v)) == len(v),
             "must list at least one spec (P3, P4, P5 or a formula), each once"),
        Rule("method", lambda v, _: len(v) >= 1 and len(set(v)) == len(v) and set(v) <= set(FALSIFY_METHODS),
             f"must list at least one of {FALSIFY_METHODS}, each once"),
        Rule("budget", lambda v, _: v >= 1, "must be >= 1 (simulations per search)"),
        Rule("refine", lambda v, f: 0 <= v < f.budget,
             "must be in [0, falsify.budget): simulations of each search's budget spent refining locally"),
        Rule("refine_sigma", lambda v, _: 0 < v <= 0.5, "must be in (0, 0.5] (a fraction of each side of the box)"),
        Rule("repetitions", lambda v, _: v >= 1, "must be >= 1"), Rule("seed", lambda v, _: v >= 0, "must be >= 0"),
        one_of("stop", ["first", "budget"]),
        Rule("radii", lambda v, _: all(r > 0 for r in v) and len(set(v)) == len(v), "must list distinct radii > 0"),
        one_of("box", ["plant", "plant_and_observer"]),
        *(Rule(k, lambda v, _: all(len(r) == 2 and r[0] < r[1] for r in v.values()),
               "each range must be [low, high] with low < high") for k in ("scale", "disturbance", "reference")),
        Rule("scale", lambda v, _: all(r[0] > 0 for r in v.values()), "each scale's range must be > 0"),
        Rule("noise_seed", lambda v, _: not v or (len(v) == 2 and 0 <= v[0] < v[1]),
             "must be empty or [low, high], integers with 0 <= low < high"),
        Rule("batch", lambda v, _: v >= 1, "must be >= 1"), Rule("threads", lambda v, _: v >= 1, "must be >= 1"),
        Rule("replays", lambda v, _: v >= 0, "must be >= 0"), one_of("backend", FALSIFY_BACKENDS),
        Rule("workers", lambda v, _: v >= 0, "must be >= 0 (0 = one per falsify.threads cores)"),
        Rule("loops", lambda v, _: all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", k) and len(o) >= 1 for k, o in v.items()),
             "each loop must be a label of letters, digits and _ with a list of at least one override"),
    ],
    S.SemiglobalConfig: [
        Rule("radii", lambda v, _: len(v) >= 1 and all(r > 0 for r in v) and len(set(v)) == len(v),
             "must list at least one radius, distinct and > 0"),
        one_of("box", ["plant", "plant_and_observer"]), one_of("method", FALSIFY_METHODS),
        Rule("outer_trials", lambda v, _: v >= 1, "must be >= 1"), Rule("budget", lambda v, _: v >= 1, "must be >= 1"),
        Rule("batch", lambda v, _: v >= 1, "must be >= 1"), Rule("threads", lambda v, _: v >= 1, "must be >= 1"),
        Rule("seed", lambda v, _: v >= 0, "must be >= 0"),
    ],
    S.MonteCarloConfig: [
        Rule("samples", lambda v, _: v >= 1, "must be >= 1"),
        Rule("radii", lambda v, _: all(r >= 0 for r in v), "must be a list of radii >= 0"),
        one_of("box", ["plant", "plant_and_observer"]),
        Rule("params", lambda v, _: all(len(r) == 2 and r[0] <= r[1] for r in v.values()),
             "each range must be [low, high] with low <= high"),
        Rule("workers", lambda v, _: v >= 0, "must be >= 0 (0 = every core)"),
        Rule("block", lambda v, _: v >= 1, "must be >= 1"), Rule("threads", lambda v, _: v >= 1, "must be >= 1"),
        one_of("backend", ["local", "ray"]),
        Rule("flush_every", lambda v, _: v >= 1, "must be >= 1"),
    ],
}


for _schema, _rules in _RULES.items():
    add_rules(_schema, _rules)


def _walk_numbers(value: Any, key: str):
    """Yield (key, number) for every number below ``value``."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from _walk_numbers(getattr(value, f.name), f"{key}.{f.name}" if key else f.name)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _walk_numbers(item, f"{key}[{i}]")
    elif isinstance(value, dict):
        for name, item in value.items():
            yield from _walk_numbers(item, f"{key}.{name}")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield key, value


def _walk_nodes(value: Any, key: str):
    """Yield (key, dataclass) for every dataclass inside ``value``, children before parents
    (a parent's rule may rely on a child being valid, e.g. a comparison's variants on their labels)."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from _walk_nodes(getattr(value, f.name), f"{key}.{f.name}" if key else f.name)
        yield key, value
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _walk_nodes(item, f"{key}[{i}]")
    elif isinstance(value, dict):
        for name, item in value.items():
            yield from _walk_nodes(item, f"{key}.{name}")


def check_search(node: Any, prefix: str) -> None:
    """Every name in a controller's ``search`` is one of its keys holding a number (a gain it reads)."""
    for name in getattr(node, "search", None) or {}:
        parent, _, leaf = name.rpartition(".")
        owner = node
        for part in parent.split(".") if parent else []:
            owner = getattr(owner, part, None)
        value = getattr(owner, leaf, None) if owner is not None and dataclasses.is_dataclass(owner) else None
        if owner is None or not dataclasses.is_dataclass(owner) or leaf not in {f.name for f in dataclasses.fields(owner)}:
            keys = sorted(f.name for f in dataclasses.fields(node) if f.name != "search")
            raise ConfigError(f"{prefix}.search.{name}", name, f"must be a key of the controller; its keys are {keys}")
        if numbers(value) is None:
            raise ConfigError(f"{prefix}.search.{name}", name, f"must name a key holding a number (a gain); "
                              f"{prefix}.{name} = {value!r}")


SPEC_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def check_specs(cfg: S.FlexlabConfig) -> None:
    """Every ``specs.<name>`` is a formula of the fragment on the output grid (its signals are checked
    against the loop once it is built: flexlab.claims.user_specs)."""
    for name, text in cfg.specs.items():
        if not SPEC_NAME.fullmatch(str(name)):
            raise ConfigError(f"specs.{name}", text,
                              "the name must be letters, digits and _ (not starting with a digit)")
        try:
            check(str(text), cfg.sim.dt)
        except SpecSyntaxError as err:
            raise ConfigError(f"specs.{name}", text, str(err)) from None


def check_budgets(cfg: S.FlexlabConfig) -> None:
    """The job's size-driving keys within ``run.time_budget_s`` and ``sim.memory_budget_mib``
    (:mod:`flexlab.registry.budget`); the sampled scenario's rate is its kind's check, the sweep's size the
    sweeper's (:mod:`flexlab.jobs.sweep.plan`), the output grid the loop's (:mod:`flexlab.sim.closed_loop`)."""
    time_s, memory_mib = cfg.run.time_budget_s, cfg.sim.memory_budget_mib
    if cfg.montecarlo is not None:
        mc = cfg.montecarlo
        total = mc.samples * max(1, len(mc.radii))
        what = f"Monte Carlo samples ({mc.samples} per radius × {len(mc.radii)} radii)" if mc.radii else \
            "Monte Carlo samples"
        check_memory(memory_mib, "montecarlo.samples", mc.samples, total, what, SAMPLE_BYTES)
        check_time(time_s, "montecarlo.samples", mc.samples, total, f"simulations of {what}", SIMULATION_FLOOR_S)
        if mc.backend == "local":  # at most one worker per sample (flexlab.jobs.montecarlo.runner)
            check_memory(memory_mib, "montecarlo.workers", mc.workers, min(mc.workers, total),
                         "worker processes (at most one per sample)", WORKER_BYTES)
    if cfg.tune is not None:
        check_time(time_s, "tune.trials", cfg.tune.trials, cfg.tune.trials, "tuning trials",
                   SIMULATION_FLOOR_S)
    if cfg.fair is not None:
        runs = cfg.fair.trials * sum(len(case.budgets) for case in cfg.fair.cases)
        check_time(time_s, "fair.trials", cfg.fair.trials, runs,
                   "tuning trials (fair.trials per budget of every case)",
                   SIMULATION_FLOOR_S)
    if cfg.falsify is not None:
        f = cfg.falsify
        runs = f.budget * f.repetitions * len(f.method) * len(f.spec) * max(1, len(f.radii))
        check_time(time_s, "falsify.budget", f.budget, runs,
                   "simulations (falsify.budget x repetitions x methods x specs x radii)", SIMULATION_FLOOR_S)
    if cfg.semiglobal is not None:
        g = cfg.semiglobal
        check_time(time_s, "semiglobal.outer_trials", g.outer_trials, g.outer_trials * g.budget * len(g.radii),
                   "simulations (semiglobal.outer_trials x budget x radii)", SIMULATION_FLOOR_S)


def check_falsify(cfg: S.FlexlabConfig) -> None:
    """A falsification job's specs parse (their signals are checked once the loop is built), its box has a
    dimension, and the scenario it varies is the loop's."""
    f = cfg.falsify
    for text in f.spec:
        if text not in CLAIM_SPECS:
            try:
                check(str(text), cfg.sim.dt)
            except SpecSyntaxError as err:
                raise ConfigError("falsify.spec", text, f"must be {', '.join(CLAIM_SPECS)} or a formula: {err}") from None
    if not (f.radii or f.scale or f.disturbance or f.reference or f.noise_seed):
        raise ConfigError("falsify.radii", list(f.radii), "must be set, or one of falsify.scale, falsify.disturbance, "
                          "falsify.reference, falsify.noise_seed: the search box has no dimension")
    if f.noise_seed and getattr(getattr(cfg.scenario, "noise", None), "std", 0) == 0:
        raise ConfigError("falsify.noise_seed", list(f.noise_seed), "needs a scenario with measurement noise (scenario="
                          f"noise, scenario.noise.std > 0; the scenario is {getattr(cfg.scenario, 'name', None)})")
    for key, needs in (("scale", "mismatch"), ("disturbance", "disturbance")):
        if getattr(f, key) and getattr(cfg.scenario, key, None) is None:  # the scenario's section it varies
            raise ConfigError(f"falsify.{key}", dict(getattr(f, key)),
                              f"needs scenario={needs} (the scenario is {getattr(cfg.scenario, 'name', None)})")


def validate(cfg: S.FlexlabConfig) -> S.FlexlabConfig:
    """Raise :class:`ConfigError` on the first invalid value; return ``cfg``.

    Every number finite, every section's rules (its kind's, from the registry), the controller's search
    space, what the scenario kind asks of the rest of the config, then the checks across sections (the
    budgets among them)."""
    for key, number in _walk_numbers(cfg, ""):
        if not math.isfinite(number):
            raise ConfigError(key, number, "must be a finite number")
    for prefix, node in _walk_nodes(cfg, ""):
        apply_rules(node, prefix)
    check_search(cfg.controller, "controller")
    scenario = getattr(cfg, "scenario", None)
    if dataclasses.is_dataclass(scenario):  # what the scenario kind asks of the rest (the plant, the grid)
        SCENARIOS.for_schema(scenario)(scenario).check(cfg)
    if cfg.metrics.final_window_s > cfg.sim.T:  # [choice] refused and named, never shortened silently
        raise ConfigError("metrics.final_window_s", cfg.metrics.final_window_s,
                          f"must be <= sim.T = {cfg.sim.T:g}: with a horizon this short set the window too, "
                          f"e.g. sim.T={cfg.sim.T:g} metrics.final_window_s={cfg.sim.T / 4:g} (a quarter of it)")
    check_specs(cfg)
    if cfg.falsify is not None:
        check_falsify(cfg)
    check_budgets(cfg)
    if cfg.semiglobal is not None and cfg.semiglobal.spec not in CLAIM_SPECS:
        try:
            check(str(cfg.semiglobal.spec), cfg.sim.dt)
        except SpecSyntaxError as err:
            raise ConfigError("semiglobal.spec", cfg.semiglobal.spec,
                              f"must be {', '.join(CLAIM_SPECS)} or a formula: {err}") from None
    if cfg.montecarlo is not None and cfg.sim.crosscheck is not None:
        raise ConfigError("sim.crosscheck", cfg.sim.crosscheck, "must be null in a Monte Carlo job (montecarlo is set): "
                          "its rows are not cross-checked")
    return cfg
