"""Registration of the run-level schemas in Hydra's ConfigStore.

``config.yaml`` lists ``flexlab_schema`` first in its defaults and the ``sim``
options list ``sim_schema``, the pattern of Hydra's structured-config tutorial,
so the YAML is merged onto the dataclass and typos fail at composition.  The
schemas of the group options (plant, scenario, observer, controller,
reference) are stored by the registry when their kinds register
(:mod:`flexlab.registry`).
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from flexlab.config.schema import FlexlabConfig, SimConfig


def register() -> None:
    """Store the whole config's schema and the ``sim`` group's (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="flexlab_schema", node=FlexlabConfig)
    cs.store(group="sim", name="sim_schema", node=SimConfig)
