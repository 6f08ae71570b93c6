"""The system a config describes: which plant, which controller (and estimator), which reference.

:func:`resolve` turns a validated config into the registered plant model and
controller and checks that they fit together before any work starts: the
controller supports the plant, the reference provides the derivatives the
controller needs, options tuned for one plant are not used on another, and
every per-plant list (observer gain and start, mismatch and Monte Carlo
parameters, the operating box) has the plant's size.  Each refusal is one
:class:`~flexlab.registry.rules.ConfigError` naming both sides.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.control.base import LUENBERGER, Controller
from flexlab.model.observer import per_block
from flexlab.model.plant import PlantModel
from flexlab.model.rbf import per_joint_centres
from flexlab.model.reference import make_reference, reference_kind
from flexlab.model.scenario import scenario_kind
from flexlab.registry import CONTROLLERS, PLANTS
from flexlab.registry.rules import ConfigError, apply_rules, numbers


@dataclass(frozen=True)
class System:
    """A config's plant model and controller, checked to fit together (what the closed loop is built from)."""

    cfg: FlexlabConfig
    plant: PlantModel
    controller: Controller

    @property
    def estimator(self) -> str | None:
        """The estimator in the loop, as the controller declares it (``luenberger``, ``eso`` or None)."""
        return self.controller.estimator()


def plant_model(cfg: FlexlabConfig) -> PlantModel:
    """The registered plant model of ``plant.kind``, built from the plant config as the scenario makes it
    the true plant (the mismatch scenario scales its parameters)."""
    cls = PLANTS.lookup(cfg.plant.kind, "plant.kind")
    if type(cfg.plant) is not cls.schema:
        raise ConfigError("plant.kind", cfg.plant.kind, f"the plant option's schema is {type(cfg.plant).__name__}, "
                          f"but kind {cfg.plant.kind!r} needs {cls.schema.__name__}")
    scenario = scenario_kind(cfg)
    return cls(cfg.plant if scenario is None else scenario.true_plant(cfg.plant, cls.param_names))


def _check_tuned_for(key: str, tuned_for: str | None, plant: PlantModel) -> None:
    if tuned_for is not None and tuned_for != plant.name:
        raise ConfigError(key, tuned_for, f"these values are tuned for plant '{tuned_for}', but plant "
                          f"'{plant.name}' is chosen (choose plant={tuned_for}, or another option)")


def _check_observer(cfg: FlexlabConfig, plant: PlantModel) -> None:
    form = plant.canonical_form(cfg.observer.coupling)
    if form is None:
        raise ConfigError("controller", cfg.controller.name, f"uses the Luenberger observer, but plant "
                          f"'{plant.name}' ({plant.kind}) has no canonical form for it")
    for key in ("L", "xhat0"):
        try:
            per_block(getattr(cfg.observer, key), form.blocks, form.block_size, f"observer.{key}")
        except ValueError as err:
            raise ConfigError(f"observer.{key}", getattr(cfg.observer, key), f"{err} for plant '{plant.name}'") from None
    for key in ("box_lower", "box_upper"):
        value = getattr(cfg.claims, key)
        if len(value) not in (form.block_size, len(form.names)):
            raise ConfigError(f"claims.{key}", value, f"must have {form.block_size} entries (one joint's block, "
                              f"used for every joint) or {len(form.names)} for plant '{plant.name}'")
    _check_tuned_for("observer.tuned_for", cfg.observer.tuned_for, plant)


def _check_plant_keys(cfg: FlexlabConfig, plant: PlantModel) -> None:
    if len(cfg.plant.x0) != plant.n_states:
        raise ConfigError("plant.x0", list(cfg.plant.x0), f"must have {plant.n_states} entries (the plant's states "
                          f"{[s.name for s in plant.states]})")
    names = list(plant.param_names)
    if cfg.comparison is not None and not set(cfg.comparison.mismatch_params) <= set(names):
        raise ConfigError("comparison.mismatch_params", list(cfg.comparison.mismatch_params),
                          f"must be parameters of plant '{plant.name}': {names}")
    if cfg.montecarlo is not None:
        if not set(cfg.montecarlo.params) <= set(names):
            raise ConfigError("montecarlo.params", sorted(cfg.montecarlo.params),
                              f"keys must be parameters of plant '{plant.name}': {names}")
        for name, bounds in cfg.montecarlo.params.items():
            for k, value in enumerate(bounds):  # each end of a range must be a valid plant parameter
                try:
                    apply_rules(dataclasses.replace(cfg.plant, **{name: value}), "plant", [name])
                except ConfigError as err:
                    raise ConfigError(f"montecarlo.params.{name}[{k}]", value, err.allowed) from None


def _field(node, dotted: str):
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def _check_per_joint(cfg: FlexlabConfig, plant: PlantModel, cls) -> None:
    """Per-joint settings have one entry or one per joint (output); the RBF centres fit the networks' inputs."""
    n = plant.n_outputs
    checks = [(f"controller.{k}", _field(cfg.controller, k)) for k in cls.per_joint]
    checks += [(f"reference.{k}", getattr(cfg.reference, k)) for k in reference_kind(cfg.reference).per_joint]
    for key, value in checks:
        entries = numbers(value)
        if entries is not None and len(entries) not in (1, n):
            raise ConfigError(key, value, f"has {len(entries)} entries, but plant '{plant.name}' has {n} joint(s): "
                              f"must be one number (every joint) or {n}")
    zhat0 = getattr(cfg.controller, "zhat0", None)
    if zhat0 is not None and len(zhat0) not in (5, 5 * n):
        raise ConfigError("controller.zhat0", list(zhat0), f"must have 5 entries (every joint) or {5 * n}")
    rbf = getattr(cfg.controller, "rbf", None)
    if rbf is not None and rbf.centres is not None:
        sets = rbf.centres if per_joint_centres(rbf.centres) else [rbf.centres]
        dim = 2 * n if cfg.controller.rbf_inputs == "all" else 2
        if len(sets) not in (1, n) or any(len(c) != dim for centres in sets for c in centres):
            raise ConfigError("controller.rbf.centres", rbf.centres, f"must be centres of {dim} coordinates "
                              f"(rbf_inputs = {cfg.controller.rbf_inputs}), shared or one list per joint ({n})")


def resolve(cfg: FlexlabConfig) -> System:
    """The plant model and controller of ``cfg``, checked to fit together (ConfigError otherwise)."""
    plant = plant_model(cfg)
    _check_plant_keys(cfg, plant)
    cls = CONTROLLERS.for_schema(cfg.controller)
    reason = cls.supports(plant)
    if reason:
        raise ConfigError("controller", cfg.controller.name,
                          f"controller '{cls.name}' does not support plant '{plant.name}' ({plant.kind}): {reason}")
    _check_per_joint(cfg, plant, cls)
    controller = cls(cfg.controller)
    _check_tuned_for("controller.tuned_for", getattr(cfg.controller, "tuned_for", None), plant)
    provided = make_reference(cfg.reference, plant.n_outputs).max_order
    if cls.reference_order > provided:
        raise ConfigError("reference.kind", cfg.reference.kind,
                          f"provides yr derivatives up to order {provided}, but controller "
                          f"'{cls.name}' needs order {cls.reference_order}")
    if controller.estimator() == LUENBERGER or cfg.run.mode == "certify":
        _check_observer(cfg, plant)
    return System(cfg, plant, controller)


def operating_box(cfg: FlexlabConfig, plant: PlantModel) -> tuple[np.ndarray, np.ndarray]:
    """The operating box of the canonical coordinates (claims.box_*, one block repeated per joint)."""
    form = plant.canonical_form(cfg.observer.coupling)
    lower, upper = (np.asarray(getattr(cfg.claims, k), float) for k in ("box_lower", "box_upper"))
    reps = len(form.names) // len(lower)
    return np.tile(lower, reps), np.tile(upper, reps)
