"""Shared fixtures; the shared helpers are the package :mod:`tests.support`."""

from __future__ import annotations

import pytest

from flexlab.jobs.run import simulate
from tests.support.configs import paper_config


@pytest.fixture(scope="session")
def paper_outcome():
    """One paper run, shared by the tests that only read it."""
    return simulate.execute(paper_config())
