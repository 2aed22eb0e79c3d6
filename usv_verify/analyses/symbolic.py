"""Symbolic checks of the derivation steps the controller relies on (eq. 26-32, Remark 7).

Each check returns a :class:`~usv_verify.verdicts.CheckResult`:

* ``proved``       -- the residual ``lhs - rhs`` is *exactly* zero (see below);
* ``falsified``    -- the residual is not identically zero and a concrete
  rational point (exactly representable as floats) is given where it is
  nonzero, evaluated with 30 significant digits;
* ``inconclusive`` -- the exact reduction did not reach zero, yet no sampled
  point shows a nonzero residual (we cannot tell);
* ``error``        -- sympy raised, or the exact reduction and the spot checks
  contradict each other.

How "exactly zero" is decided (:func:`_exact_zero`): ``tan``, ``sec``, ``csc``
and ``cot`` are rewritten through ``sin`` and ``cos``; for every distinct angle
``a`` the atoms ``sin(a)``, ``cos(a)`` become fresh symbols ``s_a``, ``c_a``;
every other transcendental atom (``atan(z)``, ``pi``) is an independent
generator. The residual is then one rational function. Its numerator is
reduced modulo the Pythagorean relations ``s_a**2 + c_a**2 - 1`` (replacing
``s_a**2`` by ``1 - c_a**2``, an exact division by a monic polynomial) and
expanded. A zero remainder proves the identity wherever both sides are
defined; the reduced denominator must be nonzero (otherwise ``error``).
Numerical sampling never produces ``proved``.

Everything is per degree of freedom (the vector equations read elementwise,
``J J^-1 = 1`` and ``(J)^2 = 1``, see ``docs/interpretations.md``). Notation
(paper-notes sections 2-3): ``xi = pi (1 + z^2) / (2 psi)``,
``theta = pi z^2 / (2 k^2)``, ``phi = -(psi'/psi)(1 + z^2) atan(z)``,
``v = sec^2(theta) - k^2 / (xi psi) tan(theta)`` and ``W`` the bracket of
eq. 26, so that ``z' = xi W``.

References: the paper's eqs. 26-32 and Remark 7; Jin and Xu, "Tangent barrier
Lyapunov functions for the control of output-constrained nonlinear systems",
IFAC 2013 (the tan-type barrier with ``2 k^2``).

Why one file (about 800 lines): every check here is one derivation step of the same chain (eq. 26-32,
Remark 7) over the same exact-zero decision (:func:`_exact_zero`) and the same rational spot points; the
steps read in the paper's order, and splitting them would scatter one argument over several files.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
import sympy as sp

from usv_verify.verdicts import CheckResult, Verdict

__all__ = [
    "CLAIM_IDS",
    "eq27_to_eq28",
    "eq27_to_eq28_printed",
    "eq31_in_eq30_gives_eq32",
    "eq31_in_eq30_gives_eq32_printed",
    "eq26_ev",
    "eq26_ev_printed",
    "remark7_limits",
    "remark7_ev_limit_printed",
    "v_positive_condition",
    "v_positive_beyond",
    "all_checks",
]

# --------------------------------------------------------------------------
# Symbols. Time-dependent quantities exist twice: as functions of t (for the
# differentiation of eq. 27) and as plain symbols (for everything else).
# --------------------------------------------------------------------------

t = sp.Symbol("t", real=True)
z_f = sp.Function("z", real=True)(t)
psi_f = sp.Function("psi", positive=True)(t)

z = sp.Symbol("z", real=True)
psi = sp.Symbol("psi", positive=True)
dpsi = sp.Symbol("dpsi", real=True)  # psi'(t)
k = sp.Symbol("k", positive=True)
l = sp.Symbol("l", positive=True)  # noqa: E741 -- the paper's l_eta / l_V
W = sp.Symbol("W", real=True)  # the bracket of eq. 26: z' = xi W
etad_dot = sp.Symbol("etad_dot", real=True)  # eta_d'(t), one component

PI = sp.pi

_TO_PLAIN = {sp.Derivative(psi_f, t): dpsi, psi_f: psi, z_f: z}

# Sampling domains, as (low, high) in units of 1/64 so that every sampled
# value, and the product u*k used for z, is exactly a binary float.
_GRID = 64
_DOMAINS: dict[str, tuple[float, float]] = {
    "k": (0.25, 0.9375),  # k < 1 keeps the printed angle pi z^2/(2k) below pi/2 too
    "l": (0.25, 4.0),
    "psi": (0.25, 5.0),
    "dpsi": (-3.0, 3.0),
    "W": (-2.0, 2.0),
    "etad_dot": (-2.0, 2.0),
    "e": (-0.25, 0.25),  # |e| < psi_min = 0.25
    "s": (0.0, 4.0),  # tan(theta) >= 0
    "c": (0.0625, 4.0),
    "theta": (0.0625, 1.5),  # (0, pi/2)
}
_Z_FRACTION = (0.125, 0.875)  # |z| / k, away from 0 (guarded terms) and k (barrier)
_Z_FREE = (0.125, 2.0)  # |z| when k is absent

_EVAL_DIGITS = 30
_REL_TOL = 1e-12  # |residual| above this, relative to 1 + |lhs| + |rhs|, is "nonzero"


def xi_of(zz: sp.Expr, pp: sp.Expr) -> sp.Expr:
    """``xi = 1 / (psi dPsi/deps)`` with ``Psi = (2/pi) atan`` (eq. 15)."""
    return PI * (1 + zz**2) / (2 * pp)


def phi_of(zz: sp.Expr, pp: sp.Expr, dpp: sp.Expr) -> sp.Expr:
    """``phi = -psi' Psi / (psi dPsi/deps)`` (eq. 15)."""
    return -(dpp / pp) * (1 + zz**2) * sp.atan(zz)


def theta_of(zz: sp.Expr, kk: sp.Expr, *, printed: bool = False) -> sp.Expr:
    """Barrier angle: ``pi z^2/(2 k^2)`` (eq. 27), or the printed ``pi z^2/(2k)`` (eq. 36, 38-40)."""
    return PI * zz**2 / (2 * kk) if printed else PI * zz**2 / (2 * kk**2)


def v_of(zz: sp.Expr, pp: sp.Expr, kk: sp.Expr, theta: sp.Expr) -> sp.Expr:
    """``v = sec^2(theta) - k^2/(xi psi) tan(theta)`` (below eq. 28)."""
    return 1 / sp.cos(theta) ** 2 - kk**2 / (xi_of(zz, pp) * pp) * sp.tan(theta)


# --------------------------------------------------------------------------
# The generic machinery
# --------------------------------------------------------------------------


def _to_plain(expr: sp.Expr) -> sp.Expr:
    return sp.sympify(expr).xreplace(_TO_PLAIN)


def _sin_cos_form(expr: sp.Expr) -> sp.Expr:
    expr = expr.replace(sp.tan, lambda a: sp.sin(a) / sp.cos(a))
    expr = expr.replace(sp.cot, lambda a: sp.cos(a) / sp.sin(a))
    expr = expr.replace(sp.sec, lambda a: 1 / sp.cos(a))
    return expr.replace(sp.csc, lambda a: 1 / sp.sin(a))


def _reduce_pythagoras(poly_expr: sp.Expr, pairs: Sequence[tuple[sp.Symbol, sp.Symbol]]) -> sp.Expr:
    """Exact remainder of a polynomial modulo ``s**2 + c**2 - 1`` for each (s, c) pair."""
    out = sp.expand(poly_expr)
    for s, c in pairs:
        if not out.has(s):
            continue
        p = sp.Poly(out, s)
        out = sp.expand(
            sum(coeff * s ** (n % 2) * (1 - c**2) ** (n // 2) for (n,), coeff in p.terms())
        )
    return out


def _exact_zero(residual: sp.Expr) -> tuple[bool, dict[str, Any]]:
    """Decide exactly whether ``residual`` is identically zero (see module docstring).

    Returns (is_zero, info). ``is_zero`` False means "not shown zero": the
    caller must still look for a witness before calling the claim false.
    """
    expr = _sin_cos_form(sp.sympify(residual))
    angles = sorted({a.args[0] for a in expr.atoms(sp.sin, sp.cos)}, key=sp.default_sort_key)
    reps: dict[sp.Expr, sp.Expr] = {}
    pairs = []
    for i, a in enumerate(angles):
        s, c = sp.Dummy(f"s{i}"), sp.Dummy(f"c{i}")
        reps[sp.sin(a)] = s
        reps[sp.cos(a)] = c
        pairs.append((s, c))
    expr = expr.xreplace(reps)
    num, den = sp.fraction(sp.together(expr))
    num_r = _reduce_pythagoras(num, pairs)
    info: dict[str, Any] = {
        "method": "sin/cos atoms as symbols, numerator reduced modulo s^2+c^2-1",
        "angles": [str(a) for a in angles],
    }
    if num_r != 0:
        info["reduced_numerator_terms"] = len(sp.Add.make_args(num_r))
        return False, info
    if _reduce_pythagoras(den, pairs) == 0:
        raise ZeroDivisionError("the residual's denominator vanishes identically")
    return True, info


def _sample_point(rng: random.Random, symbols: Iterable[sp.Symbol]) -> dict[sp.Symbol, sp.Rational]:
    names = {s.name: s for s in symbols}
    unknown = sorted(set(names) - set(_DOMAINS) - {"z"})
    if unknown:
        raise ValueError(f"no sampling domain for free symbols {unknown}; known: {sorted(_DOMAINS)} and z")

    def draw(lo: float, hi: float) -> sp.Rational:
        return sp.Rational(rng.randint(int(lo * _GRID), int(hi * _GRID)), _GRID)

    point = {names[n]: draw(*_DOMAINS[n]) for n in sorted(names) if n != "z"}
    if "z" in names:
        sign = rng.choice((-1, 1))
        if "k" in names:
            point[names["z"]] = sign * draw(*_Z_FRACTION) * point[names["k"]]
        else:
            point[names["z"]] = sign * draw(*_Z_FREE)
    return point


def _evaluate(expr: sp.Expr, point: dict[sp.Symbol, sp.Rational]) -> float | None:
    """Value of ``expr`` at ``point`` with 30 digits, or None if not a finite real."""
    val = sp.sympify(expr).xreplace(point).evalf(_EVAL_DIGITS)
    if not val.is_number:
        return None
    cval = complex(val)
    if not (math.isfinite(cval.real) and math.isfinite(cval.imag)) or abs(cval.imag) > 1e-20:
        return None
    return cval.real


def _as_floats(point: dict[sp.Symbol, sp.Rational]) -> dict[str, float]:
    return {s.name: float(v) for s, v in sorted(point.items(), key=lambda kv: kv[0].name)}


def _error(claim_id: str, statement: str, err: Exception) -> CheckResult:
    return CheckResult(
        claim_id=claim_id,
        verdict=Verdict.ERROR,
        summary=f"check failed to run: {type(err).__name__}: {err}",
        evidence={"statement": statement, "error": f"{type(err).__name__}: {err}"},
    )


def _identity_check(
    claim_id: str,
    lhs: sp.Expr,
    rhs: sp.Expr,
    subs: Sequence[tuple[sp.Expr, sp.Expr]] = (),
    *,
    statement: str,
    n_samples: int = 12,
    seed: int = 0,
    extra_evidence: dict[str, Any] | None = None,
) -> CheckResult:
    """Check the identity ``lhs == rhs`` after applying ``subs`` (in order).

    Parameters
    ----------
    claim_id : str
        Stable claim id.
    lhs, rhs : sympy expressions
        May contain ``z(t)``, ``psi(t)`` and their derivatives; after ``subs``
        these are mapped to the plain symbols ``z``, ``psi``, ``dpsi``.
    subs : sequence of (old, new)
        Applied with ``Expr.subs`` one pair at a time, before the mapping
        (e.g. ``(Derivative(z(t), t), xi W)`` for eq. 26).
    statement : str
        The claim in words, recorded in the evidence.
    n_samples, seed : int
        Rational sample points used to find a witness (and, for a proved
        identity, as a consistency spot check; never as the proof).
    """
    try:
        lhs_p, rhs_p = sp.sympify(lhs), sp.sympify(rhs)
        for old, new in subs:
            lhs_p, rhs_p = lhs_p.subs(old, new), rhs_p.subs(old, new)
        lhs_p, rhs_p = _to_plain(lhs_p), _to_plain(rhs_p)
        residual = lhs_p - rhs_p
        free = [s for s in residual.free_symbols | lhs_p.free_symbols | rhs_p.free_symbols]
        leftover = residual.atoms(sp.Derivative, sp.core.function.AppliedUndef)
        if leftover:
            raise ValueError(f"residual still contains {sorted(map(str, leftover))}; add them to subs")
        is_zero, info = _exact_zero(residual)

        rng = random.Random(seed)
        samples = []
        for _ in range(n_samples):
            point = _sample_point(rng, free)
            r = _evaluate(residual, point)
            a, b = _evaluate(lhs_p, point), _evaluate(rhs_p, point)
            if r is None or a is None or b is None:
                continue
            samples.append((point, r, a, b))
        if not samples:
            raise ValueError(f"no finite sample among {n_samples} points; check the domains")
        tol = [_REL_TOL * (1 + abs(a) + abs(b)) for _, _, a, b in samples]
        nonzero = [(s, tl) for s, tl in zip(samples, tol) if abs(s[1]) > tl]

        evidence: dict[str, Any] = {"statement": statement, **info, **(extra_evidence or {})}
        evidence["n_spot_checks"] = len(samples)
        evidence["spot_check_max_abs_residual"] = max(abs(s[1]) for s in samples)
        if is_zero:
            if nonzero:
                (pt, r, _, _), _tl = nonzero[0]
                raise ArithmeticError(
                    f"exact reduction says zero but the residual is {r!r} at {_as_floats(pt)}"
                )
            return CheckResult(
                claim_id=claim_id,
                verdict=Verdict.PROVED,
                summary=f"{statement}: residual is exactly 0",
                evidence=evidence,
            )
        if nonzero:
            (pt, r, a, b), _tl = max(nonzero, key=lambda st: abs(st[0][1]) / st[1])
            return CheckResult(
                claim_id=claim_id,
                verdict=Verdict.FALSIFIED,
                summary=f"{statement}: false, residual = {r:.6g} at {_as_floats(pt)}",
                evidence=evidence,
                witness={
                    "residual": str(residual),
                    "point": _as_floats(pt),
                    "residual_value": r,
                    "lhs_value": a,
                    "rhs_value": b,
                },
            )
        return CheckResult(
            claim_id=claim_id,
            verdict=Verdict.INCONCLUSIVE,
            summary=f"{statement}: not reduced to 0, yet zero at all {len(samples)} samples",
            evidence=evidence,
        )
    except Exception as err:  # a check reports its own failure; it never raises
        return _error(claim_id, statement, err)


def _sign_check(claim_id: str, expr: sp.Expr, sign: str, *, statement: str) -> CheckResult:
    """PROVED if sympy's assumption system derives ``expr`` ``sign`` ('positive'/'nonnegative')."""
    try:
        if sign == "positive":
            known = sp.sympify(expr).is_positive
        elif sign == "nonnegative":
            known = sp.sympify(expr).is_nonnegative
        else:
            raise ValueError(f"sign={sign!r} is invalid: expected 'positive' or 'nonnegative'")
        evidence = {"statement": statement, "expr": str(expr), "method": f"sympy assumptions: is_{sign}"}
        if known is True:
            return CheckResult(
                claim_id=claim_id, verdict=Verdict.PROVED, summary=f"{statement}: holds", evidence=evidence
            )
        return CheckResult(
            claim_id=claim_id,
            verdict=Verdict.INCONCLUSIVE,
            summary=f"{statement}: sympy's assumptions give is_{sign} = {known}",
            evidence=evidence,
        )
    except Exception as err:
        return _error(claim_id, statement, err)


def _combine(
    claim_id: str, statement: str, parts: Sequence[CheckResult], argument: str, **extra: Any
) -> CheckResult:
    """PROVED iff every part is PROVED; otherwise the first part that is not."""
    evidence: dict[str, Any] = {
        "statement": statement,
        "argument": argument,
        "parts": {p.claim_id: p.to_json() for p in parts},
        **extra,
    }
    for p in parts:
        if p.verdict is not Verdict.PROVED:
            return CheckResult(
                claim_id=claim_id,
                verdict=p.verdict,
                summary=f"{statement}: step {p.claim_id} is {p.verdict}: {p.summary}",
                evidence=evidence,
                witness=p.witness,
            )
    return CheckResult(
        claim_id=claim_id,
        verdict=Verdict.PROVED,
        summary=f"{statement}: proved ({len(parts)} exact steps)",
        evidence=evidence,
    )


# --------------------------------------------------------------------------
# 1. eq. 27 -> eq. 28
# --------------------------------------------------------------------------


def _eq27_to_eq28(claim_id: str, *, printed: bool) -> CheckResult:
    xi_t = xi_of(z_f, psi_f)
    lyap = k**2 / (PI * xi_t) * sp.tan(theta_of(z_f, k))  # eq. 27, 2k^2 in both cases
    lhs = sp.diff(lyap, t)
    th = theta_of(z, k, printed=printed)
    xi_p = xi_of(z, psi)
    rhs = v_of(z, psi, k, th) * z * W + k**2 * dpsi * (1 + z**2) / (2 * psi**2 * xi_p**2) * sp.tan(th)
    angle = "pi z^2/(2k)" if printed else "pi z^2/(2k^2)"
    statement = (
        "d/dt [k^2/(pi xi) tan(pi z^2/(2k^2))] with z' = xi W equals "
        f"v z W + k^2 psi'(1+z^2)/(2 psi^2 xi^2) tan(theta), theta = {angle} in eq. 28"
    )
    return _identity_check(
        claim_id, lhs, rhs, [(sp.Derivative(z_f, t), xi_t * W)], statement=statement
    )


def eq27_to_eq28() -> CheckResult:
    """Eq. 27 differentiates exactly to eq. 28 (barrier angle ``pi z^2/(2k^2)``)."""
    return _eq27_to_eq28("sym.eq27-28", printed=False)


def eq27_to_eq28_printed() -> CheckResult:
    """Eq. 28 with the printed angle ``pi z^2/(2k)`` (eq. 36, 38-40) does not follow from eq. 27."""
    return _eq27_to_eq28("sym.eq27-28.printed-2k", printed=True)


# --------------------------------------------------------------------------
# 2. eq. 31 substituted into eq. 30 gives eq. 32
# --------------------------------------------------------------------------


def eq31_terms(theta_alpha: sp.Expr, theta_v: sp.Expr) -> list[sp.Expr]:
    """The terms of ``J alpha`` (eq. 31, ``J J^-1 = 1``, ``(J)^2 = 1``), in printed order.

    ``theta_alpha`` is the angle inside alpha's sin/cos/tan; ``theta_v`` the
    one inside ``v``.
    """
    xi_p = xi_of(z, psi)
    v = v_of(z, psi, k, theta_v)
    ta = theta_alpha
    return [
        -l / (z * xi_p) * sp.sin(ta) * sp.cos(ta),
        -l * k**2 / (v * z * xi_p**2 * psi) * sp.sin(ta) ** 2,
        -xi_p**-1 * phi_of(z, psi, dpsi),
        -(k**2) * dpsi / (2 * v * z * psi**2 * xi_p**2) * sp.tan(ta),
        -(k**2) * dpsi * z / (2 * v * psi**2 * xi_p**2) * sp.tan(ta),
        etad_dot,
        -v * z,
    ]


def eq32_sides(j_alpha: sp.Expr, theta: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """(eq. 30's right side without the Young terms, eq. 32's), for a given ``J alpha``."""
    xi_p = xi_of(z, psi)
    v = v_of(z, psi, k, theta)
    lhs = v * z * (xi_p**-1 * phi_of(z, psi, dpsi) + j_alpha - etad_dot + v * z) + k**2 * dpsi * (
        1 + z**2
    ) / (2 * psi**2 * xi_p**2) * sp.tan(theta)
    rhs = -l / xi_p * sp.tan(theta)
    return lhs, rhs


def _eq31_30_32(claim_id: str, *, printed: bool) -> CheckResult:
    th = theta_of(z, k)
    th_alpha = theta_of(z, k, printed=printed)
    lhs, rhs = eq32_sides(sp.Add(*eq31_terms(th_alpha, th)), th)
    angle = "pi z^2/(2k)" if printed else "pi z^2/(2k^2)"
    statement = (
        f"eq. 31 (angle {angle} in alpha, v with 2k^2) in eq. 30 gives exactly "
        "-(l/xi) tan(pi z^2/(2k^2)) (eq. 32 without the Young terms)"
    )
    return _identity_check(claim_id, lhs, rhs, statement=statement)


def eq31_in_eq30_gives_eq32() -> CheckResult:
    """Eq. 31 in eq. 30 gives eq. 32 exactly (Young terms aside)."""
    return _eq31_30_32("sym.eq31-30-32", printed=False)


def eq31_in_eq30_gives_eq32_printed() -> CheckResult:
    """With the printed angle ``pi z^2/(2k)`` in alpha (eq. 36) the cancellation fails."""
    return _eq31_30_32("sym.eq31-30-32.printed-2k", printed=True)


# --------------------------------------------------------------------------
# 3. eq. 26: e_V from z_V
# --------------------------------------------------------------------------

_E = sp.Symbol("e", real=True)


def eq26_ev() -> CheckResult:
    """``e_V = (2/pi) psi_V atan(z_V)`` inverts ``z_V = tan(pi e_V / (2 psi_V))`` (eq. 9-10)."""
    claim_id = "sym.eq26-ev"
    statement = "e = (2/pi) psi atan(z) is the inverse of z = tan(pi e/(2 psi)) on |e| < psi"
    e_of_z = 2 / PI * psi * sp.atan(z)
    right = _identity_check(
        f"{claim_id}:z-of-e-of-z",
        sp.tan(PI * e_of_z / (2 * psi)),
        z,
        statement="tan(pi e(z)/(2 psi)) = z for all real z",
    )
    # e(z(e)) = e on (-psi, psi): its derivative is 1 and it vanishes at e = 0.
    e_back = 2 / PI * psi * sp.atan(sp.tan(PI * _E / (2 * psi)))
    deriv = _identity_check(
        f"{claim_id}:d-e-of-z-of-e",
        sp.diff(e_back, _E),
        sp.Integer(1),
        statement="d/de [(2/pi) psi atan(tan(pi e/(2 psi)))] = 1",
        extra_evidence={"value_at_e_0": str(e_back.subs(_E, 0))},
    )
    if e_back.subs(_E, 0) != 0:
        return _error(claim_id, statement, ArithmeticError(f"e(z(0)) = {e_back.subs(_E, 0)}, expected 0"))
    return _combine(
        claim_id,
        statement,
        [right, deriv],
        "z(e(z)) = z exactly for all z; e(z(e)) has derivative exactly 1 and equals 0 at "
        "e = 0, so e(z(e)) = e on the interval |e| < psi where tan(pi e/(2 psi)) is defined",
    )


def eq26_ev_printed() -> CheckResult:
    """The printed ``e_V = (z/pi) psi_V atan(z_V)`` is not the inverse of ``tan(pi e_V/(2 psi_V))``."""
    e_of_z = z / PI * psi * sp.atan(z)
    return _identity_check(
        "sym.eq26-ev.printed-z-over-pi",
        sp.tan(PI * e_of_z / (2 * psi)),
        z,
        statement="printed eq. 26: tan(pi e(z)/(2 psi)) = z with e = (z/pi) psi atan(z)",
    )


# --------------------------------------------------------------------------
# 4. Remark 7: the guarded terms vanish at z = 0
# --------------------------------------------------------------------------


def _remark7_terms() -> dict[str, sp.Expr]:
    th = theta_of(z, k)
    xi_p = xi_of(z, psi)
    v = v_of(z, psi, k, th)
    e_v = 2 / PI * psi * sp.atan(z)
    return {
        "l/(z xi) sin(theta) cos(theta)": l / (z * xi_p) * sp.sin(th) * sp.cos(th),
        "l k^2/(v z xi^2 psi) sin^2(theta)": l * k**2 / (v * z * xi_p**2 * psi) * sp.sin(th) ** 2,
        "k^2 psi'/(2 v z psi^2 xi^2) tan(theta)": k**2
        * dpsi
        / (2 * v * z * psi**2 * xi_p**2)
        * sp.tan(th),
        "e_V^2/(2 v z) (step 2)": e_v**2 / (2 * v * z),
    }


def remark7_limits() -> CheckResult:
    """Remark 7 and step 2: the terms with ``z`` in the denominator tend to 0 as ``z -> 0``."""
    claim_id = "sym.remark7-limits"
    statement = "the guarded terms of eq. 31/36 and e_V^2/(2 v z) tend to 0 as z -> 0 (both sides)"
    try:
        limits: dict[str, str] = {}
        leading: dict[str, str] = {}
        series: dict[str, str] = {}
        for name, term in _remark7_terms().items():
            limits[name] = str(sp.limit(term, z, 0, dir="+-"))
            ser = sp.expand(sp.series(term, z, 0, 6).removeO())
            series[name] = f"{ser} + O(z**6)"
            leading[name] = str(min(sp.Add.make_args(ser), key=lambda tm: tm.as_coeff_exponent(z)[1]))
        first = next(iter(_remark7_terms().values()))
        lead_first = sp.series(first, z, 0, 2).removeO()
        xi0 = xi_of(sp.Integer(0), psi)
        if sp.simplify(lead_first - PI * l * z / (2 * k**2 * xi0)) != 0:
            raise ArithmeticError(f"leading term {lead_first} is not pi l z/(2 k^2 xi0)")
        evidence = {
            "statement": statement,
            "limits": limits,
            "leading_terms": leading,
            "series": series,
            "first_term_leading": f"{lead_first} = pi*l*z/(2*k**2*xi0), xi0 = pi/(2*psi)",
            "note": (
                "the first guarded term is linear in z near 0: it is the main proportional "
                "feedback, which the sigma guard switches off for |z| < sigma. Its remainder is "
                "-l*psi*z**3/k**2 + O(z^5) when xi = pi(1+z^2)/(2 psi) varies with z "
                "(O(z^5) only if xi is held fixed). The third term is also linear: dpsi*z/pi."
            ),
        }
        bad = {n: v for n, v in limits.items() if v != "0"}
        if bad:
            return CheckResult(
                claim_id=claim_id,
                verdict=Verdict.FALSIFIED,
                summary=f"{statement}: nonzero limits {bad}",
                evidence=evidence,
                witness={"limits": bad},
            )
        return CheckResult(
            claim_id=claim_id,
            verdict=Verdict.PROVED,
            summary=f"{statement}: all 4 limits are exactly 0 (sympy.limit, two-sided)",
            evidence=evidence,
        )
    except Exception as err:
        return _error(claim_id, statement, err)


def remark7_ev_limit_printed() -> CheckResult:
    """The printed ``lim_{z_V -> 0} e_V/(2 v_V z_V) = 0`` (before eq. 38, no square) is false."""
    claim_id = "sym.remark7-ev-limit.printed-no-square"
    statement = "printed: lim_{z -> 0} e_V/(2 v z) = 0 with e_V = (2/pi) psi atan(z)"
    try:
        th = theta_of(z, k)
        term = 2 / PI * psi * sp.atan(z) / (2 * v_of(z, psi, k, th) * z)
        lim = sp.limit(term, z, 0, dir="+-")
        evidence = {"statement": statement, "limit": str(lim)}
        if lim == 0:
            return CheckResult(
                claim_id=claim_id, verdict=Verdict.PROVED, summary=f"{statement}: holds", evidence=evidence
            )
        point = {"psi": 1.0}
        value = float(lim.subs(psi, 1))
        return CheckResult(
            claim_id=claim_id,
            verdict=Verdict.FALSIFIED,
            summary=f"{statement}: false, the limit is {lim} (the squared e_V^2 of eq. 35-36 does tend to 0)",
            evidence=evidence,
            witness={"limit": str(lim), "point": point, "limit_value": value},
        )
    except Exception as err:
        return _error(claim_id, statement, err)


# --------------------------------------------------------------------------
# 5. v > 0 on the barrier domain |z| < k
# --------------------------------------------------------------------------

_S = sp.Symbol("s", nonnegative=True)  # tan(theta) >= 0 on |z| < k
_C = sp.Symbol("c", positive=True)  # 2k^2 / (pi (1+z^2)) = k^2/(xi psi)
_TH = sp.Symbol("theta", positive=True)
_ZNZ = sp.Symbol("z", real=True, nonzero=True)

_V_GRID_K = (0.3, 1.0, math.sqrt(math.pi), 2.5, 5.0, 10.0, 30.0, 100.0)


def _v_numeric(kk: float, n: int = 200_001) -> tuple[float, float]:
    """(min v, argmin z) over a grid of [0, k) (v is even in z)."""
    zz = np.linspace(0.0, kk, n)[:-1]
    th = np.pi * zz**2 / (2 * kk**2)
    vv = 1 / np.cos(th) ** 2 - 2 * kk**2 / (np.pi * (1 + zz**2)) * np.tan(th)
    i = int(np.argmin(vv))
    return float(vv[i]), float(zz[i])


def _v_table() -> dict[str, dict[str, float]]:
    return {f"{kk:.6g}": dict(zip(("min_v", "argmin_z"), _v_numeric(kk))) for kk in _V_GRID_K}


def v_positive_condition() -> CheckResult:
    """``v > 0`` for all ``|z| < k`` when ``k^2 < pi`` (completing the square)."""
    claim_id = "sym.v-positive"
    statement = "v = sec^2(theta) - 2k^2/(pi(1+z^2)) tan(theta) > 0 for all |z| < k if k^2 < pi"
    th = theta_of(z, k)
    c_z = 2 * k**2 / (PI * (1 + z**2))
    parts = [
        _identity_check(
            f"{claim_id}:c-is-k2-over-xi-psi",
            k**2 / (xi_of(z, psi) * psi),
            c_z,
            statement="k^2/(xi psi) = 2k^2/(pi(1+z^2)) =: c",
        ),
        _identity_check(
            f"{claim_id}:v-in-s",
            v_of(z, psi, k, th),
            1 + sp.tan(th) ** 2 - c_z * sp.tan(th),
            statement="v = 1 + s^2 - c s with s = tan(theta)",
        ),
        _identity_check(
            f"{claim_id}:square",
            1 + _S**2 - _C * _S,
            (_S - _C / 2) ** 2 + 1 - _C**2 / 4,
            statement="1 + s^2 - c s = (s - c/2)^2 + 1 - c^2/4",
        ),
        _identity_check(
            f"{claim_id}:c-bound",
            2 * k**2 / PI - c_z,
            2 * k**2 * z**2 / (PI * (1 + z**2)),
            statement="2k^2/pi - c = 2k^2 z^2/(pi(1+z^2))",
        ),
        _sign_check(
            f"{claim_id}:c-bound-sign",
            2 * k**2 * z**2 / (PI * (1 + z**2)),
            "nonnegative",
            statement="2k^2 z^2/(pi(1+z^2)) >= 0",
        ),
        _sign_check(
            f"{claim_id}:square-sign",
            (_S - _C / 2) ** 2,
            "nonnegative",
            statement="(s - c/2)^2 >= 0",
        ),
    ]
    argument = (
        "On |z| < k, theta = pi z^2/(2k^2) is in [0, pi/2), so s = tan(theta) >= 0 is finite. "
        "v = 1 + s^2 - c s = (s - c/2)^2 + 1 - c^2/4 with 0 < c <= 2k^2/pi. If k^2 < pi then "
        "c < 2 and v >= 1 - (k^2/pi)^2 > 0. The bound is NOT tight: see sym.v-positive.k2-gt-pi, "
        "v > 0 on |z| < k for every k > 0."
    )
    return _combine(
        claim_id,
        statement,
        parts,
        argument,
        lower_bound="v >= 1 - (k^2/pi)^2",
        numeric_min_v_over_abs_z_lt_k=_v_table(),
    )


def v_positive_beyond() -> CheckResult:
    """``v > 0`` on ``|z| < k`` for *every* ``k > 0``, including ``k^2 >= pi``.

    The claim id keeps its registry name; the paper notes expected v to vanish
    for some k^2 > pi. It does not: ``c < 1/theta`` for ``z != 0`` and
    ``sec^2(theta) - tan(theta)/theta = (theta - sin cos)/(theta cos^2) > 0``.
    """
    claim_id = "sym.v-positive.k2-gt-pi"
    statement = "v > 0 for all |z| < k for every k > 0 (so also when k^2 >= pi)"
    th = theta_of(z, k)
    c_z = 2 * k**2 / (PI * (1 + z**2))
    parts = [
        _identity_check(
            f"{claim_id}:c-below-1-over-theta",
            1 / th - c_z,
            2 * k**2 / (PI * z**2 * (1 + z**2)),
            statement="1/theta - c = 2k^2/(pi z^2 (1+z^2)) > 0 for z != 0",
        ),
        _identity_check(
            f"{claim_id}:sec2-minus-tan-over-theta",
            1 / sp.cos(_TH) ** 2 - sp.tan(_TH) / _TH,
            (_TH - sp.sin(_TH) * sp.cos(_TH)) / (_TH * sp.cos(_TH) ** 2),
            statement="sec^2(theta) - tan(theta)/theta = (theta - sin cos)/(theta cos^2)",
        ),
        _identity_check(
            f"{claim_id}:h-derivative",
            sp.diff(_TH - sp.sin(_TH) * sp.cos(_TH), _TH),
            2 * sp.sin(_TH) ** 2,
            statement="h(theta) = theta - sin cos has h' = 2 sin^2(theta), h(0) = 0",
        ),
        _sign_check(
            f"{claim_id}:c-below-1-over-theta-sign",
            2 * k**2 / (PI * _ZNZ**2 * (1 + _ZNZ**2)),
            "positive",
            statement="2k^2/(pi z^2 (1+z^2)) > 0 for real z != 0",
        ),
        _sign_check(
            f"{claim_id}:h-derivative-sign",
            2 * sp.sin(_TH) ** 2,
            "nonnegative",
            statement="2 sin^2(theta) >= 0 (zero on (0, pi/2) nowhere, so h is strictly increasing)",
        ),
    ]
    kk = 2.5
    vmin, zmin = _v_numeric(kk)
    argument = (
        "For 0 < |z| < k: tan(theta) > 0 and c = 2k^2/(pi(1+z^2)) < 2k^2/(pi z^2) = 1/theta, so "
        "v > sec^2(theta) - tan(theta)/theta = h(theta)/(theta cos^2 theta), h = theta - sin cos. "
        "h(0) = 0 and h' = 2 sin^2 > 0 on (0, pi/2), so h > 0 there and v > 0. At z = 0, v = 1. "
        "No condition on k. The completing-square bound of sym.v-positive fails for k^2 >= pi "
        "(c(0) = 2k^2/pi >= 2) only because it ignores that s = tan(theta) is small where c is "
        "large; v itself never vanishes. Its minimum over |z| < k does shrink as k grows "
        "(numeric table), so the 1/v terms of eq. 31/36 grow, but they stay finite."
    )
    return _combine(
        claim_id,
        statement,
        parts,
        argument,
        expected_by_paper_notes="v vanishes for some k^2 > pi: not so (no witness exists)",
        numeric_k_2_5={"k": kk, "min_v": vmin, "argmin_z": zmin},
        numeric_min_v_over_abs_z_lt_k=_v_table(),
    )


# --------------------------------------------------------------------------

_CHECKS: tuple[Callable[[], CheckResult], ...] = (
    eq27_to_eq28,
    eq27_to_eq28_printed,
    eq31_in_eq30_gives_eq32,
    eq31_in_eq30_gives_eq32_printed,
    eq26_ev,
    eq26_ev_printed,
    remark7_limits,
    remark7_ev_limit_printed,
    v_positive_condition,
    v_positive_beyond,
)

CLAIM_IDS: tuple[str, ...] = (
    "sym.eq27-28",
    "sym.eq27-28.printed-2k",
    "sym.eq31-30-32",
    "sym.eq31-30-32.printed-2k",
    "sym.eq26-ev",
    "sym.eq26-ev.printed-z-over-pi",
    "sym.remark7-limits",
    "sym.remark7-ev-limit.printed-no-square",
    "sym.v-positive",
    "sym.v-positive.k2-gt-pi",
)


def all_checks() -> list[CheckResult]:
    """Run every symbolic check, in the order of :data:`CLAIM_IDS`."""
    return [check() for check in _CHECKS]
