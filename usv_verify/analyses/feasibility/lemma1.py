"""Lemma 1 (section II.D) in three readings, each by exhaustive enumeration of row sets with certificates.

* :func:`max_violated` -- ``lemma1.literal``: at any ``eta`` at most ``n``
  constraints are violated (Lemma 1 as printed);
* :func:`max_active` -- ``lemma1.active``: at any point of ``P_a`` at most ``n``
  constraints are active (the sound content of Lemma 1);
* :func:`max_near` -- ``lemma1.near-b2``: the constraints within ``b2`` of their
  boundary at one point of ``P_a`` fit in one group (what eq. 20 needs).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from usv_verify import _validate as v
from usv_verify.analyses import exact as ex
from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import GroupSet, Polytope, constraint_groups
from usv_verify.verdicts import CheckResult, Verdict

from .assumption1 import _Feasibility, _feasibility
from .certificate_check import (
    FEAS_TOL, _check_budget, _check_polytope, _CheckFailed, _Ctx, _fmt, _guarded, _result,
)
from .enumeration import MAX_LPS, _levelwise, _SlackLP, _ViolationLP

__all__ = ["VIOLATION_EPS", "max_violated", "max_active", "max_near"]

VIOLATION_EPS = 1e-6  # distance (units of eta); ambiguity band of the literal Lemma 1 LP


def _empty_vacuous(cid: str, P: Polytope, ctx: _Ctx, feas: _Feasibility) -> CheckResult:
    return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                   "P_a is empty (see assumption1.nonempty): the claim about its points is vacuous",
                   {"empty": True, "farkas_rows": feas.witness["rows"] if feas.witness else None})


def max_violated(P: Polytope, eps: float = VIOLATION_EPS, max_lps: int = MAX_LPS) -> CheckResult:
    """``lemma1.literal``: the largest number of constraints violated at one ``eta`` (Lemma 1 as printed).

    A row set ``R`` is simultaneously violable iff the LP
    ``max delta s.t. s_j eta + t_j >= delta ||s_j|| (j in R), delta <= 1`` has
    ``delta* > 0``; it is counted when ``delta* > eps`` (point re-verified in
    numpy: every row of ``R`` has ``s_j eta + t_j > 0``), certified impossible
    when ``delta* < -eps`` (dual multipliers re-verified) and ambiguous
    otherwise. All subsets are enumerated level-wise (exhaustive).

    ``falsified`` when more than ``n`` rows are violated at the witness point
    (count recomputed in numpy over all rows), ``proved`` when the complete
    enumeration finds at most ``n`` and nothing ambiguous. This does not need
    ``P_a`` nonempty: violations are about all of ``R^n``.

    Parameters
    ----------
    P : Polytope
    eps : float
        Margin (distance, units of eta) for "violated" and the ambiguity band (> 0).
    max_lps : int
        LP budget; when exhausted the result is ``inconclusive`` unless a witness was found.
    """
    P = _check_polytope(P)
    eps = v.positive("eps", eps)
    max_lps = _check_budget(max_lps)
    cid = "lemma1.literal"

    def body(ctx: _Ctx) -> CheckResult:
        lp = _ViolationLP(P)
        en = _levelwise(P.m, lambda R: lp.test(R, ctx, eps), ctx, max_lps, P.m)
        best = en.largest()
        k_max = 0 if best is None else len(best.rows)
        ev = {"max_violated": k_max, "eps": eps, **en.evidence()}
        if best is not None:
            vals = P.values(best.point)
            violated = np.flatnonzero(vals > 0.0)
            ev.update({"argmax_rows": list(best.rows), "argmax_point": best.point})
            if violated.size > P.n:
                n_exact = sum(1 for val in ex.row_values(*ctx.qdata(P), ex.qvec(best.point)) if val > 0)
                ctx.exact(n_exact > P.n, f"at the witness point only {n_exact} rows are violated exactly",
                          witness=True)
                return _result(
                    cid, Verdict.FALSIFIED, P, ctx,
                    f"{violated.size} > n = {P.n} constraints violated at eta = {_fmt(best.point)} "
                    f"(rows {violated.tolist()}; max over all eta {'=' if en.complete else '>='} {k_max})",
                    ev,
                    {"eta": best.point, "violated_rows": violated.tolist(), "row_values": vals,
                     "n_violated": int(violated.size), "n": P.n},
                )
        if not en.complete:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"LP budget max_lps = {max_lps} exhausted; max violated >= {k_max} so far", ev)
        if en.ambiguous:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"{len(en.ambiguous)} row sets have violation margin within +-{eps:g} "
                           f"(e.g. rows {list(en.ambiguous[0][0])}); max with margin > eps is {k_max}", ev)
        ctx.exact(True, "exhaustive enumeration (downward-closed family)")
        return _result(cid, Verdict.PROVED, P, ctx,
                       f"at most {k_max} <= n = {P.n} constraints are violated at any eta "
                       f"(exhaustive, {ctx.n_lps} LPs)", ev)

    return _guarded(cid, P, body)


def _exact_active(P: Polytope, ctx: _Ctx, rows: list[int], x: np.ndarray) -> None:
    """Exact: a point of ``P_a`` where every row of ``rows`` is active (solved exactly from ``x``)."""
    SQ, TQ = ctx.qdata(P)
    xq = ex.qvec(x)
    vals = ex.row_values(SQ, TQ, xq)
    if not (all(vals[j] == 0 for j in rows) and max(vals) <= 0):
        A = [SQ[j] for j in rows]
        sol = ex.solve_on_support(A, [-TQ[j] for j in rows], xq, list(range(P.n)))
        xq = sol if sol is not None else xq
        vals = ex.row_values(SQ, TQ, xq)
    ctx.exact(all(vals[j] == 0 for j in rows) and max(vals) <= 0,
              f"rows {rows}: no exact point of P_a with all of them active", witness=True)


def max_active(P: Polytope, max_lps: int = MAX_LPS) -> CheckResult:
    """``lemma1.active``: the largest number of constraints active at one point of ``P_a``.

    ``R`` is simultaneously active iff
    ``min_{eta in P_a} max_{j in R} -(s_j eta + t_j)/||s_j||`` is 0; it is
    counted when the LP value is within :func:`_row_tol` (point re-verified:
    ``|s_j eta + t_j| <= tol_j`` on ``R``, ``<= tol_j`` elsewhere), otherwise
    certified impossible by dual multipliers. ``proved`` when the exhaustive
    enumeration gives at most ``n``; ``falsified`` with the point otherwise.
    The rank condition implies this claim; the converse fails (hyperplanes may
    meet outside ``P_a``). Empty ``P_a``: ``inconclusive`` (vacuous).
    """
    P = _check_polytope(P)
    max_lps = _check_budget(max_lps)
    cid = "lemma1.active"

    def body(ctx: _Ctx) -> CheckResult:
        feas = _feasibility(P, ctx)
        if feas.kind == "empty":
            return _empty_vacuous(cid, P, ctx, feas)
        lp = _SlackLP(P, np.asarray(P.row_norms))
        en = _levelwise(P.m, lambda R: lp.test(R, ctx, 0.0), ctx, max_lps, P.m)
        best = en.largest()
        k_max = 0 if best is None else len(best.rows)
        ev = {"max_active": k_max, "feas_tol": FEAS_TOL, **en.evidence()}
        if best is not None:
            ev.update({"argmax_rows": list(best.rows), "argmax_point": best.point})
        if k_max > P.n:
            _exact_active(P, ctx, list(best.rows), best.point)
            return _result(
                cid, Verdict.FALSIFIED, P, ctx,
                f"{k_max} > n = {P.n} constraints active at eta = {_fmt(best.point)} "
                f"(rows {list(best.rows)})",
                ev,
                {"eta": best.point, "active_rows": list(best.rows), "row_values": P.values(best.point), "n": P.n},
            )
        if not en.complete:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"LP budget max_lps = {max_lps} exhausted; max active >= {k_max} so far", ev)
        if en.ambiguous:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"{len(en.ambiguous)} row sets are borderline active (e.g. rows "
                           f"{list(en.ambiguous[0][0])})", ev)
        ctx.exact(True, "exhaustive enumeration (downward-closed family)")
        return _result(cid, Verdict.PROVED, P, ctx,
                       f"at most {k_max} <= n = {P.n} constraints are active at any point of P_a "
                       f"(exhaustive, {ctx.n_lps} LPs)", ev)

    return _guarded(cid, P, body)


def _group_rowsets(P: Polytope) -> tuple[list[frozenset[int]], str | None]:
    try:
        gs: GroupSet = constraint_groups(P)
    except InvalidParameter as err:
        return [], str(err)
    return [frozenset(int(r) for r in g.rows) for g in gs.groups], None


def max_near(P: Polytope, b2: float, max_lps: int = MAX_LPS) -> CheckResult:
    """``lemma1.near-b2``: rows within ``b2`` of their boundary at one point of ``P_a`` fit in one group.

    A row set ``R`` is *near together* when some ``eta in P_a`` has
    ``-b2 <= s_j eta + t_j <= 0`` for all ``j in R`` -- the closed condition
    ``x_j >= -b2`` of eq. 20, in the units of ``x^i = S^i eta + T^i`` (rows
    **not** normalised). The claim holds when every such ``R`` has at most
    ``n`` rows and lies inside one group of :func:`constraint_groups`
    (invertible ``S^i``); it fails when two parallel rows (a narrow strip) or
    ``n+1`` rows can be near together.

    Because the rows are not normalised, the answer depends on how each row
    is scaled: multiplying ``(s_j, t_j)`` by ``c > 0`` leaves ``P_a`` unchanged
    but multiplies that row's ``x_j`` by ``c``; a row scaled small enough is
    "near" everywhere. For unit-normal rows ``b2`` is a distance (m or rad).

    Near sets are enumerated level-wise up to size ``n+1`` (enough to decide).
    The evidence adds ``critical_b2``: the smallest ``b2`` at which the claim
    fails, ``min`` over minimal bad row sets of their LP value (LP values, not
    re-certified). At ``b2 == critical_b2`` (a tie) the closed reading fails
    while the open one (``x_j > -b2``) holds; the summary says so.

    Parameters
    ----------
    P : Polytope
    b2 : float
        The outer threshold of eq. 20 (> 0), units of ``s_j eta + t_j``.
    max_lps : int
        LP budget.
    """
    P = _check_polytope(P)
    b2 = v.positive("b2", b2)
    max_lps = _check_budget(max_lps)
    cid = "lemma1.near-b2"

    def body(ctx: _Ctx) -> CheckResult:
        feas = _feasibility(P, ctx)
        if feas.kind == "empty":
            return _empty_vacuous(cid, P, ctx, feas)
        groups, group_err = _group_rowsets(P)

        def good(R) -> bool:
            return len(R) <= P.n and any(set(R) <= g for g in groups)

        lp = _SlackLP(P, np.ones(P.m))
        en = _levelwise(P.m, lambda R: lp.test(R, ctx, b2), ctx, max_lps, P.n + 1)
        # critical b2 over minimal bad sets (all proper subsets good), size <= n+1
        crit, crit_rows, crit_point = math.inf, None, None
        n_minimal_bad, crit_complete = 0, True
        for k in range(1, P.n + 2):
            for R in itertools.combinations(range(P.m), k):
                if good(R) or not all(good(R[:i] + R[i + 1:]) for i in range(k) if k > 1):
                    continue
                if ctx.n_lps >= max_lps:
                    crit_complete = False
                    break
                n_minimal_bad += 1
                w_star, x = lp.solve(R, ctx)
                if w_star < crit:
                    crit, crit_rows, crit_point = w_star, list(R), x
        crit = max(crit, 0.0) + 0.0  # LP round-off below 0 (and -0.0) reads as 0
        ev = {"b2": b2, "critical_b2": crit, "critical_rows": crit_rows, "critical_point": crit_point,
              "critical_b2_complete": crit_complete, "n_minimal_bad_sets": n_minimal_bad,
              "n_groups": len(groups), "group_error": group_err, **en.evidence()}
        bad = [mb for R, mb in en.members.items() if not good(R)]
        best = en.largest()
        ev["max_near"] = 0 if best is None else len(best.rows)
        ev["max_near_is_lower_bound"] = ev["max_near"] > P.n  # enumeration stops at n+1 rows
        if bad:
            mb = min(bad, key=lambda b: (len(b.rows), b.value, b.rows))
            vals = P.values(mb.point)
            why = (f"{len(mb.rows)} > n = {P.n} rows" if len(mb.rows) > P.n
                   else "these rows are in no common group (S^i singular)")
            SQ, TQ = ctx.qdata(P)
            near_ok = False
            for cand in ex.repair_point(SQ, TQ, mb.point):
                vq = ex.row_values(SQ, TQ, cand)
                if max(vq) <= 0 and all(vq[j] >= -ex.q(b2) for j in mb.rows):
                    near_ok = True
                    break
            ctx.exact(near_ok, f"rows {list(mb.rows)}: the witness point is not exactly in P_a within b2 of them",
                      witness=True)
            tie = abs(crit - b2) <= 1e-9 * max(1.0, b2)
            note = ("; a tie: b2 == critical_b2, so the open reading x_j > -b2 holds" if tie
                    else f"; it holds only for b2 < critical_b2 = {crit:.6g}")
            return _result(
                cid, Verdict.FALSIFIED, P, ctx,
                f"rows {list(mb.rows)} are within b2 = {b2:g} of their boundaries at eta = "
                f"{_fmt(mb.point)}: {why}{note}",
                {**ev, "tie": tie},
                {"eta": mb.point, "near_rows": list(mb.rows), "row_values": vals, "b2": b2,
                 "groups_containing": [sorted(g) for g in groups if set(mb.rows) <= g]},
            )
        if not en.complete:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"LP budget max_lps = {max_lps} exhausted before the enumeration finished", ev)
        if en.ambiguous:
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           f"{len(en.ambiguous)} row sets are borderline near (e.g. rows "
                           f"{list(en.ambiguous[0][0])})", ev)
        if crit <= b2:
            raise _CheckFailed(f"enumeration found no bad near set but critical_b2 = {crit:.6g} <= b2 = {b2:g}")
        scope = (f"holds for every b2 < critical_b2 = {crit:.6g}" if math.isfinite(crit)
                 else "no row set can ever be bad: holds for every b2")
        ctx.exact(True, "exhaustive enumeration (downward-closed family)")
        return _result(cid, Verdict.PROVED, P, ctx,
                       f"at most {ev['max_near']} rows are within b2 = {b2:g} together, always inside one group "
                       f"({scope})", ev)

    return _guarded(cid, P, body)

