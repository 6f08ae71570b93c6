"""Runtime parameters of a closed loop: every number the loop reads from its config.

A loop is built once per *structure* (which plant, controller, estimator and
reference, how many RBF centres, which [choice]s) and takes its *numbers*
(plant parameters, the nominal model, gains, filter constants, reference
amplitudes, initial weights ...) as one input vector ``p``.  So a sweep over a
gain compiles one library, and a Monte Carlo over plants changes entries of
``p`` only.

:class:`Parameters` hands out a CasADi symbol per config key and remembers its
value; :class:`ParamView` wraps a config dataclass so that controllers and
models read ``c.c1`` exactly as before and get that symbol.  Floats (and lists
of floats) are runtime parameters; strings, integers, booleans and ``None``
are structure and pass through unchanged.  ``symbolic=False`` returns the
numbers themselves: the same construction code then builds the loop with its
values folded in (used to measure the size of the laws an implementer would
write down, claim P6, and to cross-check the parametric build).
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
from typing import Any, Sequence

import casadi as ca
import numpy as np


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_number_list(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and len(value) > 0 and all(_is_number(v) for v in value)


def _is_number_matrix(value: Any) -> bool:
    return (isinstance(value, (list, tuple)) and len(value) > 0 and all(_is_number_list(row) for row in value)
            and len({len(row) for row in value}) == 1)


@functools.lru_cache(maxsize=None)
def _structural_fields(cls: type) -> frozenset[str]:
    """Fields declared as integers (counts, orders, seeds): structure even though they are numbers."""
    return frozenset(f.name for f in dataclasses.fields(cls) if str(f.type).split("[")[0].strip() in ("int", "bool"))


def elements(value) -> list:
    """The entries of a parameter: a CasADi vector's entries, a list's items, or [value] for a scalar."""
    if isinstance(value, (ca.SX, ca.DM, ca.MX)):
        return [value[i] for i in range(value.numel())]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def entry(value, j: int):
    """Entry j of a per-output (per-joint) parameter; a scalar (one entry) serves every output."""
    items = elements(value)
    return items[0] if len(items) == 1 else items[j]


class Parameters:
    """Symbols (or numbers) for runtime parameters, in the order they were asked for."""

    def __init__(self, symbolic: bool = True):
        self.symbolic = symbolic
        self._entries: dict[str, tuple[Any, np.ndarray]] = {}  # key -> (symbol or DM, values (flat))

    def _add(self, key: str, values: np.ndarray, shape: tuple[int, int]):
        if key in self._entries:
            held, old = self._entries[key]
            if old.shape != values.ravel().shape or not np.array_equal(old, values.ravel(order="F")):
                raise ValueError(f"runtime parameter {key!r} asked for twice with different values")
            return held
        flat = np.asarray(values, float).ravel(order="F")
        held = ca.SX.sym(key, *shape) if self.symbolic else ca.DM(np.reshape(flat, shape, order="F"))
        self._entries[key] = (held, flat)
        return held

    def scalar(self, key: str, value: float):
        """A scalar parameter: an SX symbol (symbolic) or the float itself."""
        held = self._add(key, np.array([float(value)]), (1, 1))
        return held if self.symbolic else float(value)

    def vector(self, key: str, values: Sequence[float]):
        """A column parameter (n x 1)."""
        values = np.asarray(values, float).ravel()
        return self._add(key, values, (len(values), 1))

    def matrix(self, key: str, values) -> Any:
        """A matrix parameter (rows x cols), stored column-major."""
        values = np.atleast_2d(np.asarray(values, float))
        return self._add(key, values, values.shape)

    def view(self, node: Any, prefix: str) -> "ParamView":
        """The config dataclass ``node`` with its floats as parameters named ``prefix.field``."""
        return ParamView(self, node, prefix)

    # -- the assembled vector --------------------------------------------------------------------------

    @property
    def names(self) -> list[str]:
        """One name per entry of ``p``: the key, with ``[i]`` for vector entries."""
        out = []
        for key, (_, flat) in self._entries.items():
            out += [key] if flat.size == 1 else [f"{key}[{i}]" for i in range(flat.size)]
        return out

    @property
    def symbols(self) -> ca.SX:
        """p: every symbol, stacked (empty when not symbolic)."""
        if not self.symbolic:
            return ca.SX(0, 1)
        parts = [ca.vec(sym) for sym, _ in self._entries.values()]
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    @property
    def values(self) -> np.ndarray:
        """p0: every value, in the order of :attr:`symbols`."""
        if not self.symbolic or not self._entries:
            return np.zeros(0)
        return np.concatenate([flat for _, flat in self._entries.values()])

    def slices(self) -> dict[str, slice]:
        """Where each key's values sit in ``p``."""
        out, start = {}, 0
        for key, (_, flat) in self._entries.items():
            out[key] = slice(start, start + flat.size)
            start += flat.size
        return out


class ParamView:
    """Attribute access to a config dataclass; floats come back as runtime parameters."""

    def __init__(self, params: Parameters, node: Any, prefix: str):
        object.__setattr__(self, "_params", params)
        object.__setattr__(self, "_node", node)
        object.__setattr__(self, "_prefix", prefix)

    def __getattr__(self, name: str):
        value = getattr(self._node, name)
        key = f"{self._prefix}.{name}"
        if dataclasses.is_dataclass(value):
            return ParamView(self._params, value, key)
        if name in _structural_fields(type(self._node)):
            return value
        if _is_number(value):
            return self._params.scalar(key, value)
        if _is_number_matrix(value):
            return self._params.matrix(key, value)
        if _is_number_list(value):
            return self._params.vector(key, value)
        return value

    def raw(self, name: str) -> Any:
        """The config value itself (a number, not a parameter)."""
        return getattr(self._node, name)

    def item(self, name: str, index: int):
        """Entry ``index`` of a list-of-lists field as a parameter of its own (``prefix.name[index]``)."""
        value = getattr(self._node, name)[index]
        key = f"{self._prefix}.{name}[{index}]"
        return self._params.matrix(key, value) if _is_number_matrix(value) else self._params.vector(key, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("a ParamView is read-only")
