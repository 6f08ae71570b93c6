"""Shared fixtures: configs composed the way ``python -m flexlab`` composes them."""

from __future__ import annotations

import pytest

from flexlab import pipeline
from flexlab.config import compose, to_typed
from flexlab.model.flexible_joint import SingleLink, SingleLinkConfig


def paper_config(*overrides: str):
    """The typed paper config with extra overrides."""
    return to_typed(compose(["+experiment=paper", *overrides]))


def plant_rows(loop, rows):
    """The loop's runtime-parameter vectors for true plants given as rows [I, J, K, MgL]."""
    import numpy as np

    return np.array([loop.with_params(dict(zip(("plant.I", "plant.J", "plant.K", "plant.MgL"), row)))
                     for row in np.atleast_2d(rows)])


def single_link(I=1.0, J=1.0, K=40.0, MgL=5.0):
    """The single-link plant model with these parameters: (plant, its canonical form, its parameters)."""
    plant = SingleLink(SingleLinkConfig(name="test", I=I, J=J, K=K, MgL=MgL))
    return plant, plant.canonical_form(), plant.params(None, nominal=False)


@pytest.fixture(scope="session")
def paper_outcome():
    """One paper run, shared by the tests that only read it."""
    return pipeline.execute(paper_config())
