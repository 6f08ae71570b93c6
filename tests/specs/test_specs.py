"""flexlab.specs: the parser's messages, the monitor against the definition (brute force), hand cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexlab.specs import SpecSyntaxError, compile_spec, parse
from flexlab.specs import syntax as S

NAMES = ("a", "b", "c")
# Hypothesis warns when it prints a large failing formula; the formulas are meant to be large.
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")


# -- the referee: the quantitative semantics as defined, one sample at a time, in plain floats ---------------

def _value(e, row: dict, k: int) -> float:
    if isinstance(e, S.Const):
        return e.value
    if isinstance(e, S.Var):
        return float(row[e.name][k])
    if isinstance(e, S.Abs):
        return abs(_value(e.arg, row, k))
    if isinstance(e, S.Neg):
        return -_value(e.arg, row, k)
    a, b = _value(e.left, row, k), _value(e.right, row, k)
    return a + b if e.op == "+" else a - b if e.op == "-" else a * b if e.op == "*" else a / b


def brute(f, row: dict, dt: float, k: int, n: int, memo: dict | None = None) -> float:
    """rho(f, t_k) on samples t_j = j dt, j < n, straight from the definition (times compared exactly)."""
    memo = {} if memo is None else memo
    if (id(f), k) not in memo:
        memo[id(f), k] = _brute(f, row, dt, k, n, memo)
    return memo[id(f), k]


def _brute(f, row, dt, k, n, memo) -> float:
    def rho(g, j):
        return brute(g, row, dt, j, n, memo)

    if isinstance(f, S.Predicate):
        left, right = _value(f.left, row, k), _value(f.right, row, k)
        return right - left if f.op in ("<=", "<") else left - right
    if isinstance(f, S.Not):
        return -rho(f.arg, k)
    if isinstance(f, S.And):
        return min(rho(a, k) for a in f.args)
    if isinstance(f, S.Or):
        return max(rho(a, k) for a in f.args)
    if isinstance(f, S.Implies):
        return max(-rho(f.left, k), rho(f.right, k))
    hi = math.inf if f.hi is None else f.hi
    values = [rho(f.arg, j) for j in range(n) if k * dt + f.lo <= j * dt <= k * dt + hi]
    if f.op == "always":
        return min(values, default=math.inf)
    return max(values, default=-math.inf)


# -- random formulas over random signals ---------------------------------------------------------------------

DTS = (1.0, 0.5, 0.25)  # binary fractions: the referee's time comparisons are exact
consts = st.integers(-8, 8).map(lambda i: S.Const(abs(i) / 4))
variables = st.sampled_from(NAMES).map(S.Var)


def _expr(children):
    return st.one_of(
        st.builds(S.Abs, children),
        st.builds(S.Neg, children),
        st.builds(lambda e, c, op: S.Arith(op, e, c), children, consts, st.sampled_from("+-*/")),
        st.builds(lambda c, e, op: S.Arith(op, c, e), consts, children, st.sampled_from("+-*")),
        st.builds(lambda x, y, op: S.Arith(op, x, y), children, children, st.sampled_from("+-")))


def _linear(e) -> bool:
    """Products and quotients by non-zero constants only (what the parser admits)."""
    if isinstance(e, (S.Const, S.Var)):
        return True
    if isinstance(e, (S.Abs, S.Neg)):
        return _linear(e.arg)
    ok = _linear(e.left) and _linear(e.right)
    if e.op == "*":
        return ok and not (S.variables(e.left) and S.variables(e.right))
    if e.op == "/":
        return ok and not S.variables(e.right) and S._constant(e.right) != 0
    return ok


exprs = st.recursive(st.one_of(variables, consts), _expr, max_leaves=5).filter(_linear)
predicates = st.builds(S.Predicate, exprs, st.sampled_from(["<=", "<", ">=", ">"]), exprs)
# Windows in samples, in quarters: most ends fall between grid points, and each window holds at least one
# (a window that holds none is refused: test_errors_name_the_position); :func:`scaled` turns them into seconds.
bounds = st.tuples(st.integers(0, 40), st.integers(0, 16)).map(
    lambda p: (p[0] / 4, max(p[0] / 4 + p[1] / 4, math.ceil(p[0] / 4))))


def scaled(f, dt: float):
    """The formula with its windows (drawn in samples) in seconds on a grid of step dt."""
    if isinstance(f, S.Predicate):
        return f
    if isinstance(f, S.Temporal):
        return S.Temporal(f.op, f.lo * dt, None if f.hi is None else f.hi * dt, scaled(f.arg, dt))
    if isinstance(f, S.Not):
        return S.Not(scaled(f.arg, dt))
    if isinstance(f, S.Implies):
        return S.Implies(scaled(f.left, dt), scaled(f.right, dt))
    return type(f)(tuple(scaled(a, dt) for a in f.args))


def _formula(children):
    temporal = st.builds(lambda op, w, unbounded, arg: S.Temporal(op, 0.0, None, arg) if unbounded
                         else S.Temporal(op, w[0], w[1], arg),
                         st.sampled_from(["always", "eventually"]), bounds, st.booleans(), children)
    return st.one_of(st.builds(S.Not, children), st.builds(S.Implies, children, children),
                     st.lists(children, min_size=2, max_size=3).map(lambda a: S.And(tuple(a))),
                     st.lists(children, min_size=2, max_size=3).map(lambda a: S.Or(tuple(a))),
                     temporal, temporal)


formulas = st.recursive(predicates, _formula, max_leaves=6)
samples = st.integers(-6, 6).map(lambda i: i / 2)  # a coarse set: ties between samples are common


@st.composite
def trajectories(draw, batch: int = 1):
    n = draw(st.integers(1, 24))
    return {name: np.array([draw(st.lists(samples, min_size=n, max_size=n)) for _ in range(batch)])
            for name in NAMES}


def _rows(spec, row: dict) -> np.ndarray:
    """The (signals, samples) array a spec takes, from one trajectory's signals by name."""
    return np.array([row[k] for k in spec.signals]).reshape(len(spec.signals), row["a"].size)


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@settings(max_examples=200, deadline=None)
@given(formulas, trajectories(), st.sampled_from(DTS))
def test_robustness_is_the_definition(f, traj, dt):
    """On random formulas, signals, grids and windows (many of them past the end of the run), the
    monitor's robustness at 0 is the brute-force one exactly: the same floating-point number."""
    f = scaled(f, dt)
    spec = compile_spec(str(f), NAMES, dt)
    row = {k: v[0] for k, v in traj.items()}
    n = row["a"].size
    with np.errstate(all="ignore"):
        got = spec.robustness(_rows(spec, row))
    assert _same(got, brute(f, row, dt, 0, n)), (str(f), row)


@settings(max_examples=80, deadline=None)
@given(formulas, trajectories(batch=4), st.sampled_from(DTS), st.lists(st.integers(1, 24), min_size=4, max_size=4))
def test_batch_and_ragged_batch_equal_one_at_a_time(f, traj, dt, lengths):
    """A batch gives each trajectory's own robustness, and n_valid cuts each one where it says."""
    f = scaled(f, dt)
    spec = compile_spec(str(f), NAMES, dt)
    n = traj["a"].shape[1]
    n_valid = [min(n, m) for m in lengths]
    X = np.stack([traj[k] for k in spec.signals], axis=1) if spec.signals else np.zeros((4, 0, n))
    with np.errstate(all="ignore"):
        whole, ragged = spec.robustness(X), spec.robustness(X, n_valid=n_valid)
        for i in range(4):
            row = {k: v[i] for k, v in traj.items()}
            assert _same(whole[i], brute(f, row, dt, 0, n))
            assert _same(ragged[i], brute(f, {k: v[:n_valid[i]] for k, v in row.items()}, dt, 0, n_valid[i]))


@settings(max_examples=100, deadline=None)
@given(formulas)
def test_text_round_trip(f):
    """The text a formula prints parses back to the same formula."""
    assert parse(str(f)) == f


@settings(max_examples=100, deadline=None)
@given(formulas, trajectories(), st.sampled_from(DTS), bounds)
def test_always_is_not_eventually_not(f, traj, dt, window):
    """The empty-window convention keeps the duality: always phi = not eventually not phi, at every window."""
    lo, hi = window[0] * dt, window[1] * dt
    f = scaled(f, dt)
    row = {k: v[0] for k, v in traj.items()}
    a = compile_spec(f"always[{lo}, {hi}] {f}", NAMES, dt)
    e = compile_spec(f"not eventually[{lo}, {hi}] not {f}", NAMES, dt)
    with np.errstate(all="ignore"):
        assert _same(a.robustness(_rows(a, row)), e.robustness(_rows(e, row)))


# -- hand cases -----------------------------------------------------------------------------------------------

def test_hand_cases_on_a_0_01_s_grid():
    t = np.arange(2001) * 0.01
    s1 = 0.1 * np.sin(t) * np.exp(-0.1 * t)
    x1, x3 = np.cos(t), np.sin(2 * t)
    names = ["s1", "x1", "x3", "u"]
    u = np.where(t < 10, 1.0, -2.0)
    rho = lambda text, **sig: compile_spec(text, names, 0.01).robustness(sig)  # noqa: E731
    assert rho("always[15,20] (abs(s1) <= 0.05)", s1=s1) == 0.05 - np.abs(s1[1500:]).max()
    assert rho("s1 <= 0.05", s1=s1) == 0.05  # at t = 0 only
    assert rho("always (u >= -1)", u=u) == -1.0 and rho("always[0, 9.99] (u >= -1)", u=u) == 2.0
    assert rho("eventually (u <= -2)", u=u) == 0.0 and rho("eventually[0, 9.99] (u <= -2)", u=u) == -3.0
    assert rho("always[0, 5] (x1 + 0.5*u <= 3)", x1=x1, u=u) == 3 - (1 + 0.5)
    assert rho("2*x1 - x3 >= 1", x1=x1, x3=x3) == 1.0
    assert rho("always[0,20] (eventually[0,1] (2*x1 - x3 >= 1))", x1=x1, x3=x3) == \
        min((2 * x1 - x3 - 1)[i:i + 101].max() for i in range(2001))
    # a window between grid points takes the points inside it: [0.005, 0.015] holds t = 0.01 only
    assert rho("always[0.005, 0.015] (x1 <= 0)", x1=x1) == -x1[1]
    # implies: not a or b
    assert rho("(u >= 0) implies (x1 >= 2)", u=u, x1=x1) == max(-1.0, 1.0 - 2.0)


def test_empty_windows_and_the_end_of_the_grid():
    """A window cut by the end of the run keeps the samples it has; a window with none gives +inf (always)
    and -inf (eventually); an unbounded one runs to the end."""
    names = ["x"]
    x = np.array([0.0, 1.0, 2.0, 3.0])
    rho = lambda text: compile_spec(text, names, 1.0).robustness({"x": x})  # noqa: E731
    assert rho("always[2, 10] (x <= 10)") == 7.0
    assert rho("always[4, 5] (x <= 0)") == math.inf
    assert rho("eventually[4, 5] (x >= 0)") == -math.inf
    assert rho("always (eventually[1, 1] (x >= 0))") == -math.inf  # the last sample has no next one
    assert rho("always (x >= 0)") == 0.0 and rho("eventually (x >= 0)") == 3.0


def test_what_a_spec_reads():
    spec = compile_spec("always[15, 20] (abs(y - yr) <= 0.05) and eventually (2*x1 >= u)", ["u", "x1", "y", "yr"],
                        0.01)
    assert spec.signals == ("y", "yr", "x1", "u")  # the order the formula names them: the rows it takes
    assert spec.horizon_s == math.inf
    assert compile_spec("always[1, 2] (eventually[0, 0.5] (x1 <= 1))", ["x1"], 0.01).horizon_s == 2.5


@pytest.mark.parametrize("text, message", [
    ("always[15,20] (abs(sl) <= 0.05)", "unknown signal 'sl' at column 20; signals: s1, x1, u"),
    ("always[15,20] (abs(s1) <= 0.05", "expected ')', found end of formula at column 31"),
    ("always[15,20] (abs(s1) <= 0.05))", "unexpected ')' after a complete formula at column 32"),
    ("always[15 20] (s1 <= 1)", "expected ',', found '20' at column 11"),
    ("always[2, 1] (s1 <= 1)", "interval [2, 1] is empty (its end is before its start) at column 7"),
    ("always[0.001, 0.002] (s1 <= 1)", "interval [0.001, 0.002] holds no point of the 0.01-s grid at column 7"),
    ("x1 * u <= 1", "'*' multiplies two signals: predicates are linear (a constant times a signal) at column 4"),
    ("s1 / u <= 1", "'/' divides by a signal: predicates are linear (divide by a constant) at column 4"),
    ("s1 == 1", "unexpected character '=' at column 4"),
    ("always[0,1] (s1 <= 1 and x1)", "expected a comparison ('<=', '<', '>=', '>'), found ')' at column 28"),
    ("", "expected a signal, a number or '(', found end of formula at column 1"),
])
def test_errors_name_the_position(text, message):
    with pytest.raises(SpecSyntaxError) as err:
        compile_spec(text, ["s1", "x1", "u"], 0.01)
    assert str(err.value) == message
    assert "\n" not in str(err.value)


def test_bad_arrays_are_refused():
    spec = compile_spec("always (a <= 1 and b <= 1)", NAMES, 1.0)
    with pytest.raises(ValueError, match="2 signals"):
        spec.robustness(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="n_valid"):
        spec.robustness(np.zeros((2, 2, 5)), n_valid=[0, 5])
