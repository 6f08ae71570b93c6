"""The text of a specification -> its syntax tree, or one line saying what is wrong and where.

The fragment of signal temporal logic flexlab monitors (docs/claims.md, "Specifications"):

    formula   := implies
    implies   := or ('implies' implies)?              right-associative
    or        := and ('or' and)*
    and       := unary ('and' unary)*
    unary     := 'not' unary | ('always' | 'eventually') interval? unary | '(' formula ')' | predicate
    interval  := '[' number ',' number ']'           seconds, 0 <= a <= b; none: the whole rest of the run
    predicate := expr ('<=' | '<' | '>=' | '>') expr
    expr      := a sum of terms in signals and numbers, '*' and '/' by constants, 'abs(' expr ')'

Predicates are linear in the signals up to ``abs``: a product needs a constant factor and a quotient a
constant divisor, so every predicate is a bound on a (piecewise-)linear function of the signals.
Positions are 1-based columns of the text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Union


class SpecSyntaxError(ValueError):
    """A formula that does not parse (or names a signal the loop does not have): the message and its column."""

    def __init__(self, message: str, column: int, hint: str = ""):
        self.message, self.column, self.hint = message, column, hint
        super().__init__(f"{message} at column {column}" + (f"; {hint}" if hint else ""))


# -- the tree ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Const:
    """A number in a formula."""
    value: float

    def __str__(self) -> str:
        return repr(float(self.value))


@dataclass(frozen=True)
class Var:
    """A signal named in a formula (a state or a logged signal of the run)."""
    name: str
    column: int = field(default=0, compare=False)  # where the text names it (for an unknown signal's message)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class Abs:
    """abs(arg)."""
    arg: "Expr"

    def __str__(self) -> str:
        return f"abs({self.arg})"


@dataclass(frozen=True)
class Neg:
    """-arg."""
    arg: "Expr"

    def __str__(self) -> str:
        return f"-({self.arg})"


@dataclass(frozen=True)
class Arith:
    """left op right, op one of + - * /."""
    op: str  # + - * /
    left: "Expr"
    right: "Expr"

    def __str__(self) -> str:
        return f"({self.left} {self.op} {self.right})"


Expr = Union[Const, Var, Abs, Neg, Arith]


@dataclass(frozen=True)
class Predicate:
    """``left op right``; its robustness is right - left for <= and <, left - right for >= and >."""

    left: Expr
    op: str
    right: Expr

    def __str__(self) -> str:
        return f"({self.left} {self.op} {self.right})"


@dataclass(frozen=True)
class Not:
    """not arg: robustness negated."""
    arg: "Formula"

    def __str__(self) -> str:
        return f"(not {self.arg})"


@dataclass(frozen=True)
class And:
    """The conjunction of args: the least robustness."""
    args: tuple

    def __str__(self) -> str:
        return "(" + " and ".join(map(str, self.args)) + ")"


@dataclass(frozen=True)
class Or:
    """The disjunction of args: the largest robustness."""
    args: tuple

    def __str__(self) -> str:
        return "(" + " or ".join(map(str, self.args)) + ")"


@dataclass(frozen=True)
class Implies:
    """left implies right, read as (not left) or right."""
    left: "Formula"
    right: "Formula"

    def __str__(self) -> str:
        return f"({self.left} implies {self.right})"


@dataclass(frozen=True)
class Temporal:
    """``always[lo, hi] arg`` (op ``always``) or ``eventually[lo, hi] arg``; hi None: to the end of the run."""

    op: str
    lo: float
    hi: float | None
    arg: "Formula"
    column: int = field(default=0, compare=False)  # where its interval opens (for a window's message)

    def __str__(self) -> str:
        window = "" if self.lo == 0 and self.hi is None else f"[{Const(self.lo)}, {Const(self.hi)}]"
        return f"({self.op}{window} {self.arg})"


Formula = Union[Predicate, Not, And, Or, Implies, Temporal]

# -- tokens --------------------------------------------------------------------------------------------------

KEYWORDS = {"always", "eventually", "and", "or", "not", "implies", "abs"}
COMPARISONS = ("<=", ">=", "<", ">")
_TOKEN = re.compile(r"\s*(?:(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op><=|>=|[<>()\[\],+\-*/]))")


@dataclass(frozen=True)
class Token:
    """One token of a formula: its kind, text and 1-based column (for messages)."""
    kind: str  # number | name | keyword | op | end
    text: str
    column: int


def tokenize(text: str) -> list[Token]:
    """The tokens of ``text``, ending with an ``end`` token; a character that starts no token is a SpecSyntaxError."""
    tokens, pos = [], 0
    while True:
        while pos < len(text) and text[pos].isspace():
            pos += 1
        if pos == len(text):
            return [*tokens, Token("end", "end of formula", pos + 1)]
        m = _TOKEN.match(text, pos)
        if m is None:
            raise SpecSyntaxError(f"unexpected character {text[pos]!r}", pos + 1)
        kind = m.lastgroup
        word, column = m.group(kind), m.start(kind) + 1
        if kind == "name" and word in KEYWORDS:
            kind = "keyword"
        tokens.append(Token(kind, word, column))
        pos = m.end()


# -- the parser ----------------------------------------------------------------------------------------------

class _Parser:
    """Recursive descent over the tokens; a parenthesis that may open a formula or an expression is tried
    as a formula first, and the alternative that got further reports the error."""

    def __init__(self, tokens: list[Token]):
        self.tokens, self.i = tokens, 0

    @property
    def tok(self) -> Token:
        return self.tokens[self.i]

    def _is(self, text: str) -> bool:
        return self.tok.kind in ("op", "keyword") and self.tok.text == text

    def expect(self, text: str) -> Token:
        if not self._is(text):
            raise SpecSyntaxError(f"expected '{text}', found {_said(self.tok)}", self.tok.column)
        tok = self.tok
        self.i += 1
        return tok

    def formula(self) -> Formula:
        left = self.disjunction()
        if self._is("implies"):
            self.i += 1
            return Implies(left, self.formula())
        return left

    def disjunction(self) -> Formula:
        args = [self.conjunction()]
        while self._is("or"):
            self.i += 1
            args.append(self.conjunction())
        return args[0] if len(args) == 1 else Or(tuple(args))

    def conjunction(self) -> Formula:
        args = [self.unary()]
        while self._is("and"):
            self.i += 1
            args.append(self.unary())
        return args[0] if len(args) == 1 else And(tuple(args))

    def unary(self) -> Formula:
        if self._is("not"):
            self.i += 1
            return Not(self.unary())
        if self._is("always") or self._is("eventually"):
            op = self.tok.text
            self.i += 1
            column = self.tok.column
            lo, hi = self.interval() if self._is("[") else (0.0, None)
            return Temporal(op, lo, hi, self.unary(), column)
        if self._is("("):
            return self.parenthesised()
        return self.predicate()

    def parenthesised(self) -> Formula:
        start = self.i
        try:
            self.expect("(")
            inner = self.formula()
            self.expect(")")
            if not (self.tok.kind == "op" and self.tok.text in (*COMPARISONS, "+", "-", "*", "/")):
                return inner
            raise SpecSyntaxError(f"'{self.tok.text}' after a formula in parentheses (only expressions are "
                                  "added or compared)", self.tok.column)
        except SpecSyntaxError as as_formula:
            self.i = start
            try:
                return self.predicate()
            except SpecSyntaxError as as_predicate:
                raise as_formula if as_formula.column > as_predicate.column else as_predicate from None

    def interval(self) -> tuple[float, float]:
        opened = self.expect("[")
        lo = self.number()
        self.expect(",")
        hi = self.number()
        self.expect("]")
        if hi < lo:
            raise SpecSyntaxError(f"interval [{lo:g}, {hi:g}] is empty (its end is before its start)", opened.column)
        return lo, hi

    def number(self) -> float:
        if self.tok.kind != "number":
            raise SpecSyntaxError(f"expected a number of seconds >= 0, found {_said(self.tok)}", self.tok.column)
        value = float(self.tok.text)
        self.i += 1
        return value

    def predicate(self) -> Predicate:
        left = self.expr()
        if not (self.tok.kind == "op" and self.tok.text in COMPARISONS):
            raise SpecSyntaxError(f"expected a comparison ('<=', '<', '>=', '>'), found {_said(self.tok)}",
                                  self.tok.column)
        op = self.tok.text
        self.i += 1
        return Predicate(left, op, self.expr())

    def expr(self) -> Expr:
        left = self.term()
        while self.tok.kind == "op" and self.tok.text in "+-":
            op = self.tok.text
            self.i += 1
            left = Arith(op, left, self.term())
        return left

    def term(self) -> Expr:
        left = self.factor()
        while self.tok.kind == "op" and self.tok.text in "*/":
            tok = self.tok
            self.i += 1
            right = self.factor()
            if tok.text == "*" and _reads_signals(left) and _reads_signals(right):
                raise SpecSyntaxError("'*' multiplies two signals: predicates are linear (a constant times a "
                                      "signal)", tok.column)
            if tok.text == "/" and _reads_signals(right):
                raise SpecSyntaxError("'/' divides by a signal: predicates are linear (divide by a constant)",
                                      tok.column)
            if tok.text == "/" and _constant(right) == 0:
                raise SpecSyntaxError("'/' divides by zero", tok.column)
            left = Arith(tok.text, left, right)
        return left

    def factor(self) -> Expr:
        tok = self.tok
        if tok.kind == "op" and tok.text in "+-":
            self.i += 1
            arg = self.factor()
            return arg if tok.text == "+" else Neg(arg)
        if tok.kind == "number":
            self.i += 1
            return Const(float(tok.text))
        if tok.kind == "name":
            self.i += 1
            return Var(tok.text, tok.column)
        if self._is("abs"):
            self.i += 1
            self.expect("(")
            arg = self.expr()
            self.expect(")")
            return Abs(arg)
        if self._is("("):
            self.i += 1
            inner = self.expr()
            self.expect(")")
            return inner
        raise SpecSyntaxError(f"expected a signal, a number or '(', found {_said(tok)}", tok.column)


def _said(tok: Token) -> str:
    return tok.text if tok.kind == "end" else f"'{tok.text}'"


def _reads_signals(e: Expr) -> bool:
    return bool(variables(e))


def _constant(e: Expr) -> float | None:
    """The value of an expression without signals."""
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Neg):
        v = _constant(e.arg)
        return None if v is None else -v
    if isinstance(e, Abs):
        v = _constant(e.arg)
        return None if v is None else abs(v)
    if isinstance(e, Arith):
        a, b = _constant(e.left), _constant(e.right)
        if a is None or b is None:
            return None
        return arith(e.op, a, b) if e.op != "/" or b else float("nan")
    return None


def arith(op: str, a, b):
    """a op b for op in + - * / (numbers or arrays)."""
    return a + b if op == "+" else a - b if op == "-" else a * b if op == "*" else a / b


def variables(node) -> list[Var]:
    """Every signal the node reads, in the order the text names them (repeats included)."""
    if isinstance(node, Var):
        return [node]
    if isinstance(node, Const):
        return []
    if isinstance(node, (Abs, Neg, Not)):
        return variables(node.arg)
    if isinstance(node, Temporal):
        return variables(node.arg)
    if isinstance(node, (Arith, Predicate, Implies)):
        return variables(node.left) + variables(node.right)
    return [v for arg in node.args for v in variables(arg)]


def parse(text: str) -> Formula:
    """The syntax tree of ``text``; :class:`SpecSyntaxError` (message and column) if it is not a formula."""
    parser = _Parser(tokenize(text))
    tree = parser.formula()
    if parser.tok.kind != "end":
        raise SpecSyntaxError(f"unexpected {_said(parser.tok)} after a complete formula", parser.tok.column)
    return tree
