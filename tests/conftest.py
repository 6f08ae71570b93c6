"""Shared fixtures; the shared helpers are the package :mod:`tests.support`."""

from __future__ import annotations

import os

import pytest

from flexlab.jobs.run import simulate
from tests.support.configs import paper_config


@pytest.fixture(scope="session")
def paper_outcome():
    """One paper run, shared by the tests that only read it."""
    return simulate.execute(paper_config())


MAX_WORKERS = 4  # many tests start processes of their own (sweeps, a Ray head): more workers only contend


def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject's addopts): one worker per core this process may use, at most :data:`MAX_WORKERS`."""
    return max(1, min(len(os.sched_getaffinity(0)), MAX_WORKERS))
