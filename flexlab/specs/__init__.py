"""Specifications: signal temporal logic formulas over a run's signals and their robustness.

:func:`compile_spec` parses a formula (:mod:`flexlab.specs.syntax`) and binds it to signal names and a
grid step; the :class:`Spec` it returns evaluates the formula's space robustness at t = 0 on one
trajectory or a batch (:mod:`flexlab.specs.monitor`).
"""

from flexlab.specs.monitor import Spec, check, compile_spec
from flexlab.specs.syntax import SpecSyntaxError, parse

__all__ = ["Spec", "SpecSyntaxError", "check", "compile_spec", "parse"]
