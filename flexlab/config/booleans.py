"""Booleans accept only booleans: ``run.figures=2`` or ``scenario.delay=yes`` is refused, naming the key.

OmegaConf converts what it is given into a ``bool`` field: any integer (``2`` is true), and the strings
``yes``/``no``/``on``/``off``/``y``/``n``/``1``/``0``.  A typo then runs as the opposite of what was meant
(``scenario.delay=2`` ran with a delay), so flexlab narrows the conversion, for every config it composes:
a ``bool`` field takes ``true`` or ``false`` (the booleans of YAML and of Hydra's command line; their
spellings as text, which an interpolation such as ``${oc.env:...}`` yields); anything else fails at
composition with ``<key>: Value '2' is not a boolean: must be true or false``.
"""

from __future__ import annotations

from typing import Any

from omegaconf import ValidationError
from omegaconf.nodes import BooleanNode

_TEXT = {"true": True, "false": False}


def _strict(self: BooleanNode, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in _TEXT:
        return _TEXT[value.strip().lower()]
    raise ValidationError("Value '$VALUE' is not a boolean: must be true or false")


def install() -> None:
    """Make every ``bool`` node of OmegaConf accept only booleans (idempotent)."""
    BooleanNode._validate_and_convert_impl = _strict
