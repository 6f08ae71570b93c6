"""Configs composed the way ``python -m flexlab`` composes them, and small plant models for unit tests."""

from __future__ import annotations

import numpy as np

from flexlab.config import compose, to_typed
from flexlab.config.schema import FlexlabConfig
from flexlab.model.flexible_joint import SingleLink, SingleLinkConfig


def paper_config(*overrides: str) -> FlexlabConfig:
    """The typed paper config with extra overrides."""
    return to_typed(compose(["+experiment=paper", *overrides]))


def plant_rows(loop, rows) -> np.ndarray:
    """The loop's runtime-parameter vectors for true plants given as rows [I, J, K, MgL]."""
    return np.array([loop.with_params(dict(zip(("plant.I", "plant.J", "plant.K", "plant.MgL"), row)))
                     for row in np.atleast_2d(rows)])


def single_link(I=1.0, J=1.0, K=40.0, MgL=5.0):
    """The single-link plant model with these parameters: (plant, its canonical form, its parameters)."""
    plant = SingleLink(SingleLinkConfig(name="test", I=I, J=J, K=K, MgL=MgL))
    return plant, plant.canonical_form(), plant.params(None, nominal=False)
