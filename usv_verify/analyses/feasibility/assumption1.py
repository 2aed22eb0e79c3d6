"""Assumption 1 (section II.D, eq. 18) on a set ``P_a = {eta : S eta + T <= 0}``: nonempty, and the rank condition.

:func:`nonempty` (``assumption1.nonempty``) by an inscribed-ball LP or a Farkas
certificate; :func:`rank_condition` (``assumption1.rank``) by exhaustive
enumeration of the ``(n+1)``-subsets of rows (equivalent for every ``l in
[n+1, m]``: :mod:`usv_verify.analyses.feasibility`), both re-verified in exact
rationals. The inscribed-ball LP (:func:`_feasibility`) also serves the other
checks that need a point of ``P_a``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from usv_verify import _validate as v
from usv_verify.analyses import exact as ex
from usv_verify.model.constraints import Polytope
from usv_verify.verdicts import CheckResult, Verdict

from . import certificate_check as cc
from .certificate_check import (
    FEAS_TOL, _certificate_radius, _check_budget, _check_polytope, _CheckFailed, _Ctx, _fmt, _guarded, _OPTIMAL,
    _result, _value, _verify_point,
)

__all__ = ["RANK_RTOL", "MAX_RANK_SUBSETS", "MAX_EXACT_SUBSETS", "nonempty", "rank_condition"]

RANK_RTOL = 1e-9  # relative to the largest singular value of the row-normalised [S T] block
MAX_RANK_SUBSETS = 2_000_000  # (n+1)-subsets examined by rank_condition
MAX_EXACT_SUBSETS = 50_000  # (n+1)-subsets the exact rank check examines (pure Python)


@dataclass
class _Feasibility:
    kind: str  # "point" or "empty"
    point: np.ndarray | None = None
    evidence: dict[str, Any] = field(default_factory=dict)
    witness: dict[str, Any] | None = None


def _feasibility(P: Polytope, ctx: _Ctx) -> _Feasibility:
    # Chebyshev-type LP: max r s.t. s_j eta + t_j + r ||s_j|| <= 0, r <= 1. Always
    # feasible and bounded; r* >= 0 iff P_a is nonempty, r* > 0 iff it has interior.
    eta, r = cp.Variable(P.n), cp.Variable()
    prob = cp.Problem(cp.Maximize(r), [P.S @ eta + P.T + r * P.row_norms <= 0, r <= 1])
    status = cc._solve(prob, ctx)
    if status not in _OPTIMAL:
        raise _CheckFailed(f"the inscribed-ball LP (always feasible and bounded) returned status {status!r}")
    x, r_star = _value(eta, "eta"), float(_value(r, "r")[0])
    ok, ratio = _verify_point(P, x)
    if ok:
        margin = float(np.min(P.row_margins(x)))
        return _Feasibility(
            "point", x,
            {"point": x, "inscribed_radius_lp": r_star, "min_margin": margin,
             "max_row_value_over_tol": ratio, "feas_tol": FEAS_TOL},
        )
    if r_star >= -FEAS_TOL:
        raise _CheckFailed(
            f"the solver reported a point of P_a (r* = {r_star:.3g}) that fails re-verification: "
            f"max_j (s_j x + t_j)/tol_j = {ratio:.3g} > 1 at x = {x.tolist()}"
        )
    # Farkas: y >= 0, S^T y = 0, T^T y = 1 proves S eta + T <= 0 infeasible.
    y = cp.Variable(P.m, nonneg=True)
    prob = cp.Problem(cp.Minimize(cp.sum(y)), [P.S.T @ y == 0, P.T @ y == 1])
    status = cc._solve(prob, ctx)
    if status not in _OPTIMAL:
        raise _CheckFailed(
            f"the inscribed-ball LP says P_a is empty (r* = {r_star:.3g}) but the Farkas LP returned {status!r}"
        )
    y_raw = _value(y, "Farkas multipliers y")
    if np.min(y_raw) < -FEAS_TOL * max(1.0, float(np.max(np.abs(y_raw)))):
        raise _CheckFailed(f"Farkas multipliers have a negative entry: {y_raw.tolist()}")
    y_c = np.clip(y_raw, 0.0, None)
    res = P.S.T @ y_c
    t_y = float(P.T @ y_c)
    scale = float(y_c @ P.row_norms)
    if not (t_y > 0.0 and float(np.linalg.norm(res)) <= FEAS_TOL * max(scale, 1e-300)):
        raise _CheckFailed(
            f"Farkas certificate fails re-verification: T^T y = {t_y:.3g}, ||S^T y|| = {np.linalg.norm(res):.3g}"
        )
    radius = _certificate_radius(t_y, res)
    witness = {
        "y": y_c, "rows": np.flatnonzero(y_c > 0).tolist(), "S_T_y": res, "T_T_y": t_y,
        "excluded_radius": radius,
        "meaning": "y >= 0 and y^T (S eta + T) = (S^T y) eta + T^T y > 0 for every eta "
        "(every eta with ||eta|| < excluded_radius; None: S^T y == 0 exactly), so no eta has S eta + T <= 0",
    }
    return _Feasibility(
        "empty", None, {"inscribed_radius_lp": r_star, "feas_tol": FEAS_TOL, "excluded_radius": radius}, witness
    )


def _exact_farkas(P: Polytope, ctx: _Ctx, y_float) -> ex.Vec | None:
    """Exact Farkas certificate ``y >= 0``, ``S^T y = 0``, ``T^T y = 1`` from the solver's ``y``."""
    SQ, TQ = ctx.qdata(P)
    A = [[SQ[j][i] for j in range(P.m)] for i in range(P.n)] + [TQ]
    b = [ex.Fraction(0)] * P.n + [ex.Fraction(1)]
    y, how = ex.nonneg_solution(A, b, y_float)
    ctx.exact(y is not None, "Farkas multipliers: no exact y >= 0 with S^T y = 0, T^T y = 1 near the solver's", how)
    return y


def nonempty(P: Polytope) -> CheckResult:
    """``assumption1.nonempty``: is ``{eta : S eta + T <= 0}`` nonempty?

    Proved with a point re-verified in numpy (evidence ``point``,
    ``min_margin`` = inscribed distance, ``< 0`` never); falsified with Farkas
    multipliers ``y >= 0``, ``S^T y = 0``, ``T^T y > 0`` (witness ``y``).

    Parameters
    ----------
    P : Polytope

    Returns
    -------
    CheckResult
    """
    P = _check_polytope(P)
    cid = "assumption1.nonempty"

    def body(ctx: _Ctx) -> CheckResult:
        feas = _feasibility(P, ctx)
        SQ, TQ = ctx.qdata(P)
        if feas.kind == "point":
            cands = ex.repair_point(SQ, TQ, feas.point)
            ok, top = ex.point_in(SQ, TQ, cands[0])
            for cand in cands[1:]:
                if ok:
                    break
                ok, top = ex.point_in(SQ, TQ, cand)
            ctx.exact(ok, f"the point {feas.point.tolist()} has exact max(S x + T) = {float(top):.3g} > 0",
                      "exact" if ok and top == ex.point_in(SQ, TQ, cands[0])[1] else "repaired")
            feas.evidence["exact_max_row_value"] = float(top)
        else:
            _exact_farkas(P, ctx, feas.witness["y"])
        if feas.kind == "point":
            m = feas.evidence["min_margin"]
            what = f"interior, inscribed ball radius {m:.4g}" if m > 0 else "no interior (flat or a single point)"
            return _result(cid, Verdict.PROVED, P, ctx, f"nonempty; point {_fmt(feas.point)} "
                           f"re-verified ({what})", feas.evidence)
        return _result(cid, Verdict.FALSIFIED, P, ctx,
                       f"empty: Farkas certificate on rows {feas.witness['rows']} (T^T y = "
                       f"{feas.witness['T_T_y']:.4g})", feas.evidence, feas.witness)

    return _guarded(cid, P, body)


def rank_condition(P: Polytope, rtol: float = RANK_RTOL, max_subsets: int = MAX_RANK_SUBSETS) -> CheckResult:
    """``assumption1.rank``: ``rank(S_R) < rank([S_R T_R])`` for every ``R`` with ``|R| in [n+1, m]``.

    Geometrically: no ``n+1`` constraint hyperplanes ``s_j eta + t_j = 0`` pass
    through one common point of ``R^n`` (inside ``P_a`` or not). Only
    ``(n+1)``-subsets are enumerated; this is equivalent for all ``l`` (module
    docstring). Rows of ``[S T]`` are normalised by ``||s_j||`` (rank-preserving)
    before ``numpy.linalg.matrix_rank`` with ``tol = rtol * max(1, sigma_max)``.

    The evidence also gives ``min_inconsistency``, the minimum over subsets of
    the distance of ``-T_R`` from ``range(S_R)`` (0 iff the hyperplanes meet):
    how close the set is to failing. A pass
    with ``min_inconsistency <= 100 tol`` is ``inconclusive`` (numerically
    borderline). Exhaustive enumeration makes a pass ``proved``; a failure is
    ``falsified`` with the subset and its common point.

    Parameters
    ----------
    P : Polytope
    rtol : float
        Relative rank tolerance (> 0).
    max_subsets : int
        Budget on ``C(m, n+1)``; beyond it the result is ``inconclusive``.
    """
    P = _check_polytope(P)
    rtol = v.positive("rtol", rtol)
    max_subsets = _check_budget(max_subsets)
    cid = "assumption1.rank"

    def body(ctx: _Ctx) -> CheckResult:
        m, n = P.m, P.n
        if m <= n:
            ctx.exact(True, "vacuous")
            return _result(cid, Verdict.PROVED, P, ctx,
                           f"vacuous: m = {m} <= n = {n}, there is no l in [n+1, m]",
                           {"n_subsets": 0, "rtol": rtol})
        n_sub = math.comb(m, n + 1)
        if n_sub > max_subsets:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"C({m}, {n + 1}) = {n_sub} subsets exceed max_subsets = {max_subsets}",
                           {"n_subsets": n_sub, "max_subsets": max_subsets})
        H = np.column_stack([P.S, P.T]) / P.row_norms[:, None]
        idx = np.array(list(itertools.combinations(range(m), n + 1)), dtype=int)
        Hs = H[idx]  # (K, n+1, n+1)
        Ss, Ts = Hs[:, :, :n], Hs[:, :, n]
        tol = rtol * np.maximum(1.0, np.linalg.norm(Hs, ord=2, axis=(1, 2)))
        rank_S = np.linalg.matrix_rank(Ss, tol=tol)  # stacked: one rank per subset
        rank_H = np.linalg.matrix_rank(Hs, tol=tol)
        U = np.linalg.svd(Ss, full_matrices=True)[0]
        # distance of -T_R from range(S_R): components of U^T T_R beyond rank(S_R)
        coef = np.einsum("kij,ki->kj", U, Ts)
        beyond = np.arange(n + 1)[None, :] >= rank_S[:, None]
        inconsistency = np.sqrt(np.sum(np.where(beyond, coef**2, 0.0), axis=1))
        fail = np.flatnonzero(rank_S >= rank_H)
        ev = {"n_subsets": n_sub, "rtol": rtol}
        if fail.size:
            k = int(fail[np.argmin(inconsistency[fail])])
            rows = idx[k].tolist()
            point, *_ = np.linalg.lstsq(P.S[rows], -P.T[rows], rcond=None)
            SQ, TQ = ctx.qdata(P)
            rs = ex.rank([SQ[j] for j in rows])
            rh = ex.rank([SQ[j] + [TQ[j]] for j in rows])
            ctx.exact(rs == rh, f"rows {rows}: exact rank S_R = {rs} < rank [S_R T_R] = {rh}: they do not meet")
            vals = P.S[rows] @ point + P.T[rows]
            ev.update({"n_failing": int(fail.size), "failing_subsets": idx[fail[:20]].tolist()})
            return _result(
                cid, Verdict.FALSIFIED, P, ctx,
                f"{fail.size} of {n_sub} (n+1)-subsets fail; rows {rows} meet at {_fmt(point)} "
                f"(rank S_R = {rank_S[k]} = rank [S_R T_R])",
                ev,
                {"rows": rows, "rank_S": int(rank_S[k]), "rank_ST": int(rank_H[k]), "common_point": point,
                 "row_values_at_point": vals, "in_P": bool(_verify_point(P, point)[0]),
                 "meaning": f"{n + 1} constraint hyperplanes pass through common_point"},
            )
        k = int(np.argmin(inconsistency))
        ev.update({"min_inconsistency": float(inconsistency[k]), "closest_subset": idx[k].tolist()})
        _exact_ranks(P, ctx, idx)
        if inconsistency[k] <= 100.0 * tol[k]:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"ranks pass but rows {idx[k].tolist()} almost meet (distance "
                           f"{inconsistency[k]:.3g} <= 100 tol): numerically borderline", ev)
        return _result(cid, Verdict.PROVED, P, ctx,
                       f"all {n_sub} (n+1)-subsets pass (no {n + 1} hyperplanes meet; closest rows "
                       f"{idx[k].tolist()}, inconsistency {inconsistency[k]:.3g})", ev)

    return _guarded(cid, P, body)


def _exact_ranks(P: Polytope, ctx: _Ctx, idx: np.ndarray) -> None:
    """Exact ``rank(S_R) < rank([S_R T_R])`` for every subset ``R`` (row of ``idx``)."""
    if len(idx) > MAX_EXACT_SUBSETS:
        ctx.exact(False, f"{len(idx)} subsets exceed the exact check's budget MAX_EXACT_SUBSETS = {MAX_EXACT_SUBSETS}")
        return
    SQ, TQ = ctx.qdata(P)
    for R in idx.tolist():
        H = [SQ[j] + [TQ[j]] for j in R]
        if ex.det(H) != 0:
            continue  # rank [S_R T_R] = n+1 > n >= rank S_R
        rs, rh = ex.rank([SQ[j] for j in R]), ex.rank(H)
        if not rs < rh:
            ctx.exact(False, f"rows {R}: exact rank S_R = {rs} = rank [S_R T_R] (they meet)")
            return
    ctx.exact(True, "ranks")
