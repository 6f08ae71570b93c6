"""Dormand–Prince 5(4) with error control, as one C call per simulation (``c/dopri5.c``).

The method is Hairer & Wanner's ``DOPRI5`` (Solving ODEs I, II.4–5): FSAL, the
error estimate of the embedded 4th-order solution in the RMS norm with weights
``atol + rtol * max(|y_n|, |y_n+1|)``, the PI ("Lund-stabilised") step-size
controller (beta = 0.04, safety 0.9, factor in [0.2, 10]), Hairer's initial
step, and the 4th-order dense output evaluated at every point of the output
grid a step passes (the steps are not cut to hit the grid; only the last step
lands on T).  A step whose error estimate is non-finite (the right-hand side
overflowed inside it) is rejected and retried with a tenth of the step; if
the steps shrink below the rounding of t that way, the run ends ``diverged``
(the right-hand side is non-finite wherever it can go on), otherwise a step
below the rounding of t is a ``failed`` underflow.
Compiled, loaded and judged by :mod:`flexlab.sim.native`.
"""

from __future__ import annotations

from flexlab.registry import register_integrator
from flexlab.sim.native import NativeIntegrator


@register_integrator
class Dopri5(NativeIntegrator):
    """Compiled Dormand–Prince 5(4)."""

    NAME = "dopri5"
    C_FILE = "dopri5.c"
    ENTRY = "flexlab_dopri5"
