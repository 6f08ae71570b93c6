"""Registration of the schemas in Hydra's ConfigStore.

A group's YAML option names its schema first in its defaults list
(``- nn_dsc_schema``), the pattern of Hydra's structured-config tutorial, so
the YAML is merged onto the dataclass and typos fail at composition.
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from flexlab.config import schema

GROUP_SCHEMAS = {
    ("sim", "sim_schema"): schema.SimConfig,
    ("scenario", "nominal_schema"): schema.NominalScenario,
    ("scenario", "noise_schema"): schema.NoiseScenario,
    ("scenario", "disturbance_schema"): schema.DisturbanceScenario,
    ("scenario", "saturation_schema"): schema.SaturationScenario,
    ("scenario", "mismatch_schema"): schema.MismatchScenario,
    ("scenario", "sampled_schema"): schema.SampledScenario,
}


def register() -> None:
    """Store the top-level and every group schema (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="flexlab_schema", node=schema.FlexlabConfig)
    for (group, name), node in GROUP_SCHEMAS.items():
        cs.store(group=group, name=name, node=node)
