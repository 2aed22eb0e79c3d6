"""The STL requirement language: parser, batch monitor, and its cross-checks.

* the parser: good formulas give the expected AST (precedence, intervals, affine arithmetic) and
  read back from their canonical text; bad ones raise naming the 1-based column and what was expected;
* the monitor against the direct reference implementation (random formulas and traces, bounds that
  are not multiples of the period, traces that stop early, undefined samples);
* the monitor against rtamt's discrete-time offline monitor on 1,000 random (formula, trace) pairs,
  at every sample, to 1e-9;
* the simulator's series mapped onto the signals; planted faults in the monitor are caught.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_verify.analyses import stl
from usv_verify.errors import InvalidParameter
from usv_verify.scenarios.stl_syntax import (
    SIGNALS, Abs, Add, Always, And, Compare, Const, Eventually, Implies, Mul, Neg, Not, Or, Signal, StlSyntaxError,
    Until, intervals_of, parse, reach, sample_bounds, signals_of, to_text,
)

X, Y = Signal("x"), Signal("y")


# -- the parser ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, ast", [
    ("always (margin >= 0)", Always(Compare(Signal("margin"), ">=", Const(0.0)))),
    ("always[0, 2.5] x < 1", Always(Compare(X, "<", Const(1.0)), 0.0, 2.5)),
    ("eventually[1,2] (y > -0.5)", Eventually(Compare(Y, ">", Const(-0.5)), 1.0, 2.0)),
    ("x >= 1 until[0.5, 3] y <= 2", Until(Compare(X, ">=", Const(1.0)), Compare(Y, "<=", Const(2.0)), 0.5, 3.0)),
    ("x >= 1 until y <= 2", Until(Compare(X, ">=", Const(1.0)), Compare(Y, "<=", Const(2.0)))),
    # precedence: not/always bind tightest, then until, and, or, implies (right-associative)
    ("not x > 0 and y > 0 or x < 1 implies y < 1 implies x < 2",
     Implies(Or(And(Not(Compare(X, ">", Const(0.0))), Compare(Y, ">", Const(0.0))), Compare(X, "<", Const(1.0))),
             Implies(Compare(Y, "<", Const(1.0)), Compare(X, "<", Const(2.0))))),
    ("always x > 0 and y > 0", And(Always(Compare(X, ">", Const(0.0))), Compare(Y, ">", Const(0.0)))),
    # "(" opens an arithmetic group or a sub-formula
    ("(x + 1) * 2 >= y", Compare(Mul(2.0, Add(X, Const(1.0))), ">=", Y)),
    ("((x >= 1))", Compare(X, ">=", Const(1.0))),
    ("abs(e_x) <= psi_x - 0.01", Compare(Abs(Signal("e_x")), "<=", Add(Signal("psi_x"), Const(0.01), -1))),
    ("-x / 4 >= .5e1", Compare(Mul(0.25, Neg(X)), ">=", Const(5.0))),
    ("2 * 3 * x >= 1", Compare(Mul(6.0, X), ">=", Const(1.0))),
])
def test_good_formulas_parse_to_their_ast(text, ast):
    assert parse(text) == ast
    assert parse(to_text(ast)) == ast  # the canonical text reads back


@pytest.mark.parametrize("text, column, expected", [
    ("always (margin >= )", 19, "a signal, a number"),
    ("always", 7, "a formula"),
    ("x >= 1 and", 11, "a formula"),
    ("x >= 1 )", 8, "'and', 'or', 'implies', 'until' or the end"),
    ("always[0,1 x >= 0", 12, "']' closing the interval"),
    ("always[2, 1] x >= 0", 11, "an upper bound >= the lower bound 2"),
    ("always[-1, 1] x >= 0", 8, "a lower bound >= 0"),
    ("eventually[0 1] x >= 0", 14, "',' between the interval's bounds"),
    ("x * y >= 0", 5, "a constant factor"),
    ("x / y >= 0", 5, "a constant divisor"),
    ("x / 0 >= 1", 5, "a nonzero divisor"),
    ("(x >= 1", 8, "')' closing the '(' at column 1"),
    ("x ! 1", 3, "a signal, a number, an operator or a keyword"),
    ("x", 2, "a comparison operator"),
    ("abs x >= 1", 5, "'(' after abs"),
    ("", 1, "a formula"),
    ("x >= 1e999", 6, "a finite number"),
])
def test_bad_formulas_name_the_column_and_what_was_expected(text, column, expected):
    with pytest.raises(StlSyntaxError) as err:
        parse(text)
    assert err.value.column == column, str(err.value)
    assert expected in err.value.expected, str(err.value)
    assert str(err.value).startswith(f"column {column}: expected ")
    assert isinstance(err.value, InvalidParameter)


def test_an_unknown_signal_is_named_with_the_valid_ones():
    with pytest.raises(StlSyntaxError) as err:
        parse("always (margn >= 0)")
    msg = str(err.value)
    assert err.value.column == 9 and "'margn'" in msg and "did you mean 'margin'" in msg
    for name in SIGNALS:
        assert name in msg


def test_queries_of_a_formula():
    f = parse("always[0,2] (x >= 0 until[1, 3] eventually[0, 0.5] y >= 1) and k <= 0.5")
    assert signals_of(f) == ("x", "y", "k")
    assert intervals_of(f) == ((0.0, 2.0), (1.0, 3.0), (0.0, 0.5))
    assert reach(f) == pytest.approx(5.5)
    assert reach(parse("eventually x >= 0")) == math.inf


def test_sample_bounds_keep_the_samples_inside_the_interval():
    assert sample_bounds(0.0, 0.3, 0.1) == (0, 3)  # 0.3 / 0.1 = 2.9999999999999996
    assert sample_bounds(0.05, 0.25, 0.1) == (1, 2)  # not multiples: the samples inside
    assert sample_bounds(0.0, 0.001, 0.0025) == (0, 0)
    with pytest.raises(InvalidParameter, match="holds no sample"):
        sample_bounds(0.001, 0.002, 0.0025)


# -- random formulas -------------------------------------------------------------------------------------
def random_expr(rng, depth=0):
    r = rng.uniform()
    if depth >= 2 or r < 0.45:
        return Signal(str(rng.choice(["x", "y"]))) if rng.uniform() < 0.7 else Const(float(np.round(rng.normal(), 3)))
    if r < 0.6:
        return Abs(random_expr(rng, depth + 1))
    if r < 0.75:
        return Mul(float(np.round(rng.normal(), 2)), random_expr(rng, depth + 1))
    if r < 0.85:
        return Neg(random_expr(rng, depth + 1))
    return Add(random_expr(rng, depth + 1), random_expr(rng, depth + 1), int(rng.choice([1, -1])))


def random_interval(rng, period, integer=True):
    if integer:
        a = int(rng.integers(0, 4))
        return float(a * period), float((a + int(rng.integers(0, 4))) * period)
    a = float(np.round(rng.uniform(0, 0.4), 3))
    return a, a + float(np.round(rng.uniform(0.1, 0.5), 3))


def random_formula(rng, depth=0, period=1.0, integer=True):
    r = rng.uniform()
    if depth >= 3 or r < 0.25:
        left = random_expr(rng)
        right = Const(float(np.round(rng.normal(), 3))) if rng.uniform() < 0.6 else random_expr(rng)
        return Compare(left, str(rng.choice([">=", "<=", ">", "<"])), right)
    sub = lambda: random_formula(rng, depth + 1, period, integer)  # noqa: E731
    kind = rng.integers(0, 7)
    if kind == 0:
        return Not(sub())
    if kind in (1, 2, 3):
        return {1: And, 2: Or, 3: Implies}[int(kind)](sub(), sub())
    bounded = rng.uniform() < 0.75
    lo, hi = random_interval(rng, period, integer) if bounded else (0.0, None)
    if kind == 4:
        return Always(sub(), lo, hi)
    if kind == 5:
        return Eventually(sub(), lo, hi)
    return Until(sub(), sub(), lo, hi)


def _same(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    fin = np.isfinite(a) & np.isfinite(b)
    if not np.array_equal(a[~fin & ~np.isnan(a)], b[~fin & ~np.isnan(b)]):
        return False
    return bool(np.all(np.abs(a[fin] - b[fin]) <= tol * np.maximum(1.0, np.abs(a[fin]))))


def crosscheck_reference(n_formulas: int, seed: int) -> list:
    """Mismatches between the batch monitor and the reference implementation."""
    rng = np.random.default_rng(seed)
    bad = []
    for k in range(n_formulas):
        integer = k % 2 == 0
        period = 1.0 if integer else 0.1
        f = random_formula(rng, period=period, integer=integer)
        B, N = 3, int(rng.integers(1, 25))
        sig = {"x": rng.normal(size=(B, N)), "y": rng.normal(size=(B, N))}
        if k % 3 == 0:  # undefined samples
            sig["x"][rng.uniform(size=(B, N)) < 0.05] = np.nan
        length = rng.integers(0, N + 1, size=B) if k % 4 == 0 else None
        got = stl.robustness(f, sig, period, length)
        for b in range(B):
            n = N if length is None else int(length[b])
            want = stl.reference_robustness(f, {s: v[b, :n] for s, v in sig.items()}, period) if n else np.zeros(0)
            if not _same(got[b, :n], want):
                bad.append((to_text(f), b, n))
            if length is not None and not np.all(np.isnan(got[b, n:])):
                bad.append((to_text(f), b, "beyond the trace not NaN"))
    return bad


def test_the_monitor_equals_the_reference_implementation():
    assert crosscheck_reference(400, seed=11) == []


def test_known_values_by_hand():
    x = np.array([[3.0, -1.0, 2.0, 0.5, 4.0]])
    sig = {"x": x, "y": -x}
    r = lambda text: stl.robustness(parse(text), sig, 1.0)[0]  # noqa: E731
    np.testing.assert_array_equal(r("always x >= 0"), [-1, -1, 0.5, 0.5, 4])
    np.testing.assert_array_equal(r("always[1,2] x >= 0"), [-1, 0.5, 0.5, 4, np.inf])
    np.testing.assert_array_equal(r("eventually[1,2] x >= 0"), [2, 2, 4, 4, -np.inf])
    # until: x >= 0 is needed strictly before the sample that meets x <= 1 (robustness 1 - x)
    np.testing.assert_array_equal(r("x >= 0 until x <= 1"), [2, 2, 0.5, 0.5, -3])
    np.testing.assert_array_equal(r("x >= 0 until[1, 1] x <= 1"), [2, -1, 0.5, -3, -np.inf])
    np.testing.assert_array_equal(r("x >= 0 implies y >= 0"), [-3, 1, -2, -0.5, -4])


def boolean(f, sig: dict, period: float) -> np.ndarray:
    """Boolean satisfaction straight from the definitions (strict comparisons strict), one trace."""
    N = len(next(iter(sig.values())))

    def val(e, i):
        return stl._ref_expr(e, sig, i)

    def sat(node) -> np.ndarray:
        if isinstance(node, Compare):
            ops = {">=": np.greater_equal, ">": np.greater, "<=": np.less_equal, "<": np.less}
            return np.array([bool(ops[node.op](val(node.left, i), val(node.right, i))) for i in range(N)])
        if isinstance(node, Not):
            return ~sat(node.arg)
        if isinstance(node, And):
            return sat(node.left) & sat(node.right)
        if isinstance(node, Or):
            return sat(node.left) | sat(node.right)
        if isinstance(node, Implies):
            return ~sat(node.left) | sat(node.right)
        a, b = (0, N) if node.hi is None else sample_bounds(node.lo, node.hi, period)
        if isinstance(node, Always):
            x = sat(node.arg)
            return np.array([bool(np.all(x[i + a: i + b + 1])) for i in range(N)])
        if isinstance(node, Eventually):
            x = sat(node.arg)
            return np.array([bool(np.any(x[i + a: i + b + 1])) for i in range(N)])
        p, q = sat(node.left), sat(node.right)
        return np.array([any(q[t] and p[i:t].all() for t in range(i + a, min(i + b, N - 1) + 1)) for i in range(N)])

    return sat(f)


def sign_mismatches(n_formulas: int, seed: int) -> tuple[list, int]:
    """Formulas where the robustness's sign and the Boolean verdict disagree, and the samples decided."""
    rng = np.random.default_rng(seed)
    bad, checked = [], 0
    for k in range(n_formulas):
        f = random_formula(rng, period=0.1, integer=k % 2 == 0)
        N = int(rng.integers(1, 20))
        sig = {"x": rng.normal(size=N), "y": rng.normal(size=N)}
        rho = stl.robustness(f, sig, 0.1)[0]
        truth = boolean(f, sig, 0.1)
        decided = rho != 0
        if not np.array_equal(rho[decided] > 0, truth[decided]):
            bad.append(to_text(f))
        checked += int(decided.sum())
    return bad, checked


def test_the_sign_of_the_robustness_is_the_boolean_verdict():
    """Soundness of the quantitative semantics: robustness > 0 means satisfied, < 0 violated (0 decides
    nothing), against a Boolean evaluator written from the definitions."""
    bad, checked = sign_mismatches(300, seed=3)
    assert bad == [] and checked > 1000


def test_the_sign_check_catches_an_until_that_needs_its_left_operand_at_the_meeting_sample(monkeypatch):
    real = stl._until_unbounded
    monkeypatch.setattr(stl, "_until_unbounded", lambda phi, psi: real(phi, np.minimum(phi, psi)))
    assert len(sign_mismatches(300, seed=3)[0]) > 0


# -- rtamt ------------------------------------------------------------------------------------------------
def _rtamt_expr(e) -> str:
    if isinstance(e, Const):
        return repr(e.value) if e.value >= 0 else f"(0 - {repr(-e.value)})"
    if isinstance(e, Signal):
        return e.name
    if isinstance(e, Neg):
        return f"(0 - {_rtamt_expr(e.arg)})"
    if isinstance(e, Abs):
        return f"abs({_rtamt_expr(e.arg)})"
    if isinstance(e, Add):
        return f"({_rtamt_expr(e.left)} {'+' if e.sign > 0 else '-'} {_rtamt_expr(e.right)})"
    if isinstance(e, Mul):
        c = repr(e.factor) if e.factor >= 0 else f"(0 - {repr(-e.factor)})"
        return f"({c} * {_rtamt_expr(e.arg)})"
    raise TypeError(e)


def _iv(node) -> str:
    return "" if node.hi is None else f"[{int(node.lo)},{int(node.hi)}]"


def rtamt_text(f) -> str:
    if isinstance(f, Compare):
        return f"({_rtamt_expr(f.left)} {f.op} {_rtamt_expr(f.right)})"
    if isinstance(f, Not):
        return f"(not {rtamt_text(f.arg)})"
    if isinstance(f, (And, Or, Implies)):
        op = {And: "and", Or: "or", Implies: "implies"}[type(f)]
        return f"({rtamt_text(f.left)} {op} {rtamt_text(f.right)})"
    if isinstance(f, Always):
        return f"(always{_iv(f)} {rtamt_text(f.arg)})"
    if isinstance(f, Eventually):
        return f"(eventually{_iv(f)} {rtamt_text(f.arg)})"
    if isinstance(f, Until):
        return f"({rtamt_text(f.left)} until{_iv(f)} {rtamt_text(f.right)})"
    raise TypeError(f)


def rtamt_robustness(f, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = rtamt_text(f)
    spec.parse()
    out = spec.evaluate({"time": list(range(len(x))), "x": [float(v) for v in x], "y": [float(v) for v in y]})
    return np.array([v for _, v in out], dtype=float)


def rtamt_mismatches(n: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    bad = []
    for _ in range(n):
        f = random_formula(rng)
        N = int(rng.integers(16, 32))
        x, y = rng.normal(size=N), rng.normal(size=N)
        want = rtamt_robustness(f, x, y)
        got = stl.robustness(f, {"x": x, "y": y}, 1.0)[0]
        if not _same(got, want, 1e-9):
            bad.append((rtamt_text(f), x.tolist(), y.tolist(), got.tolist(), want.tolist()))
    return bad


@pytest.mark.slow
def test_the_monitor_equals_rtamt_on_1000_random_formulas_and_traces():
    """rtamt's discrete-time offline monitor (period 1 s, integer bounds: rtamt requires bounds that are
    multiples of the period) at every sample of the trace, the last ones included: both truncate the
    windows at the trace's end (always +inf, eventually/until -inf on an empty window), and both read
    ``until``'s left operand strictly before the sample that meets the right one. Each of the 1,000
    pairs has its own random formula and trace; traces are longer than every bound (rtamt pads a
    shorter trace in place)."""
    pytest.importorskip("rtamt")
    bad = rtamt_mismatches(1000, seed=2026)
    assert bad == [], bad[:1]


def test_the_rtamt_check_catches_a_window_off_by_one(monkeypatch):
    pytest.importorskip("rtamt")
    real = stl._window
    monkeypatch.setattr(stl, "_window", lambda x, a, b, op, neutral: real(x, a, b + 1, op, neutral))
    assert len(rtamt_mismatches(60, seed=2026)) > 0


# -- the simulator's series -------------------------------------------------------------------------------
def test_the_signals_are_the_series_fields():
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS
    from usv_verify.sim.simulator import Mode, SimOptions, simulate

    sc = PAPER_SCENARIOS["paper-fig3-pa1"]
    res = simulate(sc.problem(), Mode.SHARED, SimOptions(t_final=1.0, keep_series=True))
    se = res.series
    sig = stl.trace_signals(se)
    assert set(sig) == set(SIGNALS)
    N = se.t.size
    for name, (fld, comp) in stl.SERIES_FIELDS.items():
        arr = getattr(se, fld)
        want = (arr if comp is None else arr[..., comp]).T
        assert sig[name].shape == (1, N)
        np.testing.assert_array_equal(sig[name], want)
    np.testing.assert_array_equal(sig["phi"][0], se.eta[:, 0, 2])
    np.testing.assert_array_equal(sig["z_V_r"][0], se.z_V[:, 0, 2])
    tr = stl.evaluate_result(parse("always (margin >= 0)"), res)
    assert tr.value[0] == pytest.approx(float(np.min(se.margin[:, 0])))
    assert tr.period == pytest.approx(res.options.control_period)
    assert int(tr.length[0]) == N and not tr.broken[0]


def test_a_run_that_stopped_is_evaluated_on_its_recorded_samples():
    margin = np.array([[1.0, 0.5, np.nan, np.nan]]).T  # (N, B): stopped after two samples

    class S:
        pass
    se = S()
    se.margin = margin
    assert stl.trace_lengths(se).tolist() == [2]
    r = stl.robustness(parse("always margin >= 0.2"), {"margin": margin.T}, 1.0, [2])
    np.testing.assert_array_equal(r[0, :2], [0.3, 0.3])
    assert np.isnan(r[0, 2:]).all()


def test_undefined_samples_make_the_windows_that_read_them_undefined():
    x = np.array([[1.0, np.nan, 2.0, 3.0]])
    r = stl.robustness(parse("always[0,1] x >= 0"), {"x": x}, 1.0)[0]
    assert np.isnan(r[0]) and np.isnan(r[1]) and r[2] == 2.0 and r[3] == 3.0
    r = stl.robustness(parse("eventually[2,3] x >= 0"), {"x": x}, 1.0)[0]
    assert r[0] == 3.0 and r[1] == 3.0


def test_bad_monitor_inputs_are_refused():
    with pytest.raises(InvalidParameter, match="missing"):
        stl.robustness(parse("x >= 0"), {"y": np.zeros(3)}, 1.0)
    with pytest.raises(InvalidParameter, match="period"):
        stl.robustness(parse("x >= 0"), {"x": np.zeros(3)}, 0.0)
    with pytest.raises(InvalidParameter, match="holds no sample"):
        stl.robustness(parse("always[0.1, 0.2] x >= 0"), {"x": np.zeros(3)}, 1.0)


# -- planted faults ----------------------------------------------------------------------------------------
def test_a_window_with_min_and_max_swapped_is_caught(monkeypatch):
    real = stl._window

    def swapped(x, a, b, op, neutral):
        return real(x, a, b, np.maximum if op is np.minimum else np.minimum, neutral)
    monkeypatch.setattr(stl, "_window", swapped)
    assert len(crosscheck_reference(60, seed=5)) > 0


def test_an_until_that_requires_its_left_operand_at_the_meeting_sample_is_caught(monkeypatch):
    real = stl._until_unbounded

    def closed(phi, psi):  # the closed-interval variant: phi required at the meeting sample too
        return real(phi, np.minimum(phi, psi))
    monkeypatch.setattr(stl, "_until_unbounded", closed)
    assert len(crosscheck_reference(120, seed=7)) > 0


def test_a_window_that_is_off_by_one_sample_is_caught(monkeypatch):
    real = stl._window
    monkeypatch.setattr(stl, "_window", lambda x, a, b, op, neutral: real(x, a, b + 1, op, neutral))
    assert len(crosscheck_reference(60, seed=5)) > 0
