"""Physical validation of a typed config, before any simulation.

Hydra's schemas catch misspelled keys and wrong types; this module catches
values that are well-typed but meaningless (a negative inertia, a filter time
constant of zero, a gain vector of the wrong length, a NaN).  Every error
names the full key and the allowed range, e.g.
``plant.K = -1.0 is invalid: must be > 0``.

Rules are declared per schema class in :data:`RULES`; :func:`validate` walks
the config tree and applies the rules of every dataclass it meets, so a new
group (a controller, a reference) adds its rules in one place.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from flexlab.config import schema as S


class ConfigError(ValueError):
    """A config value outside its allowed range; the message names the key."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r} is invalid: {allowed}")


@dataclass(frozen=True)
class Rule:
    """One check on one field: ``ok(value, node)`` or the ``allowed`` text."""

    field: str
    ok: Callable[[Any, Any], bool]
    allowed: str


def positive(name: str) -> Rule:
    return Rule(name, lambda v, _: v > 0, "must be > 0")


def nonnegative(name: str) -> Rule:
    return Rule(name, lambda v, _: v >= 0, "must be >= 0")


def positive_or_null(name: str) -> Rule:
    return Rule(name, lambda v, _: v is None or v > 0, "must be > 0 (or null: same as the true plant)")


def one_of(name: str, options: Sequence[str]) -> Rule:
    return Rule(name, lambda v, _: v in options, f"must be one of {list(options)}")


def length(name: str, n: int) -> Rule:
    return Rule(name, lambda v, _: len(v) == n, f"must be a list of {n} numbers")


def same_length_as_centres(name: str) -> Rule:
    def ok(v, node):
        return v is None or len(v) == rbf_size(node.rbf)

    return Rule(name, ok, "must have one entry per RBF centre (rbf.nodes, or len(rbf.centres))")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def numbers(v: Any) -> list | None:
    """The numbers of a per-joint setting: [v] for a number, the list for a non-empty list of numbers, else None."""
    if _is_number(v):
        return [v]
    if isinstance(v, (list, tuple)) and v and all(_is_number(x) for x in v):
        return list(v)
    return None


def positive_per_joint(name: str) -> Rule:
    return Rule(name, lambda v, _: numbers(v) is not None and all(x > 0 for x in numbers(v)),
                "must be a number > 0, or a list of one number > 0 per joint")


def number_per_joint(name: str) -> Rule:
    return Rule(name, lambda v, _: numbers(v) is not None, "must be a number, or a list of one number per joint")


def _centre_sets(v: Any) -> list | None:
    """Centres as one list of sets: a list of [c ...] points (shared), or one such list per joint."""
    if v is None:
        return None
    if all(numbers(c) is not None for c in v):
        return [v]
    return list(v)


def rbf_size(rbf: S.RBFConfig) -> int:
    """Centres per network: the length of (each joint's) list of centres, else ``nodes``."""
    sets = _centre_sets(rbf.centres)
    return len(sets[0]) if sets else rbf.nodes


def _valid_centres(v: Any) -> bool:
    if v is None:
        return True
    if not isinstance(v, (list, tuple)) or not v:
        return False
    sets = _centre_sets(v)
    return all(isinstance(c, (list, tuple)) and c and all(numbers(p) is not None and len(p) == len(c[0]) >= 2
                                                          for p in c) for c in sets) \
        and len({len(c) for c in sets}) == 1


RULES: dict[type, list[Rule]] = {
    S.NominalParams: [positive_or_null("I"), positive_or_null("J"), positive_or_null("K"),
                      Rule("MgL", lambda v, _: v is None or v >= 0, "must be >= 0 (or null)")],
    S.SingleLinkConfig: [one_of("kind", ["single_link"]), positive("I"), positive("J"), positive("K"),
                         nonnegative("MgL"), length("x0", 4)],
    S.PlanarArmConfig: [
        one_of("kind", ["planar_arm"]),
        Rule("m", lambda v, _: len(v) >= 1, "must list one mass per link (at least one link)"),
        *(Rule(k, lambda v, n: len(v) == len(n.m), "must have one entry per link (as many as plant.m)")
          for k in ("l", "lc", "I", "J", "k")),
        *(Rule(k, lambda v, _: all(x > 0 for x in v), "every entry must be > 0") for k in ("m", "l", "lc", "I", "J", "k")),
        Rule("lc", lambda v, n: all(c <= length for c, length in zip(v, n.l)),
             "every entry must be <= the link's length plant.l (the centre of mass lies on the link)"),
        nonnegative("g0"),
        Rule("x0", lambda v, n: len(v) == 4 * len(n.m), "must have 4 entries per joint (q, q', θ, θ')"),
    ],
    S.PlanarArmNominal: [
        *(Rule(k, lambda v, _: v is None or all(x > 0 for x in v), "every entry must be > 0 (or null: the true value)")
          for k in ("m", "l", "lc", "I", "J", "k")),
        Rule("g0", lambda v, _: v is None or v >= 0, "must be >= 0 (or null)"),
    ],
    S.ObserverConfig: [one_of("sign_convention", ["minus_L_in_A", "plus_L_in_A"]),
                       one_of("coupling", ["full", "decentralised"]),
                       one_of("gain", ["paper", "placed"]),
                       Rule("poles", lambda v, _: len(v) == 4 and len(set(v)) == 4,
                            "must be a list of 4 distinct real poles (python-control place)")],
    S.RBFConfig: [
        Rule("centres", lambda v, _: _valid_centres(v),
             "must be a non-empty list of centres [c_x1, c_x3] (or one such list per joint, all of one length), "
             "or null"),
        Rule("nodes", lambda v, _: v >= 1, "must be >= 1"),
        Rule("span", lambda v, _: len(v) == 2 and v[0] <= v[1], "must be [low, high] with low <= high"),
        positive_per_joint("width"),
        one_of("denominator", ["2b2", "b2"]),
    ],
    S.NNDSCConfig: [
        *(positive_per_joint(k) for k in ("c1", "c2", "c3", "c4", "gamma2", "gamma4", "eta2", "eta4",
                                          "sigma2", "sigma4", "delta2", "delta4", "tau2", "tau3", "tau4")),
        number_per_joint("eps2_0"), number_per_joint("eps4_0"),
        same_length_as_centres("W0"), same_length_as_centres("theta0"),
        one_of("nn_target", ["full", "residual"]), one_of("rbf_inputs", ["own", "all"]),
    ],
    S.DisturbanceConfig: [nonnegative("omega"), one_of("channel", ["motor", "link"])],
    S.MeasurementNoiseConfig: [nonnegative("std"), positive("sample_s"),
                               Rule("seed", lambda v, _: v >= 0, "must be >= 0")],
    S.ActuatorConfig: [positive_or_null("limit"), one_of("kind", ["hard", "smooth"])],
    S.SampledScenario: [positive("rate_hz"),
                        Rule("segment_integrator", lambda v, _: v is None or v in (*S.SUNDIALS_INTEGRATORS,
                                                                                     *S.COMPILED_INTEGRATORS),
                             f"must be one of {[*S.SUNDIALS_INTEGRATORS, *S.COMPILED_INTEGRATORS]} or null "
                             "(sim.integrator)"),
                        Rule("counts_per_rev", lambda v, _: v is None or v >= 2,
                             "must be an integer >= 2 (encoder counts per revolution), or null (no quantisation)")],
    S.BacksteppingConfig: [*(positive_per_joint(k) for k in ("k1", "k2", "k3", "k4")),
                           one_of("feedback", ["state", "observer"])],
    S.ESOConfig: [
        positive_per_joint("omega0"), positive_per_joint("omegac"), one_of("b0", ["matrix", "diagonal"]),
        Rule("zhat0", lambda v, _: len(v) % 5 == 0 and len(v) > 0,
             "must be 5 numbers (ẑ1..ẑ5(0), for every joint) or 5 per joint"),
        Rule("beta", lambda v, _: v is None or (len(v) == 5 and all(b > 0 for b in v)),
             "must be a list of 5 positive numbers (or null: from omega0)"),
        Rule("k", lambda v, _: v is None or (len(v) == 4 and all(g > 0 for g in v)),
             "must be a list of 4 positive numbers (or null: from omegac)"),
    ],
    S.SineReferenceConfig: [positive_per_joint("omega"), number_per_joint("amplitude"), number_per_joint("phase"),
                            number_per_joint("offset"), one_of("kind", ["sine"])],
    S.MultisineReferenceConfig: [
        one_of("kind", ["multisine"]),
        Rule("amplitudes", lambda v, _: len(v) >= 1, "must be a non-empty list"),
        Rule("omegas", lambda v, n: len(v) == len(n.amplitudes) and all(w > 0 for w in v),
             "must have one positive frequency per amplitude"),
        Rule("phases", lambda v, n: v is None or len(v) == len(n.amplitudes),
             "must have one phase per amplitude (or null: zeros)"),
    ],
    S.SmoothStepReferenceConfig: [one_of("kind", ["smooth_step"]), nonnegative("t_start"), positive("duration"),
                                  Rule("continuity", lambda v, _: 1 <= v <= 12, "must be an integer in [1, 12]")],
    S.ComparisonVariant: [Rule("label", lambda v, _: re.fullmatch(r"[A-Za-z0-9_.-]+", v) is not None,
                               "must be a non-empty name of letters, digits, '_', '.' or '-' (it names a folder)")],
    S.ComparisonConfig: [
        Rule("variants", lambda v, _: len(v) >= 2 and len({x.label for x in v}) == len(v),
             "must list at least two variants with distinct labels"),
        Rule("mismatch", lambda v, _: all(m > -1 for m in v), "every entry must be > -1 (true = nominal * (1 + m))"),
        positive("tracking_tolerance"),
        Rule("scenarios", lambda v, _: len(set(v)) == len(v) and all(re.fullmatch(r"[A-Za-z0-9_.-]+", x) for x in v),
             "must list distinct scenario options (names of conf/scenario/*.yaml)"),
    ],
    S.SimConfig: [
        positive("T"), positive("dt"), Rule("dt", lambda v, n: v <= n.T, "must be <= sim.T"),
        Rule("dt", lambda v, n: abs(n.T / v - round(n.T / v)) <= 1e-9 * max(1.0, n.T / v),
             "must divide sim.T into a whole number of output steps (the last sample is at T)"),
        one_of("integrator", [*S.SUNDIALS_INTEGRATORS, *S.COMPILED_INTEGRATORS]),
        Rule("rtol", lambda v, _: 0 < v <= S.LOOSEST_RTOL,
             f"must be in (0, {S.LOOSEST_RTOL:g}]: looser tolerances move the reported metrics in their third "
             "significant digit"),
        Rule("atol", lambda v, _: 0 < v <= S.LOOSEST_ATOL, f"must be in (0, {S.LOOSEST_ATOL:g}]"),
        positive("memory_budget_mib"),
        Rule("compile", lambda v, n: not (v == "never" and n.integrator in S.COMPILED_INTEGRATORS),
             "must be 'auto' with sim.integrator = dopri5, adams or bdf (they run only as compiled C)"),
        Rule("max_num_steps", lambda v, _: v >= 1, "must be >= 1"),
        positive("divergence_bound"), positive("chunk_s"),
        one_of("compile", ["auto", "never"]), one_of("linear_solver", ["lapacklu", "csparse", "qr"]),
        Rule("crosscheck", lambda v, _: v is None or v in (*S.SUNDIALS_INTEGRATORS, *S.COMPILED_INTEGRATORS),
             f"must be null or one of {[*S.SUNDIALS_INTEGRATORS, *S.COMPILED_INTEGRATORS]}"),
        Rule("crosscheck", lambda v, n: not (v in S.COMPILED_INTEGRATORS and n.compile == "never"),
             "must be null, cvodes or idas with sim.compile = never (dopri5, adams and bdf run only as compiled C)"),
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
                   Rule("seed", lambda v, _: v >= 0, "must be >= 0")],
    S.TuneConfig: [positive("budget"), Rule("trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("startup_trials", lambda v, _: v >= 1, "must be >= 1"),
                   Rule("seed", lambda v, _: v >= 0, "must be >= 0")],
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
    S.RunConfig: [one_of("mode", ["simulate", "certify"]),
                  Rule("name", lambda v, _: re.fullmatch(r"[A-Za-z0-9_.-]+", v) is not None and ".." not in v,
                       "must be a name of letters, digits, '_', '.' or '-' (it names the run's folder: no path "
                       "separators, no '..')")],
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
    (a parent's rule may rely on a child being valid, e.g. W0's length on the centres)."""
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


def apply_rules(node: Any, prefix: str, fields: Sequence[str] | None = None) -> None:
    """The rules of ``node``'s class (only those of ``fields`` if given); ConfigError on the first broken one."""
    for rule in RULES.get(type(node), []):
        if fields is not None and rule.field not in fields:
            continue
        value = getattr(node, rule.field)
        if not rule.ok(value, node):
            raise ConfigError(f"{prefix}.{rule.field}" if prefix else rule.field, value, rule.allowed)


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
    from flexlab.specs import SpecSyntaxError, check

    for name, text in cfg.specs.items():
        if not SPEC_NAME.fullmatch(str(name)):
            raise ConfigError(f"specs.{name}", text,
                              "the name must be letters, digits and _ (not starting with a digit)")
        try:
            check(str(text), cfg.sim.dt)
        except SpecSyntaxError as err:
            raise ConfigError(f"specs.{name}", text, str(err)) from None


def validate(cfg: S.FlexlabConfig) -> S.FlexlabConfig:
    """Raise :class:`ConfigError` on the first invalid value; return ``cfg``."""
    for key, number in _walk_numbers(cfg, ""):
        if not math.isfinite(number):
            raise ConfigError(key, number, "must be a finite number")
    for prefix, node in _walk_nodes(cfg, ""):
        apply_rules(node, prefix)
    check_search(cfg.controller, "controller")
    if cfg.metrics.final_window_s > cfg.sim.T:
        raise ConfigError("metrics.final_window_s", cfg.metrics.final_window_s, f"must be <= sim.T = {cfg.sim.T}")
    check_specs(cfg)
    if cfg.montecarlo is not None and cfg.sim.crosscheck is not None:
        raise ConfigError("sim.crosscheck", cfg.sim.crosscheck, "must be null in a Monte Carlo job (montecarlo is set): "
                          "its rows are not cross-checked")
    return cfg
