"""Controllers: each a registered class that declares itself and builds its law (:mod:`flexlab.control.base`).

Each module of this package holds one controller, its config schema and its
validation rules, and registers it with :func:`flexlab.registry.register_controller`
when :func:`flexlab.registry.load_builtins` imports it, exactly as a user's
controller registers itself.
"""

from flexlab.control.base import Controller, ControllerLaw, EstimatePair, LoopSignals

__all__ = ["Controller", "ControllerLaw", "EstimatePair", "LoopSignals"]
