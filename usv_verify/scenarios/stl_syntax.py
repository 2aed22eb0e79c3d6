"""The formula language of ``[[requirement]]`` tables: a parser into a frozen AST.

A requirement states a property of one closed-loop run in signal temporal logic (STL) over the
named signals of :data:`SIGNALS`. The monitor that computes its quantitative robustness lives in
:mod:`usv_verify.analyses.stl`; this module is only the syntax, so that the scenario loader
(layer 3) can reject a bad formula when the file is read.

Grammar (keywords are lower case; unary operators bind tighter than binary ones, so write
``always (a and b)``, not ``always a and b``)::

    formula    := implication
    implication:= disjunction ["implies" implication]          # right-associative
    disjunction:= conjunction {"or" conjunction}
    conjunction:= until {"and" until}
    until      := unary {"until" [interval] unary}             # left-associative
    unary      := "not" unary
                | ("always" | "eventually") [interval] unary
                | comparison
                | "(" formula ")"
    interval   := "[" number "," number "]"                     # seconds, 0 <= a <= b
    comparison := expr (">=" | "<=" | ">" | "<") expr
    expr       := term {("+" | "-") term}
    term       := factor {("*" | "/") factor}                   # affine: one side of "*" a constant,
    factor     := "-" factor | number | signal                  #   "/" only by a nonzero constant
                | "abs" "(" expr ")" | "(" expr ")"

Numbers are decimal (``1``, ``0.5``, ``.5``, ``1e-3``). ``always`` / ``eventually`` / ``until``
without an interval range over the rest of the trace (to the horizon). Every error is an
:class:`StlSyntaxError` naming the 1-based column and what was expected there.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from typing import Union

from usv_verify.errors import InvalidParameter

__all__ = [
    "SIGNALS", "SIGNAL_DOC", "StlSyntaxError", "Const", "Signal", "Neg", "Abs", "Add", "Mul", "Expr",
    "Compare", "Not", "And", "Or", "Implies", "Always", "Eventually", "Until", "Formula", "parse",
    "signals_of", "reach", "intervals_of", "to_text", "sample_bounds",
]

_REL = 1e-9

#: the signals a formula may name, with their meaning (units of the library: m, rad, s, N)
SIGNAL_DOC: dict[str, str] = {
    "margin": "signed margin to P_a (m or rad, positive inside)",
    "x": "north position eta_x (m)", "y": "east position eta_y (m)", "phi": "heading (rad)",
    "u": "surge speed (m/s)", "v": "sway speed (m/s)", "r": "yaw rate (rad/s)",
    "e_x": "tracking error eta_x - eta_d,x (m)", "e_y": "tracking error (m)", "e_phi": "tracking error (rad)",
    "psi_x": "position envelope psi_eta,x (m; undefined in human mode)", "psi_y": "position envelope (m)",
    "psi_phi": "heading envelope (rad)",
    "z_eta_x": "transformed position error z_eta,x (while the autonomy is engaged)",
    "z_eta_y": "transformed position error z_eta,y (while engaged)",
    "z_eta_phi": "transformed heading error z_eta,phi (while engaged)",
    "z_V_u": "transformed velocity error z_V,u (while engaged)", "z_V_v": "z_V,v (while engaged)",
    "z_V_r": "z_V,r (while engaged)",
    "tau_u": "autonomy's surge force (N; 0 while it is not engaged)", "tau_v": "autonomy's sway force (N; 0 "
    "while not engaged)", "tau_r": "autonomy's yaw moment (N m; 0 while not engaged)",
    "k": "the switch: 1 human, 0 autonomy",
}
SIGNALS: tuple[str, ...] = tuple(SIGNAL_DOC)

_KEYWORDS = ("always", "eventually", "until", "and", "or", "not", "implies", "abs")
_TOKEN_RE = re.compile(r"""
    (?P<ws>\s+)
  | (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z_0-9]*)
  | (?P<op>>=|<=|>|<|\(|\)|\[|\]|,|\+|-|\*|/)
""", re.VERBOSE)


class StlSyntaxError(InvalidParameter):
    """A formula that cannot be read: ``column`` (1-based), ``expected`` (in words), ``found``."""

    def __init__(self, text: str, column: int, expected: str, found: str) -> None:
        self.text, self.column, self.expected, self.found = text, column, expected, found
        super().__init__("stl", text, f"column {column}: expected {expected}, found {found}")
        self.args = (f"column {column}: expected {expected}, found {found}",)

    def __str__(self) -> str:
        return self.args[0]


# -- the AST -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Const:
    value: float


@dataclass(frozen=True)
class Signal:
    name: str


@dataclass(frozen=True)
class Neg:
    arg: "Expr"


@dataclass(frozen=True)
class Abs:
    arg: "Expr"


@dataclass(frozen=True)
class Add:
    """``left + sign * right`` (``sign`` is +1 or -1)."""

    left: "Expr"
    right: "Expr"
    sign: int = 1


@dataclass(frozen=True)
class Mul:
    """``factor * arg`` with a constant ``factor`` (a division is a multiplication by the reciprocal)."""

    factor: float
    arg: "Expr"


Expr = Union[Const, Signal, Neg, Abs, Add, Mul]


@dataclass(frozen=True)
class Compare:
    """``left op right`` with ``op`` one of ``>=``, ``<=``, ``>``, ``<``."""

    left: Expr
    op: str
    right: Expr


@dataclass(frozen=True)
class Not:
    arg: "Formula"


@dataclass(frozen=True)
class And:
    left: "Formula"
    right: "Formula"


@dataclass(frozen=True)
class Or:
    left: "Formula"
    right: "Formula"


@dataclass(frozen=True)
class Implies:
    left: "Formula"
    right: "Formula"


@dataclass(frozen=True)
class Always:
    """``always[lo, hi] arg``; ``hi`` is None for the unbounded ``always`` (to the horizon, ``lo`` 0)."""

    arg: "Formula"
    lo: float = 0.0
    hi: float | None = None


@dataclass(frozen=True)
class Eventually:
    arg: "Formula"
    lo: float = 0.0
    hi: float | None = None


@dataclass(frozen=True)
class Until:
    left: "Formula"
    right: "Formula"
    lo: float = 0.0
    hi: float | None = None


Formula = Union[Compare, Not, And, Or, Implies, Always, Eventually, Until]


# -- the parser ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Tok:
    kind: str  # "num", "name", "kw", "op", "end"
    text: str
    col: int  # 1-based


def _tokens(text: str) -> list[_Tok]:
    out, pos = [], 0
    while pos < len(text):
        m = _TOKEN_RE.match(text, pos)
        if m is None:
            raise StlSyntaxError(text, pos + 1, "a signal, a number, an operator or a keyword",
                                 f"the character {text[pos]!r}")
        kind = m.lastgroup
        if kind != "ws":
            word = m.group()
            if kind == "name" and word in _KEYWORDS:
                kind = "kw"
            out.append(_Tok(kind, word, pos + 1))
        pos = m.end()
    out.append(_Tok("end", "", len(text) + 1))
    return out


def _describe(tok: _Tok) -> str:
    return "the end of the formula" if tok.kind == "end" else repr(tok.text)


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.toks = _tokens(text)
        self.i = 0

    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def fail(self, expected: str, tok: _Tok | None = None):
        tok = self.tok if tok is None else tok
        raise StlSyntaxError(self.text, tok.col, expected, _describe(tok))

    def accept(self, kind: str, text: str | None = None) -> _Tok | None:
        t = self.tok
        if t.kind == kind and (text is None or t.text == text):
            self.i += 1
            return t
        return None

    def expect(self, kind: str, text: str, expected: str) -> _Tok:
        t = self.accept(kind, text)
        if t is None:
            self.fail(expected)
        return t

    # formulas
    def formula(self) -> Formula:
        left = self.disjunction()
        if self.accept("kw", "implies"):
            return Implies(left, self.formula())
        return left

    def disjunction(self) -> Formula:
        left = self.conjunction()
        while self.accept("kw", "or"):
            left = Or(left, self.conjunction())
        return left

    def conjunction(self) -> Formula:
        left = self.until()
        while self.accept("kw", "and"):
            left = And(left, self.until())
        return left

    def until(self) -> Formula:
        left = self.unary()
        while self.accept("kw", "until"):
            lo, hi = self.interval()
            left = Until(left, self.unary(), lo, hi)
        return left

    def unary(self) -> Formula:
        if self.accept("kw", "not"):
            return Not(self.unary())
        t = self.tok
        if t.kind == "kw" and t.text in ("always", "eventually"):
            self.i += 1
            lo, hi = self.interval()
            arg = self.unary()
            return Always(arg, lo, hi) if t.text == "always" else Eventually(arg, lo, hi)
        if t.kind == "op" and t.text == "(":
            # "(" opens either a sub-formula or an arithmetic group of a comparison: try the comparison
            start = self.i
            try:
                return self.comparison()
            except StlSyntaxError as as_comparison:
                self.i = start
                self.i += 1
                try:
                    inner = self.formula()
                    self.expect("op", ")", "')' closing the '(' at column "
                                f"{t.col}, or 'and', 'or', 'implies', 'until'")
                except StlSyntaxError as as_formula:
                    # report whichever reading got further into the text
                    raise as_formula if as_formula.column >= as_comparison.column else as_comparison
                return inner
        starts_expr = t.kind in ("num", "name") or (t.kind == "op" and t.text == "-") or \
            (t.kind == "kw" and t.text == "abs")
        if not starts_expr:
            self.fail("a formula: a comparison (signal >= number, ...), not, always, eventually or '('")
        return self.comparison()

    def interval(self) -> tuple[float, float | None]:
        open_ = self.accept("op", "[")
        if open_ is None:
            return 0.0, None
        lo_tok = self.tok
        lo = self.number("the interval's lower bound (seconds, a number >= 0)")
        self.expect("op", ",", "',' between the interval's bounds")
        hi_tok = self.tok
        hi = self.number("the interval's upper bound (seconds, a number)")
        self.expect("op", "]", "']' closing the interval")
        if lo < 0:
            self.fail("a lower bound >= 0", lo_tok)
        if hi < lo:
            raise StlSyntaxError(self.text, hi_tok.col, f"an upper bound >= the lower bound {lo:g}",
                                 repr(hi_tok.text))
        return lo, hi

    def number(self, expected: str) -> float:
        t = self.tok
        sign = 1.0
        if t.kind == "op" and t.text == "-":
            self.i += 1
            sign = -1.0
        n = self.accept("num")
        if n is None:
            self.fail(expected)
        value = sign * float(n.text)
        if not math.isfinite(value):
            self.fail("a finite number", n)
        return value

    def comparison(self) -> Compare:
        left = self.expr()
        t = self.tok
        if t.kind == "op" and t.text in (">=", "<=", ">", "<"):
            self.i += 1
            return Compare(left, t.text, self.expr())
        self.fail("a comparison operator (>=, <=, >, <) or an arithmetic operator (+, -, *, /)")

    # arithmetic
    def expr(self) -> Expr:
        left = self.term()
        while True:
            t = self.tok
            if t.kind == "op" and t.text in ("+", "-"):
                self.i += 1
                left = Add(left, self.term(), 1 if t.text == "+" else -1)
            else:
                return left

    def term(self) -> Expr:
        left = self.factor()
        while True:
            t = self.tok
            if t.kind != "op" or t.text not in ("*", "/"):
                return left
            self.i += 1
            rtok = self.tok
            right = self.factor()
            if t.text == "/":
                if not isinstance(right, Const):
                    self.fail("a constant divisor (division by a signal is not affine)", rtok)
                if right.value == 0.0:
                    self.fail("a nonzero divisor", rtok)
                left = _scale(left, 1.0 / right.value)
            elif isinstance(left, Const):
                left = _scale(right, left.value)
            elif isinstance(right, Const):
                left = _scale(left, right.value)
            else:
                self.fail("a constant factor (a product of two signals is not affine)", rtok)

    def factor(self) -> Expr:
        t = self.tok
        if t.kind == "op" and t.text == "-":
            self.i += 1
            arg = self.factor()
            return Const(-arg.value) if isinstance(arg, Const) else Neg(arg)
        if t.kind == "num":
            self.i += 1
            value = float(t.text)
            if not math.isfinite(value):
                self.fail("a finite number", t)
            return Const(value)
        if t.kind == "name":
            if t.text not in SIGNAL_DOC:
                close = difflib.get_close_matches(t.text, SIGNALS, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise StlSyntaxError(self.text, t.col, f"a signal, one of {', '.join(SIGNALS)}{hint}",
                                     f"the unknown signal {t.text!r}")
            self.i += 1
            return Signal(t.text)
        if t.kind == "kw" and t.text == "abs":
            self.i += 1
            open_ = self.expect("op", "(", "'(' after abs")
            arg = self.expr()
            self.expect("op", ")", f"')' closing abs( at column {open_.col}")
            return Abs(arg)
        if t.kind == "op" and t.text == "(":
            self.i += 1
            arg = self.expr()
            self.expect("op", ")", f"')' closing the '(' at column {t.col}")
            return arg
        self.fail("a signal, a number, 'abs(' or '('")


def _scale(e: Expr, c: float) -> Expr:
    if isinstance(e, Const):
        return Const(c * e.value)
    return Mul(c, e)


def parse(text: str) -> Formula:
    """The formula ``text`` as an AST; raises :class:`StlSyntaxError` (column, what was expected)."""
    if not isinstance(text, str):
        raise InvalidParameter("stl", text, "must be a string (an STL formula)")
    p = _Parser(text)
    if p.tok.kind == "end":
        p.fail("a formula")
    f = p.formula()
    if p.tok.kind != "end":
        p.fail("'and', 'or', 'implies', 'until' or the end of the formula")
    return f


def sample_bounds(lo: float, hi: float, period: float) -> tuple[int, int]:
    """The sample offsets ``(a, b)`` of the interval ``[lo, hi]`` (s) at ``period`` (s): the samples
    whose time offset lies inside it. Raises :class:`InvalidParameter` when it holds none."""
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise InvalidParameter("period", period, "must be a finite number > 0 (s)")
    a = int(math.ceil(lo / period - _REL * max(1.0, lo / period)))
    b = int(math.floor(hi / period + _REL * max(1.0, hi / period)))
    if a > b:
        raise InvalidParameter("interval", [lo, hi], f"holds no sample at the sample period {period:g} s "
                               f"(widen it to at least one period)")
    return max(a, 0), b


# -- queries -------------------------------------------------------------------------------------------
def _children(node) -> tuple:
    if isinstance(node, (Const, Signal)):
        return ()
    if isinstance(node, (Neg, Abs, Not, Always, Eventually)):
        return (node.arg,)
    if isinstance(node, Mul):
        return (node.arg,)
    if isinstance(node, (Add, And, Or, Implies, Until)):
        return (node.left, node.right)
    if isinstance(node, Compare):
        return (node.left, node.right)
    raise TypeError(f"not an STL node: {node!r}")


def signals_of(node) -> tuple[str, ...]:
    """The signals a formula reads, in order of first appearance."""
    out: list[str] = []

    def walk(n):
        if isinstance(n, Signal) and n.name not in out:
            out.append(n.name)
        for c in _children(n):
            walk(c)
    walk(node)
    return tuple(out)


def intervals_of(node) -> tuple[tuple[float, float], ...]:
    """The bounded intervals ``(lo, hi)`` of the formula's temporal operators."""
    out = []

    def walk(n):
        if isinstance(n, (Always, Eventually, Until)) and n.hi is not None:
            out.append((n.lo, n.hi))
        for c in _children(n):
            walk(c)
    walk(node)
    return tuple(out)


def reach(node) -> float:
    """Seconds after a sample that the formula's value at that sample depends on (``inf`` when some
    operator is unbounded): beyond the horizon minus the reach, windows are truncated at the trace's end."""
    if isinstance(node, Compare):
        return 0.0
    if isinstance(node, Not):
        return reach(node.arg)
    if isinstance(node, (And, Or, Implies)):
        return max(reach(node.left), reach(node.right))
    if isinstance(node, (Always, Eventually)):
        return math.inf if node.hi is None else node.hi + reach(node.arg)
    if isinstance(node, Until):
        return math.inf if node.hi is None else node.hi + max(reach(node.left), reach(node.right))
    raise TypeError(f"not an STL formula: {node!r}")


def _num(x: float) -> str:
    return repr(float(x)) if not float(x).is_integer() else str(int(x)) if abs(x) < 1e15 else repr(float(x))


def _expr_text(e: Expr) -> str:
    if isinstance(e, Const):
        return _num(e.value) if e.value >= 0 else f"({_num(e.value)})"
    if isinstance(e, Signal):
        return e.name
    if isinstance(e, Neg):
        return f"(-{_expr_text(e.arg)})"
    if isinstance(e, Abs):
        return f"abs({_expr_text(e.arg)})"
    if isinstance(e, Add):
        return f"({_expr_text(e.left)} {'+' if e.sign > 0 else '-'} {_expr_text(e.right)})"
    if isinstance(e, Mul):
        return f"({_num(e.factor) if e.factor >= 0 else f'({_num(e.factor)})'} * {_expr_text(e.arg)})"
    raise TypeError(f"not an STL expression: {e!r}")


def _iv(lo: float, hi: float | None) -> str:
    return "" if hi is None else f"[{_num(lo)},{_num(hi)}]"


def to_text(node) -> str:
    """A fully parenthesised text of the formula that :func:`parse` reads back to the same AST."""
    if isinstance(node, Compare):
        return f"({_expr_text(node.left)} {node.op} {_expr_text(node.right)})"
    if isinstance(node, Not):
        return f"(not {to_text(node.arg)})"
    if isinstance(node, (And, Or, Implies)):
        op = {And: "and", Or: "or", Implies: "implies"}[type(node)]
        return f"({to_text(node.left)} {op} {to_text(node.right)})"
    if isinstance(node, (Always, Eventually)):
        op = "always" if isinstance(node, Always) else "eventually"
        return f"({op}{_iv(node.lo, node.hi)} {to_text(node.arg)})"
    if isinstance(node, Until):
        return f"({to_text(node.left)} until{_iv(node.lo, node.hi)} {to_text(node.right)})"
    raise TypeError(f"not an STL formula: {node!r}")
