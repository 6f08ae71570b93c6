"""The ``mismatch`` scenario: the true plant is not the design model (docs/model.md §9).

True parameter = the plant option's value × ``scale[name]``; the observer and
the controllers keep the option's values (unless ``plant.nominal`` says
otherwise), so the loop is designed for one plant and runs on another.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Dict

from flexlab.model.scenario import Scenario
from flexlab.registry import register_scenario
from flexlab.registry.rules import ConfigError, apply_rules


@dataclass
class MismatchScenario:
    """True plant ≠ design model: true parameter = the plant option's value × ``scale[name]``.

    The observer and the controllers keep the option's values (unless ``plant.nominal`` says otherwise);
    names are the plant's parameter names (single link: I, J, K, MgL; arm: m, l, lc, I, J, k, g0).
    """

    name: str = "mismatch"
    scale: Dict[str, float] = field(default_factory=dict)


@register_scenario
class Mismatch(Scenario):
    """The simulation integrates the scaled plant; everything that designs from the model keeps the option's."""

    name = "mismatch"
    schema = MismatchScenario

    def true_plant(self, plant_cfg, param_names: tuple[str, ...]):
        """The plant config of the mismatch scenario: true value = the option's value × scale, and the design
        model (``nominal``) keeps the option's value wherever it was null ("equal to the true value")."""
        scenario = self.cfg
        for name, factor in scenario.scale.items():
            if name not in param_names:
                raise ConfigError(f"scenario.scale.{name}", factor, f"must name a parameter of plant "
                                  f"'{plant_cfg.name}': {list(param_names)}")
            if not factor > 0:
                raise ConfigError(f"scenario.scale.{name}", factor, "must be > 0 (true = nominal × scale)")
        nominal = getattr(plant_cfg, "nominal", None)
        if nominal is None:
            raise ConfigError("scenario", scenario.name, f"plant '{plant_cfg.name}' has no design model "
                              "(plant.nominal) to keep while its true parameters change")

        def scaled(value, factor):
            return [v * factor for v in value] if isinstance(value, (list, tuple)) else value * factor

        keep = {n: getattr(plant_cfg, n) for n in scenario.scale if getattr(nominal, n) is None}
        true = {n: scaled(getattr(plant_cfg, n), f) for n, f in scenario.scale.items()}
        out = dataclasses.replace(plant_cfg, **true, nominal=dataclasses.replace(nominal, **keep))
        try:
            apply_rules(out, "plant", list(true))
        except ConfigError as err:
            name = err.key.split(".")[-1]
            raise ConfigError(f"scenario.scale.{name}", scenario.scale[name],
                              f"gives {err.key} = {err.value!r}, which {err.allowed}") from None
        return out
