"""An integrator from outside flexlab: this module and ``integrator_plugin.c`` beside it, nothing else.

Heun's method with Euler's as its error estimate (second order, error control), compiled with the
loop like flexlab's own drivers.  Importing the module registers it as ``sim.integrator=heun_euler``;
``tests/registry/test_registry.py`` names the module in ``FLEXLAB_PLUGINS`` and runs the paper loop through it.
"""

from __future__ import annotations

from pathlib import Path

from flexlab.registry import register_integrator
from flexlab.sim.native import NativeIntegrator


@register_integrator
class HeunEuler(NativeIntegrator):
    """Compiled Heun–Euler 2(1): two right-hand sides per step, the step cut to land on every output time."""

    NAME = "heun_euler"
    C_FILE = Path(__file__).with_name("integrator_plugin.c")
    ENTRY = "flexlab_heun_euler"
    STEP_FAILED = "the step failed its error test repeatedly"
