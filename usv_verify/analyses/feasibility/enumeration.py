"""Exhaustive level-wise enumeration of downward-closed row families, and the two LPs that test a row set (Lemma 1).

The families Lemma 1's readings ask about -- rows simultaneously violable,
active, or near their boundary -- are closed under taking subsets, so a
level-wise (Apriori) enumeration that only extends members is exhaustive
(:func:`_levelwise`). A row set is tested by :class:`_ViolationLP` (violable at
one ``eta``) or :class:`_SlackLP` (within a threshold of the boundary at one
point of ``P_a``); each answer carries a re-verified point or dual certificate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from usv_verify.analyses import exact as ex
from usv_verify.model.constraints import Polytope

from . import certificate_check as cc
from .certificate_check import _certificate_radius, _CheckFailed, _Ctx, _OPTIMAL, _row_tol, _value

__all__ = ["MAX_LPS"]

MAX_LPS = 5000  # default enumeration budget per check (about 2 ms per LP with HiGHS)


@dataclass
class _Member:
    rows: tuple[int, ...]
    value: float
    point: np.ndarray


@dataclass
class _Enumeration:
    members: dict[tuple[int, ...], _Member] = field(default_factory=dict)
    ambiguous: list[tuple[tuple[int, ...], float]] = field(default_factory=list)
    radii: list[float] = field(default_factory=list)  # finite certificate radii of negative answers
    n_certified_out: int = 0
    complete: bool = True

    def largest(self) -> _Member | None:
        return max(self.members.values(), key=lambda mb: (len(mb.rows), [-r for r in mb.rows]), default=None)

    def evidence(self) -> dict[str, Any]:
        sizes: dict[int, int] = {}
        for R in self.members:
            sizes[len(R)] = sizes.get(len(R), 0) + 1
        return {
            "complete": self.complete,
            "members_per_size": {str(k): sizes[k] for k in sorted(sizes)},
            "n_certified_negative": self.n_certified_out,
            "n_ambiguous": len(self.ambiguous),
            "ambiguous": [{"rows": list(R), "lp_value": val} for R, val in self.ambiguous[:20]],
            "min_certificate_radius": min(self.radii) if self.radii else None,
        }


def _levelwise(
    m: int, test: Callable[[tuple[int, ...]], tuple[str, Any]], ctx: _Ctx, max_lps: int, max_size: int
) -> _Enumeration:
    """Apriori enumeration of a downward-closed family of row subsets of size <= max_size.

    ``test(R)`` returns ``("in", _Member)``, ``("out", radius_or_None)`` (a
    verified negative certificate) or ``("ambiguous", lp_value)``. Only members
    are extended, and a candidate is tested only when all its subsets one
    smaller are members, which is exhaustive because the family is closed
    under taking subsets.
    """
    out = _Enumeration()
    level = [(j,) for j in range(m)]
    k = 1
    while level and k <= max_size:
        found = []
        for R in level:
            if ctx.n_lps >= max_lps:
                out.complete = False
                return out
            kind, info = test(R)
            if kind == "in":
                out.members[R] = info
                found.append(R)
            elif kind == "out":
                out.n_certified_out += 1
                if info is not None:
                    out.radii.append(info)
            elif kind == "ambiguous":
                out.ambiguous.append((R, info))
            else:
                raise _CheckFailed(f"internal: unknown test outcome {kind!r}")
        current = set(found)
        level = [
            R + (j,)
            for R in found
            for j in range(R[-1] + 1, m)
            if all((R + (j,))[:i] + (R + (j,))[i + 1:] in current for i in range(k))
        ]
        k += 1
    return out


def _mask(m: int, rows: tuple[int, ...]) -> np.ndarray:
    a = np.zeros(m)
    a[list(rows)] = 1.0
    return a


class _ViolationLP:
    """``max delta s.t. s_j eta + t_j >= delta ||s_j|| (j in R), delta <= 1`` (DPP: one compile)."""

    def __init__(self, P: Polytope) -> None:
        self.P = P
        self.a = cp.Parameter(P.m, nonneg=True)
        self.eta, self.delta = cp.Variable(P.n), cp.Variable()
        self.con = cp.multiply(self.a, P.S @ self.eta + P.T - self.delta * P.row_norms) >= 0
        self.prob = cp.Problem(cp.Maximize(self.delta), [self.con, self.delta <= 1])

    def _exact_out(self, R: tuple[int, ...], lam: np.ndarray, ctx: _Ctx) -> None:
        """Exact: ``lam >= 0`` on ``R``, ``lam != 0``, ``S_R^T lam = 0``, ``T_R . lam <= 0``: then
        ``sum lam_j (s_j eta + t_j) = T_R . lam <= 0`` for every eta, so the rows cannot all be > 0."""
        SQ, TQ = ctx.qdata(self.P)
        rows = list(R)
        A = [[SQ[j][i] for j in rows] for i in range(self.P.n)]
        t_r = [TQ[j] for j in rows]
        z, how = ex.nonneg_solution(A, [ex.Fraction(0)] * self.P.n, lam[rows],
                                    accept=lambda z: any(z) and ex.dot(z, t_r) <= 0)
        ok = z is not None
        ctx.exact(ok, f"rows {rows}: no exact violation certificate (lam >= 0, S_R^T lam = 0, T_R.lam <= 0)", how)

    def test(self, R: tuple[int, ...], ctx: _Ctx, eps: float) -> tuple[str, Any]:
        P = self.P
        self.a.value = _mask(P.m, R)
        status = cc._solve(self.prob, ctx)
        if status not in _OPTIMAL:
            raise _CheckFailed(f"violation LP for rows {list(R)} (feasible, bounded) returned {status!r}")
        d_star = float(_value(self.delta, "delta")[0])
        if d_star > eps:
            x = _value(self.eta, "eta")
            vals = P.values(x)
            if not np.all(vals[list(R)] > 0.0):
                raise _CheckFailed(
                    f"LP says rows {list(R)} are violable with margin {d_star:.3g}, but its point "
                    f"{x.tolist()} fails re-verification: row values {vals[list(R)].tolist()}"
                )
            return "in", _Member(R, d_star, x)
        if d_star > 0.0:
            return "ambiguous", d_star  # violable, but only with a margin below eps
        # Negative answer: lam >= 0 on R gives nu delta <= lam.T + r.eta with r = S^T lam,
        # so no eta with ||eta|| < -lam.T / ||r|| violates every row of R (all eta if r == 0).
        lam = np.clip(self.a.value * _value(self.con, "violation dual"), 0.0, None)
        nu = float(lam @ P.row_norms)
        if nu <= 0.5:
            raise _CheckFailed(f"violation LP dual for rows {list(R)} is degenerate (sum lam ||s|| = {nu:.3g})")
        lam_t, r = float(lam @ P.T), P.S.T @ lam
        if lam_t < 0.0 or (lam_t == 0.0 and not np.any(r)):
            self._exact_out(R, lam, ctx)
            return "out", _certificate_radius(-lam_t, r)
        if d_star >= -eps:
            return "ambiguous", d_star
        raise _CheckFailed(
            f"LP says rows {list(R)} cannot be violated together (delta* = {d_star:.3g}) but the dual bound "
            f"{lam_t / nu:.3g} does not certify it"
        )


class _SlackLP:
    """``min w s.t. eta in P_a, -(s_j eta + t_j)/scale_j <= w (j in R)`` (DPP: one compile).

    ``w*`` is the smallest ``w`` such that all rows of ``R`` are within ``w``
    (units of ``(s_j eta + t_j)/scale_j``) of their boundary at one point of
    ``P_a``. Needs a nonempty ``P_a`` and ``R`` nonempty.
    """

    def __init__(self, P: Polytope, scale: np.ndarray) -> None:
        self.P, self.scale = P, scale
        self.a = cp.Parameter(P.m, nonneg=True)
        self.eta, self.w = cp.Variable(P.n), cp.Variable()
        self.inside = P.S @ self.eta + P.T <= 0
        self.near = cp.multiply(self.a, cp.multiply(-1.0 / scale, P.S @ self.eta + P.T) - self.w) <= 0
        self.prob = cp.Problem(cp.Minimize(self.w), [self.inside, self.near])

    def solve(self, R: tuple[int, ...], ctx: _Ctx) -> tuple[float, np.ndarray]:
        self.a.value = _mask(self.P.m, R)
        status = cc._solve(self.prob, ctx)
        if status not in _OPTIMAL:
            raise _CheckFailed(f"slack LP for rows {list(R)} (P_a nonempty: feasible, bounded) returned {status!r}")
        return float(_value(self.w, "w")[0]), _value(self.eta, "eta")

    def test(self, R: tuple[int, ...], ctx: _Ctx, thr: float) -> tuple[str, Any]:
        """Member iff the rows of R are within ``thr`` (units of ``(s_j eta + t_j)/scale_j``) at a point of P_a."""
        P, sc = self.P, self.scale
        w_star, x = self.solve(R, ctx)
        tol = _row_tol(P, x)
        if w_star <= thr + float(np.max(tol / sc)):
            vals = P.values(x)
            rows = list(R)
            if not (np.all(vals <= tol) and np.all(-vals[rows] <= thr * sc[rows] + tol[rows])):
                raise _CheckFailed(
                    f"LP says rows {rows} are within {thr:.3g} at {x.tolist()}, but re-verification fails: "
                    f"row values {vals.tolist()}"
                )
            return "in", _Member(R, w_star, x)
        # Negative answer: mu, lam >= 0 give w sum(lam) >= g + r.eta on P_a.
        mu = np.clip(_value(self.inside, "inside dual"), 0.0, None)
        lam = np.clip(self.a.value * _value(self.near, "near dual"), 0.0, None)
        s_lam = float(np.sum(lam))
        if s_lam <= 0.5:
            raise _CheckFailed(f"slack LP dual for rows {list(R)} is degenerate (sum lam = {s_lam:.3g})")
        coeff = mu - lam / sc
        g = float(coeff @ P.T)
        if not g / s_lam > thr:
            return "ambiguous", w_star
        self._exact_out(R, mu, lam, thr, ctx)
        return "out", _certificate_radius(g - thr * s_lam, P.S.T @ coeff)

    def _exact_out(self, R, mu: np.ndarray, lam: np.ndarray, thr: float, ctx: _Ctx) -> None:
        """Exact: ``mu, lam >= 0``, ``S^T mu - S_R^T (lam / sc_R) = 0`` and
        ``mu . T - (lam / sc_R) . T_R > thr sum(lam)``: then every eta in P_a has
        ``max_{j in R} -(s_j eta + t_j)/sc_j > thr`` (weak duality)."""
        P = self.P
        SQ, TQ = ctx.qdata(P)
        rows = list(R)
        scq = [ex.q(self.scale[j]) for j in rows]
        A = [[SQ[j][i] for j in range(P.m)] + [-SQ[j][i] / s for j, s in zip(rows, scq)] for i in range(P.n)]
        def accept(z: ex.Vec) -> bool:
            zm, zl = z[:P.m], z[P.m:]
            g = ex.dot(zm, TQ) - sum((l * TQ[j] / s for l, j, s in zip(zl, rows, scq)), ex.Fraction(0))
            return sum(zl) > 0 and g > ex.q(thr) * sum(zl)

        z, how = ex.nonneg_solution(A, [ex.Fraction(0)] * P.n, np.concatenate([mu, lam[rows]]), accept=accept)
        ok = z is not None
        ctx.exact(ok, f"rows {rows}: no exact dual certificate that they cannot be within {thr:g} together", how)

