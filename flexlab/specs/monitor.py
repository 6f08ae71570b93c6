"""Space robustness of a specification on sampled trajectories, at t = 0, one or a batch at a time.

The discrete-time quantitative semantics on the output grid t_k = k dt (docs/claims.md, "Specifications"):
a predicate ``left <= right`` has robustness right - left at each sample (``>=``: left - right; ``<`` and
``>`` the same numbers), ``not`` negates, ``and``/``or`` take the min/max, ``implies`` is ``not a or b``,
and ``always[a, b] phi`` at t_k is the min of phi over the grid points t_j in [t_k + a, t_k + b] that
the trajectory has (``eventually``: the max).  A window that runs past the last sample is cut there; a
window left with no sample at all gives the operator's identity, +inf for ``always`` (nothing to
violate) and -inf for ``eventually`` (no witness), so ``always phi`` stays ``not eventually not phi``.

:func:`compile_spec` binds a formula to the signal names a trajectory has and to its grid step; the
:class:`Spec` it returns says which signals it reads (``signals``: the rows of the array it takes, so a
search need compute only those) and evaluates one trajectory (``values`` of shape (signals, samples)) or
a batch ((trajectories, signals, samples)) in numpy.  A nested temporal operator costs O(n) per
trajectory (van Herk / Gil-Werman sliding min and max, vectorised over the batch); the outer one is a
single reduction over its window, and a predicate monotone in one signal (``abs(x) <= c``) is reduced
before the predicate is applied, which gives the same floating-point number (rounding is monotone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence

import numpy as np

from flexlab.specs import syntax as S



class Run(Protocol):
    """What the monitor reads of a simulated run (a :class:`flexlab.sim.result.SimResult`): the grid, the
    integrated states by name and the logged signals.  Stated here so that specs depend on no other part
    of flexlab (the config's validation parses formulas with it)."""

    t: np.ndarray
    states: np.ndarray  # (samples, states)
    state_names: Sequence[str]
    signals: Mapping[str, np.ndarray]

CHUNK_VALUES = 1 << 19  # samples of a batch evaluated at once (4 MiB of float64: a chunk stays in cache)
GRID_SLACK = 1e-9  # a window end within this fraction of dt of a grid point counts it in (rounding of a/dt)
_OPS = {"min": (np.minimum, math.inf), "max": (np.maximum, -math.inf)}


def grid_points(lo: float, hi: float | None, dt: float) -> tuple[int, int | None]:
    """The offsets, in samples, of the first and last grid point in [lo, hi] (None: no end)."""
    first = math.ceil(lo / dt - GRID_SLACK)
    return first, None if hi is None else math.floor(hi / dt + GRID_SLACK)


# -- expressions ---------------------------------------------------------------------------------------------

def _fold(e: S.Expr) -> S.Expr:
    """Sub-expressions without signals replaced by their value (the same IEEE operations numpy would do)."""
    if isinstance(e, (S.Const, S.Var)):
        return e
    if isinstance(e, (S.Abs, S.Neg)):
        arg = _fold(e.arg)
        if isinstance(arg, S.Const):
            return S.Const(abs(arg.value) if isinstance(e, S.Abs) else -arg.value)
        return type(e)(arg)
    left, right = _fold(e.left), _fold(e.right)
    if isinstance(left, S.Const) and isinstance(right, S.Const):
        return S.Const(S.arith(e.op, left.value, right.value))
    return S.Arith(e.op, left, right)


class _Expr:
    """An expression over the rows of the value array: ``at(X, k0, k1)`` is its value at samples k0..k1-1."""

    def __init__(self, e: S.Expr, rows: Mapping[str, int]):
        self.e, self.rows = e, rows

    def at(self, X: np.ndarray, k0: int, k1: int):
        return self._eval(self.e, X, k0, k1)

    def _eval(self, e, X, k0, k1):
        if isinstance(e, S.Const):
            return e.value
        if isinstance(e, S.Var):
            return X[:, self.rows[e.name], k0:k1]
        if isinstance(e, S.Abs):
            return np.abs(self._eval(e.arg, X, k0, k1))
        if isinstance(e, S.Neg):
            return -self._eval(e.arg, X, k0, k1)
        return S.arith(e.op, self._eval(e.left, X, k0, k1), self._eval(e.right, X, k0, k1))


def _chain(e: S.Expr) -> tuple[S.Expr, tuple, bool] | None:
    """``e`` as monotone steps applied to one core sub-expression: (core, steps, increasing), steps from the
    core outwards as (kind, constant); None if ``e`` is not of that form (or is constant)."""
    steps, increasing = [], True
    while True:
        if isinstance(e, S.Neg):
            steps.append(("neg", 0.0))
            increasing, e = not increasing, e.arg
        elif isinstance(e, S.Arith) and isinstance(e.right, S.Const) and not isinstance(e.left, S.Const):
            c = e.right.value
            if e.op in "*/" and c == 0:
                return None
            if e.op in "*/" and c < 0:
                increasing = not increasing
            steps.append(({"+": "add", "-": "sub", "*": "mul", "/": "div"}[e.op], c))
            e = e.left
        elif isinstance(e, S.Arith) and isinstance(e.left, S.Const) and not isinstance(e.right, S.Const):
            c = e.left.value
            if e.op == "/" or (e.op == "*" and c == 0):
                return None
            if e.op == "-" or (e.op == "*" and c < 0):
                increasing = not increasing
            steps.append(({"+": "add", "-": "rsub", "*": "mul"}[e.op], c))
            e = e.right
        elif isinstance(e, S.Const):
            return None
        else:
            return e, tuple(reversed(steps)), increasing


def _apply(steps, consts, v):
    """The steps of a chain applied to the reduced core value(s) ``v``; ``consts``: one constant (vector) per step."""
    for (kind, _), c in zip(steps, consts):
        v = -v if kind == "neg" else v + c if kind == "add" else v - c if kind == "sub" else \
            c - v if kind == "rsub" else v * c if kind == "mul" else v / c
    return v


# -- formulas ------------------------------------------------------------------------------------------------

class _Node:
    def signal(self, X: np.ndarray, k0: int, k1: int) -> np.ndarray:
        """Robustness at samples k0..k1-1 (k1 <= samples), shape (trajectories, k1 - k0)."""
        raise NotImplementedError

    def point(self, X: np.ndarray, k: int) -> np.ndarray:
        """Robustness at sample k, shape (trajectories,)."""
        return self.signal(X, k, k + 1)[:, 0]


class _Predicate(_Node):
    def __init__(self, p: S.Predicate, rows: Mapping[str, int]):
        left, right = (p.right, p.left) if p.op in (">=", ">") else (p.left, p.right)
        self.margin = _fold(S.Arith("-", right, left))
        self.expr = _Expr(self.margin, rows)

    def signal(self, X, k0, k1):
        return np.broadcast_to(np.asarray(self.expr.at(X, k0, k1), float), (X.shape[0], k1 - k0))


class _Negation(_Node):
    def __init__(self, arg: _Node):
        self.arg = arg

    def signal(self, X, k0, k1):
        return -self.arg.signal(X, k0, k1)

    def point(self, X, k):
        return -self.arg.point(X, k)


class _Junction(_Node):
    """``and`` (min) / ``or`` (max) of its arguments."""

    def __init__(self, kind: str, args: list[_Node]):
        self.kind, self.args = kind, args
        self.op = _OPS[kind][0]

    def signal(self, X, k0, k1):
        return self.op.reduce([a.signal(X, k0, k1) for a in self.args])

    def point(self, X, k):
        return self.op.reduce([a.point(X, k) for a in self.args])


@dataclass
class _Group:
    """Predicates of one window reduced before they are applied: the same core kind, steps and direction.

    The core is a signal (``var``) or its abs (``abs``), one row of the value array per predicate, reduced
    together; or any other expression (``expr``, or its abs: ``absexpr``), one predicate.
    """

    core: str  # "var" | "abs" | "expr" | "absexpr"
    steps: tuple
    increasing: bool
    rows: list = field(default_factory=list)
    consts: list = field(default_factory=list)  # per predicate, one constant per step
    expr: _Expr | None = None
    arrays: list = field(default_factory=list)  # per step, the constants of every predicate (set by freeze)
    index: slice | list = field(default_factory=list)  # the rows, as a slice when consecutive (set by freeze)

    def freeze(self) -> "_Group":
        """Constants as arrays, and the rows as a slice when they are consecutive (a view, not a copy)."""
        self.arrays = [np.array(c) for c in zip(*self.consts)]
        first = self.rows[0] if self.rows else 0
        self.index = slice(first, first + len(self.rows)) if self.rows == list(range(first, first + len(self.rows))) \
            else self.rows
        return self

    def reduce(self, X: np.ndarray, lo: int, hi: int, kind: str) -> np.ndarray:
        """Each predicate's min (kind "min") or max over samples lo..hi-1: shape (trajectories, predicates)."""
        if self.expr is None:
            window = X[:, self.index, lo:hi]
        else:
            window = np.asarray(self.expr.at(X, lo, hi))[:, None, :]
        low = (kind == "min") == self.increasing  # the core's min gives the predicate's min
        if self.core in ("var", "expr"):
            v = window.min(axis=-1) if low else window.max(axis=-1)
        else:  # |x|: its max is max(max x, -min x) without taking |x| of every sample
            v = np.abs(window).min(axis=-1) if low else np.maximum(window.max(axis=-1), -window.min(axis=-1))
        return _apply(self.steps, self.arrays, v)


class _Window(_Node):
    """``always`` (min) / ``eventually`` (max) over [a, b] on the grid, as sample offsets [first, last]."""

    def __init__(self, kind: str, first: int, last: int | None, arg: _Node, rows: Mapping[str, int]):
        self.kind, self.first, self.last, self.arg = kind, first, last, arg
        self.op, self.identity = _OPS[kind]
        self.groups, self.rest = self._grouped(arg, rows)

    def _grouped(self, arg: _Node, rows) -> tuple[list[_Group], list[_Node]]:
        """The window's argument split into predicates reduced before they are applied, and the rest."""
        args = arg.args if isinstance(arg, _Junction) and arg.kind == self.kind else [arg]
        groups: dict[tuple, _Group] = {}
        rest = []
        for i, a in enumerate(args):
            chain = _chain(a.margin) if isinstance(a, _Predicate) else None
            if chain is None:
                rest.append(a)
                continue
            core, steps, increasing = chain
            inner = core.arg if isinstance(core, S.Abs) else core
            kind = ("abs" if isinstance(core, S.Abs) else "var") if isinstance(inner, S.Var) else \
                ("absexpr" if isinstance(core, S.Abs) else "expr")
            key = (kind, tuple(s for s, _ in steps), increasing, i if kind.endswith("expr") else None)
            group = groups.setdefault(key, _Group(kind, steps, increasing))
            group.consts.append([c for _, c in steps])
            if kind.endswith("expr"):
                group.expr = _Expr(inner, rows)
            else:
                group.rows.append(rows[inner.name])
        return [g.freeze() for g in groups.values()], rest

    def _span(self, n: int, k0: int, k1: int) -> tuple[int, int]:
        """The samples the argument is needed at for the window of samples k0..k1-1."""
        lo = k0 + self.first
        return lo, n if self.last is None else min(n, k1 - 1 + self.last + 1)

    def point(self, X, k):
        lo, hi = self._span(X.shape[2], k, k + 1)
        if lo >= hi:
            return np.full(X.shape[0], self.identity)
        parts = [g.reduce(X, lo, hi, self.kind) for g in self.groups]
        parts = [p.min(axis=1) if self.kind == "min" else p.max(axis=1) for p in parts]
        parts += [self.op.reduce(a.signal(X, lo, hi), axis=1) for a in self.rest]
        return self.op.reduce(parts)

    def signal(self, X, k0, k1):
        lo, hi = self._span(X.shape[2], k0, k1)
        if lo >= hi:
            return np.full((X.shape[0], k1 - k0), self.identity)
        width = None if self.last is None else self.last - self.first + 1
        return _slide(np.ascontiguousarray(self.arg.signal(X, lo, hi)), width, k1 - k0, self.kind)


def _slide(x: np.ndarray, width: int | None, count: int, kind: str) -> np.ndarray:
    """out[:, j] = min (kind "min") or max of x[:, j : j + width] for j < count, cut at the end of x, the
    identity where nothing is left; width None: to the end.  O(samples) per row (van Herk / Gil-Werman:
    block prefix and suffix reductions, one comparison per output)."""
    op, identity = _OPS[kind]
    rows, m = x.shape
    out = np.full((rows, count), identity)
    if width is None or width >= m:  # every window reaches the end of x
        k = min(m, count)
        out[:, :k] = op.accumulate(x[:, ::-1], axis=1)[:, ::-1][:, :k]
        return out
    blocks = -(-(count + width - 1) // width)
    padded = np.full((rows, blocks * width), identity)
    k = min(m, blocks * width)
    padded[:, :k] = x[:, :k]
    padded = padded.reshape(rows, blocks, width)
    prefix = op.accumulate(padded, axis=2).reshape(rows, -1)
    suffix = op.accumulate(padded[:, :, ::-1], axis=2)[:, :, ::-1].reshape(rows, -1)
    return op(suffix[:, :count], prefix[:, width - 1:width - 1 + count])


# -- the compiled specification ------------------------------------------------------------------------------

def _horizon(f: S.Formula) -> float:
    """The latest time after t that the robustness at t reads (inf: to the end of the run)."""
    if isinstance(f, S.Predicate):
        return 0.0
    if isinstance(f, S.Not):
        return _horizon(f.arg)
    if isinstance(f, S.Temporal):
        return math.inf if f.hi is None else f.hi + _horizon(f.arg)
    if isinstance(f, S.Implies):
        return max(_horizon(f.left), _horizon(f.right))
    return max(_horizon(a) for a in f.args)


@dataclass(frozen=True)
class Spec:
    """A formula bound to named signals on a grid of step ``dt``: its robustness at t = 0 on trajectories.

    ``signals``: the names the formula reads, in the order of the rows of the arrays :meth:`robustness`
    takes; ``horizon_s``: the latest time the robustness at 0 reads (inf: the whole run).
    """

    text: str
    formula: S.Formula
    signals: tuple[str, ...]
    dt: float
    horizon_s: float
    root: _Node

    def robustness(self, values, n_valid=None):
        """Robustness at t = 0 of one trajectory (``values``: (signals, samples)) -> float, or of a batch
        ((trajectories, signals, samples)) -> (trajectories,) array; ``values`` may also be a mapping
        name -> samples (or -> (trajectories, samples)).  ``n_valid``: samples each trajectory of a batch
        has (the rest of its row is ignored: the trajectory ends there, e.g. it diverged)."""
        if not isinstance(values, np.ndarray) and isinstance(values, Mapping):
            if not self.signals:
                raise ValueError(f"{self.text!r} reads no signal: give its samples as an array (0, samples)")
            values = np.stack([np.asarray(values[name], float) for name in self.signals], axis=-2)
        X = np.asarray(values, float)
        single = X.ndim == 2
        X = X[None] if single else X
        if X.ndim != 3 or X.shape[1] != len(self.signals) or X.shape[2] < 1:
            raise ValueError(f"values must have shape ([trajectories,] {len(self.signals)} signals "
                             f"{list(self.signals)}, samples >= 1), got {np.shape(values)}")
        lengths = None if n_valid is None else np.broadcast_to(np.asarray(n_valid, int), (X.shape[0],))
        step = max(1, CHUNK_VALUES // (X.shape[1] * X.shape[2] or 1))
        if X.shape[0] <= step:
            rho = self._batch(X, lengths)
        else:  # a chunk's second pass (min after max) reads it from cache, not from memory
            rho = np.concatenate([self._batch(X[i:i + step], None if lengths is None else lengths[i:i + step])
                                  for i in range(0, X.shape[0], step)])
        return float(rho[0]) if single else rho

    def _batch(self, X: np.ndarray, n_valid: np.ndarray | None) -> np.ndarray:
        return self.root.point(X, 0) if n_valid is None else self._ragged(X, n_valid)

    def _ragged(self, X: np.ndarray, n_valid: np.ndarray) -> np.ndarray:
        if ((n_valid < 1) | (n_valid > X.shape[2])).any():
            raise ValueError(f"n_valid must be in [1, {X.shape[2]}] (the samples of the array)")
        full = n_valid == X.shape[2]
        rho = np.empty(X.shape[0])
        if full.all():
            return self.root.point(X, 0)
        if full.any():
            rho[full] = self.root.point(X[full], 0)
        for i in np.flatnonzero(~full):
            rho[i] = self.root.point(X[i:i + 1, :, :n_valid[i]], 0)[0]
        return rho

    def robustness_of(self, result: Run) -> float:
        """Robustness at t = 0 of a simulated run, reading its states and logged signals by name."""
        if not result.t.size:
            return math.nan
        return self.robustness(self.rows_of(result))

    def rows_of(self, result: Run) -> np.ndarray:
        """The (signals, samples) array of a run: states from its integrated states, the rest from its signals."""
        column = {name: k for k, name in enumerate(result.state_names)}
        X = np.empty((len(self.signals), result.t.size))
        states = [i for i, n in enumerate(self.signals) if n in column]
        if states:  # one gather from the transposed states (a column at a time is strided)
            X[states] = result.states.T[[column[self.signals[i]] for i in states]]
        for i, name in enumerate(self.signals):
            if name not in column:
                X[i] = result.signals[name]
        return X


def _build(f: S.Formula, rows: Mapping[str, int], dt: float) -> _Node:
    if isinstance(f, S.Predicate):
        return _Predicate(f, rows)
    if isinstance(f, S.Not):
        return _Negation(_build(f.arg, rows, dt))
    if isinstance(f, S.And):
        return _Junction("min", [_build(a, rows, dt) for a in f.args])
    if isinstance(f, S.Or):
        return _Junction("max", [_build(a, rows, dt) for a in f.args])
    if isinstance(f, S.Implies):
        return _Junction("max", [_Negation(_build(f.left, rows, dt)), _build(f.right, rows, dt)])
    first, last = grid_points(f.lo, f.hi, dt)
    kind = "min" if f.op == "always" else "max"
    return _Window(kind, first, last, _build(f.arg, rows, dt), rows)


def _check_windows(f, dt: float) -> None:
    if isinstance(f, S.Temporal):
        first, last = grid_points(f.lo, f.hi, dt)
        if last is not None and last < first:
            raise S.SpecSyntaxError(f"interval [{f.lo:g}, {f.hi:g}] holds no point of the {dt:g}-s grid", f.column)
    for child in (getattr(f, "arg", None), getattr(f, "left", None), getattr(f, "right", None),
                  *getattr(f, "args", ())):
        if child is not None and not isinstance(child, (S.Const, S.Var, S.Abs, S.Neg, S.Arith)):
            _check_windows(child, dt)


def check(text: str, dt: float) -> S.Formula:
    """The formula ``text``, checked on a grid of step ``dt`` whatever signals it names (a config's check
    before the loop is built); :class:`flexlab.specs.syntax.SpecSyntaxError` as :func:`compile_spec`."""
    formula = S.parse(text)
    _check_windows(formula, dt)
    return formula


def compile_spec(text: str, signals: Sequence[str], dt: float) -> Spec:
    """Parse ``text`` and bind it to the signal names ``signals`` on a grid of step ``dt`` (seconds).

    Raises :class:`flexlab.specs.syntax.SpecSyntaxError` (one line: what and at which column) for a formula
    that does not parse, names a signal not in ``signals`` (the message lists them) or has a window
    without a grid point.
    """
    formula = S.parse(text)
    known = set(signals)
    for var in S.variables(formula):
        if var.name not in known:
            raise S.SpecSyntaxError(f"unknown signal '{var.name}'", var.column, hint="signals: " + ", ".join(signals))
    _check_windows(formula, dt)
    names = tuple(dict.fromkeys(v.name for v in S.variables(formula)))
    rows = {name: k for k, name in enumerate(names)}
    return Spec(text, formula, names, float(dt), _horizon(formula), _build(formula, rows, dt))
