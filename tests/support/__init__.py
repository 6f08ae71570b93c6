"""Helpers the tests share, importable as ``tests.support.<module>`` from any test folder.

``ROOT`` is the checkout's top folder (where ``conf/``, ``docs/`` and ``pyproject.toml`` are); the
modules: :mod:`~tests.support.configs` (configs composed as the command line composes them, small
plant models), :mod:`~tests.support.cli` and :mod:`~tests.support.sweep` (``python -m flexlab`` in a
subprocess), :mod:`~tests.support.clone` (a fresh clone of the checkout),
:mod:`~tests.support.processes` (jobs stopped at named stages, process trees), and two plugins
registered from outside flexlab (:mod:`~tests.support.extension_plugin`,
:mod:`~tests.support.linear_plugin`).
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
