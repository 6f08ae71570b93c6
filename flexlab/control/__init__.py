"""Controllers: each a registered class that declares itself and builds its law (:mod:`flexlab.control.base`).

Importing this package registers the built-in controllers (NN-DSC,
backstepping, ESO); a user's controller registers itself the same way with
:func:`flexlab.registry.register_controller`.
"""

from flexlab.control import backstepping, eso, nn_dsc  # noqa: F401  (registration)
from flexlab.control.base import Controller, ControllerLaw, EstimatePair, LoopSignals

__all__ = ["Controller", "ControllerLaw", "EstimatePair", "LoopSignals"]
