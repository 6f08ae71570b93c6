"""Validation rules of config sections, and the error a broken one raises.

Hydra's schemas catch misspelled keys and wrong types; a rule catches a value
that is well-typed but meaningless (a negative inertia, a filter time constant
of zero, a gain vector of the wrong length).  A rule names one field of one
schema and says what is allowed, so the error names the full key and the
range, e.g. ``plant.K = -1.0 is invalid: must be > 0``.

This module is the bottom of the configuration layers: the registry adds each
kind's rules here when the kind registers (:mod:`flexlab.registry`), the run-level
sections add theirs in :mod:`flexlab.config.validate`, and
:func:`flexlab.config.validate.validate` applies them.  It imports nothing of
flexlab, so every layer may use it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Callable, Sequence


class ConfigError(ValueError):
    """A config value outside its allowed range; the message names the key (one line, exit status 2)."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r} is invalid: {allowed}")


@dataclass(frozen=True)
class Rule:
    """One check on one field: ``ok(value, node)``, or the error says ``allowed``.

    ``field`` may be dotted (``rbf.nodes``) to reach into a nested dataclass; ``node`` is then still
    the schema the rule belongs to.  ``allowed`` may be a function returning the text, for a range
    that is known only once every kind is registered (the integrator names).
    """

    field: str
    ok: Callable[[Any, Any], bool]
    allowed: str | Callable[[], str]

    def value(self, node: Any) -> Any:
        """The value of this rule's (dotted) field in ``node``."""
        return functools.reduce(getattr, self.field.split("."), node)

    def text(self) -> str:
        """What is allowed, as the error message says it."""
        return self.allowed() if callable(self.allowed) else self.allowed


def positive(name: str) -> Rule:
    """``name`` > 0."""
    return Rule(name, lambda v, _: v > 0, "must be > 0")


def nonnegative(name: str) -> Rule:
    """``name`` >= 0."""
    return Rule(name, lambda v, _: v >= 0, "must be >= 0")


def positive_or_null(name: str) -> Rule:
    """``name`` > 0 or null (a design-model value that defaults to the true one)."""
    return Rule(name, lambda v, _: v is None or v > 0, "must be > 0 (or null: same as the true plant)")


def one_of(name: str, options: Sequence[str] | Callable[[], Sequence[str]]) -> Rule:
    """``name`` is one of ``options`` (a list, or a function giving it when the rule is checked)."""
    def choices() -> list:
        return list(options() if callable(options) else options)

    return Rule(name, lambda v, _: v in choices(), lambda: f"must be one of {choices()}")


def length(name: str, n: int) -> Rule:
    """``name`` is a list of ``n`` numbers."""
    return Rule(name, lambda v, _: len(v) == n, f"must be a list of {n} numbers")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def numbers(v: Any) -> list | None:
    """The numbers of a per-joint setting: [v] for a number, the list for a non-empty list of numbers, else None."""
    if _is_number(v):
        return [v]
    if isinstance(v, (list, tuple)) and v and all(_is_number(x) for x in v):
        return list(v)
    return None


def positive_per_joint(name: str) -> Rule:
    """``name`` is a number > 0 or a list of them, one per joint (the count is checked against the plant later)."""
    return Rule(name, lambda v, _: numbers(v) is not None and all(x > 0 for x in numbers(v)),
                "must be a number > 0, or a list of one number > 0 per joint")


def number_per_joint(name: str) -> Rule:
    """``name`` is a number or a list of numbers, one per joint."""
    return Rule(name, lambda v, _: numbers(v) is not None, "must be a number, or a list of one number per joint")


def within(prefix: str, rules: Sequence[Rule]) -> list[Rule]:
    """The ``rules`` of a nested dataclass (the field ``prefix`` of a schema) as rules of the schema itself.

    Each checks ``prefix.<field>`` and hands its ``ok`` the nested node, so a part's rules are written once,
    next to the part, and the kind that holds the part lists them among its own.
    """
    def nested(rule: Rule) -> Rule:
        return Rule(f"{prefix}.{rule.field}",
                    lambda v, node: rule.ok(v, functools.reduce(getattr, prefix.split("."), node)), rule.allowed)

    return [nested(rule) for rule in rules]


RULES: dict[type, list[Rule]] = {}  # schema class -> its rules, in the order they are checked


def add_rules(schema: type, rules: Sequence[Rule]) -> None:
    """Add ``rules`` to those of ``schema`` (checked in the order they were added)."""
    RULES.setdefault(schema, []).extend(rules)


def apply_rules(node: Any, prefix: str, fields: Sequence[str] | None = None) -> None:
    """The rules of ``node``'s class (only those of ``fields`` if given); ConfigError on the first broken one."""
    for rule in RULES.get(type(node), []):
        if fields is not None and rule.field not in fields:
            continue
        value = rule.value(node)
        if not rule.ok(value, node):
            raise ConfigError(f"{prefix}.{rule.field}" if prefix else rule.field, value, rule.text())
