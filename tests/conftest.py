"""Shared fixtures; the shared helpers are the package :mod:`tests.support`."""

from __future__ import annotations

import os
import subprocess

import pytest

from flexlab.jobs.run import simulate
from tests.support import ROOT
from tests.support.configs import paper_config


@pytest.fixture(scope="session")
def paper_outcome():
    """One paper run, shared by the tests that only read it."""
    return simulate.execute(paper_config())


# The longest files, longest first (a file runs on one worker: --dist loadfile, and --no-loadscope-reorder
# keeps this order): the workers share the short files while these run, instead of one of them ending the
# suite alone.  The clean-clone test runs every README command, the composition test composes every
# experiment with every option, the docs test runs every documented example; a minute or more each.
LONGEST_FIRST = ("test_clean_clone.py", "test_composition.py", "test_docs_examples.py", "test_falsify.py",
                 "test_ray.py", "test_cache.py")
MAX_WORKERS = 4  # many tests start processes of their own (sweeps, a Ray head): more workers only contend


def pytest_collection_modifyitems(config, items):
    """Move :data:`LONGEST_FIRST` to the front in its order (a stable sort: every other test keeps its order)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject's addopts): one worker per core this process may use, at most :data:`MAX_WORKERS`."""
    return max(1, min(len(os.sched_getaffinity(0)), MAX_WORKERS))


def _checkout_status() -> str | None:
    """``git status --porcelain`` of the checkout under test (None outside git)."""
    if not (ROOT / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout


def pytest_sessionstart(session):
    if not hasattr(session.config, "workerinput"):  # the controller (or a run without workers)
        session.config.checkout_before = _checkout_status()


def pytest_sessionfinish(session, exitstatus):
    """The suite fails if it changed the checkout: a test (or a documented command it ran) wrote a tracked
    file or left a file git does not ignore, as a run must never do."""
    before = getattr(session.config, "checkout_before", None)
    after = _checkout_status() if before is not None else None
    if after is not None and after != before:
        changed = sorted(set(after.splitlines()) - set(before.splitlines()))
        session.config.get_terminal_writer().line(f"the tests changed the checkout {ROOT}: {changed}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
