"""Exact rational re-verification of the LP certificates of :mod:`usv_verify.analyses.feasibility`.

The LP solver answers in floating point; a certificate read from it holds only
up to a tolerance. Here every certificate is converted to rationals and its
defining (in)equalities are checked in exact arithmetic
(:class:`fractions.Fraction`; ranks and determinants with python-flint's
``fmpq_mat``), so that a ``proved`` does not depend on a tolerance:

* the polytope data ``S, T`` are converted exactly (every float is a rational);
* a *point* ``x`` of ``P_a`` is checked by ``S x + T <= 0`` with ``x`` the
  exact value of the solver's floats;
* a *multiplier certificate* ``z >= 0`` with ``A z = b`` (Farkas, LP duals) is
  first tried as the exact value of the solver's floats; when the equality is
  off by rounding (the usual case) it is *repaired*: the entries outside the
  solver's support are set to 0, the variables of a pivot basis (largest entries
  first) are solved for exactly, the others keep their rounded values, and the
  result must again satisfy ``z >= 0`` exactly;
* ranks and determinants of constraint groups are exact (``fmpq_mat``).

Everything returns ``None`` or ``False`` when the exact check fails; the caller
then reports the result as ``numerical`` instead of ``rigorous``.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Callable, Sequence

import flint
import numpy as np

__all__ = ["q", "qvec", "qmat", "to_fmpq_mat", "rank", "det", "row_values", "point_in",
           "solve_on_support", "nonneg_solution", "is_nonneg_solution", "repair_point", "dot", "as_float"]

Vec = list[Fraction]
Mat = list[list[Fraction]]


def q(x) -> Fraction:
    """The exact rational value of ``x`` (a float, int or Fraction); non-finite raises ValueError."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return Fraction(int(x))
    return Fraction(float(x))  # exact: every finite float is a dyadic rational


def qvec(x: Sequence) -> Vec:
    if isinstance(x, (list, tuple)):
        return [q(v) for v in x]
    return [q(v) for v in np.asarray(x, dtype=float).ravel().tolist()]


def qmat(A) -> Mat:
    return [[q(v) for v in row] for row in np.asarray(A, dtype=float).tolist()]


def as_float(x: Fraction) -> float:
    return float(x)


def dot(a: Sequence[Fraction], b: Sequence[Fraction]) -> Fraction:
    return sum((x * y for x, y in zip(a, b, strict=True)), Fraction(0))


def to_fmpq_mat(A: Mat) -> flint.fmpq_mat:
    rows, cols = len(A), len(A[0]) if A else 0
    return flint.fmpq_mat(rows, cols, [flint.fmpq(v.numerator, v.denominator) for row in A for v in row])


def rank(A: Mat) -> int:
    """Exact rank of a rational matrix."""
    if not A or not A[0]:
        return 0
    return int(to_fmpq_mat(A).rank())


def det(A: Mat) -> Fraction:
    """Exact determinant of a square rational matrix."""
    d = to_fmpq_mat(A).det()
    return Fraction(int(d.p), int(d.q))


def row_values(S: Mat, T: Vec, x: Vec) -> Vec:
    """Exact ``S x + T``."""
    return [dot(s, x) + t for s, t in zip(S, T, strict=True)]


def point_in(S: Mat, T: Vec, x: Vec) -> tuple[bool, Fraction]:
    """Exact membership ``S x + T <= 0``; returns (ok, max row value)."""
    vals = row_values(S, T, x)
    top = max(vals)
    return top <= 0, top


def _rref_solve(A: Mat, b: Vec, cols: list[int], fixed: dict[int, Fraction]) -> dict[int, Fraction] | None:
    """Solve ``sum_{c in cols} A[:, c] z_c = b`` exactly; pivots in the order of ``cols``, the other
    columns of ``cols`` keep ``fixed[c]``. None when inconsistent."""
    k = len(A)
    M = [[A[i][c] for c in cols] + [b[i]] for i in range(k)]
    pivots: list[tuple[int, int]] = []  # (row, position in cols)
    r = 0
    for j in range(len(cols)):
        if r == k:
            break
        p = next((i for i in range(r, k) if M[i][j] != 0), None)
        if p is None:
            continue
        M[r], M[p] = M[p], M[r]
        piv = M[r][j]
        M[r] = [v / piv for v in M[r]]
        for i in range(k):
            if i != r and M[i][j] != 0:
                f = M[i][j]
                M[i] = [a - f * c for a, c in zip(M[i], M[r])]
        pivots.append((r, j))
        r += 1
    if any(M[i][-1] != 0 for i in range(r, k)):
        return None
    pivot_pos = {j for _, j in pivots}
    z = {cols[j]: fixed[cols[j]] for j in range(len(cols)) if j not in pivot_pos}
    for row, j in pivots:
        z[cols[j]] = M[row][-1] - sum((M[row][jj] * z[cols[jj]] for jj in range(len(cols)) if jj not in pivot_pos),
                                      Fraction(0))
    return z


def solve_on_support(A: Mat, b: Vec, guess: Vec, support: list[int], largest_first: bool = True) -> Vec | None:
    """``z`` with ``A z = b`` exactly, ``z_j = 0`` off ``support``, the non-pivot entries of the support equal
    to ``guess``; pivots are taken on the largest entries of ``guess`` first (``largest_first``), else on
    the smallest (so that entries the solver left at 0 absorb the rounding). None when inconsistent."""
    order = sorted(support, key=lambda j: -abs(guess[j]) if largest_first else abs(guess[j]))
    sol = _rref_solve(A, b, order, {j: guess[j] for j in order})
    if sol is None:
        return None
    return [sol.get(j, Fraction(0)) for j in range(len(guess))]


def _mat_vec(A: Mat, z: Vec) -> Vec:
    return [dot(row, z) for row in A]


def is_nonneg_solution(A: Mat, b: Vec, z: Vec) -> bool:
    """Exactly ``z >= 0`` and ``A z = b`` (a certificate as given, no repair)."""
    return all(v >= 0 for v in z) and _mat_vec(A, z) == b


def nonneg_solution(A: Mat, b: Vec, z_float, rel_support: float = 1e-9,
                    accept: Callable[[Vec], bool] | None = None) -> tuple[Vec | None, str]:
    """An exact ``z >= 0`` with ``A z = b`` near the solver's ``z_float`` (and ``accept(z)``
    true: the certificate's remaining inequalities), or None.

    Returns ``(z, how)`` with ``how`` one of ``"exact"`` (the solver's floats, as
    rationals, already satisfy the equality), ``"repaired"`` (solved on the
    support), ``"failed"``.
    """
    zf = np.clip(np.asarray(z_float, dtype=float), 0.0, None)
    z0 = [q(v) for v in zf.tolist()]
    ok = (lambda z: True) if accept is None else accept
    if _mat_vec(A, z0) == b and ok(z0):
        return z0, "exact"
    top = float(np.max(zf)) if zf.size else 0.0
    if top <= 0.0:
        return None, "failed"
    supports = [[j for j, v in enumerate(zf.tolist()) if v > thr]
                for thr in (rel_support * top, 1e-6 * top, 1e-3 * top)]
    base = supports[0]
    # rows the solver left at 0 may absorb the rounding: one at a time, then all of them
    supports += [base + [j] for j in range(len(z0)) if j not in base]
    supports.append(list(range(len(z0))))
    for support in supports:
        for guess in (z0, [Fraction(v).limit_denominator(10**6) for v in zf.tolist()]):
            for largest_first in (True, False):
                z = solve_on_support(A, b, guess, support, largest_first)
                if z is not None and all(v >= 0 for v in z) and _mat_vec(A, z) == b and ok(z):
                    return z, "repaired"
    return None, "failed"


def repair_point(S: Mat, T: Vec, x_float, rel_active: float = 1e-7) -> list[Vec]:
    """Candidate exact points near the solver's ``x_float``: its exact value, then the exact solutions of
    ``s_j x + t_j = 0`` on the rows (nearly) active at it (coordinates not pivoted keep their values).
    The caller checks each candidate exactly."""
    xq = qvec(x_float)
    out = [xq]
    vals = np.asarray([float(v) for v in row_values(S, T, xq)])
    scale = max(1.0, float(np.max(np.abs(np.asarray(x_float, dtype=float)))))
    for tol in (rel_active * scale, 1e-5 * scale):
        act = [j for j, v in enumerate(vals.tolist()) if abs(v) <= tol]
        if not act:
            continue
        sol = solve_on_support([S[j] for j in act], [-T[j] for j in act], xq, list(range(len(xq))))
        if sol is not None:
            out.append(sol)
    return out
