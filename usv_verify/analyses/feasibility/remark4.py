"""Remark 4 (section II.D): the constraint groups of a set have invertible ``S^i`` and ``N_c <= C(m, n)``.

:func:`groups_invertible` (``remark4.groups``) checks the groups of
:func:`usv_verify.model.constraints.constraint_groups` (numpy, then exact
determinants) and that every row is in some group (else eq. 20 never monitors it).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from usv_verify.analyses import exact as ex
from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.verdicts import CheckResult, Verdict

from .certificate_check import _check_polytope, _CheckFailed, _Ctx, _guarded, _result

__all__ = ["groups_invertible"]


def groups_invertible(P: Polytope, cond_max: float = 1e8) -> CheckResult:
    """``remark4.groups``: the groups of :func:`constraint_groups` have invertible ``S^i``, ``N_c <= C(m, n)``.

    Each ``S_inv`` is re-verified (``||S^i S_inv - I||_max <= 1e-9 cond``) and
    every row must belong to at least one group (else that constraint is never
    monitored by the switch of eq. 20). For ``m < n`` Remark 4 gives one
    non-square group (``N_c = 1``): checked for full row rank instead.
    ``falsified`` when no group exists or a row is uncovered.
    """
    P = _check_polytope(P)
    cid = "remark4.groups"

    def body(ctx: _Ctx) -> CheckResult:
        m, n = P.m, P.n
        rank = int(np.linalg.matrix_rank(P.S))
        try:
            gs = constraint_groups(P, cond_max=cond_max)
        except InvalidParameter as err:
            if err.name == "cond_max":
                raise
            rq = ex.rank(ex.qmat(P.S))
            ctx.exact(rq < min(m, n), f"exact rank S = {rq}: S has full rank, groups exist")
            return _result(cid, Verdict.FALSIFIED, P, ctx, f"no constraint group: {err}", {"rank_S": rank},
                           {"rank_S": rank, "n": n, "reason": str(err)})
        SQ, _ = ctx.qdata(P)
        if m < n:
            ok = gs.n_groups == 1 and rank == m
            ctx.exact(ex.rank(SQ) == rank, f"exact rank S = {ex.rank(SQ)} differs from numpy's {rank}")
            return _result(cid, Verdict.PROVED if ok else Verdict.FALSIFIED, P, ctx,
                           f"m = {m} < n = {n}: one non-square group (Remark 4: N_c = 1), rank S = {rank}",
                           {"n_groups": gs.n_groups, "rank_S": rank},
                           None if ok else {"rank_S": rank, "m": m})
        conds = []
        for g in gs.groups:
            sv = np.linalg.svd(g.S, compute_uv=False)
            cond = float(sv[0] / sv[-1])
            err = float(np.max(np.abs(g.S @ g.S_inv - np.eye(n))))
            if not err <= 1e-9 * max(1.0, cond):
                raise _CheckFailed(f"group {list(g.rows)}: ||S^i S_inv - I|| = {err:.3g} (cond {cond:.3g})")
            ctx.exact(ex.det([SQ[j] for j in g.rows]) != 0, f"group {list(g.rows)}: exact det S^i = 0")
            conds.append(cond)
        n_c, bound = gs.n_groups, math.comb(m, n)
        covered = set().union(*(set(g.rows) for g in gs.groups))
        uncovered = sorted(set(range(m)) - covered)
        ev = {"n_groups": n_c, "C(m,n)": bound, "n_singular_subsets": bound - n_c, "cond_max_allowed": cond_max,
              "cond_min": min(conds), "cond_max": max(conds), "groups": [list(g.rows) for g in gs.groups[:100]],
              "uncovered_rows": uncovered}
        if uncovered or n_c > bound:
            for j in uncovered[:5]:  # exact: every n-subset containing row j is singular
                others = [r for r in range(m) if r != j]
                sing = all(ex.det([SQ[r] for r in (j, *rest)]) == 0 for rest in itertools.combinations(others, n - 1))
                ctx.exact(sing, f"row {j} is in an exactly invertible n-subset (numerically excluded: ill-conditioned)")
            if not uncovered:
                ctx.exact(False, "N_c > C(m, n) is a bookkeeping fault, not an exact fact")
            return _result(cid, Verdict.FALSIFIED, P, ctx,
                           f"rows {uncovered} are in no group (never monitored by eq. 20)"
                           if uncovered else f"N_c = {n_c} > C(m, n) = {bound}",
                           ev, {"uncovered_rows": uncovered, "n_groups": n_c, "C(m,n)": bound})
        return _result(cid, Verdict.PROVED, P, ctx,
                       f"N_c = {n_c} <= C({m}, {n}) = {bound} groups, all S^i invertible "
                       f"(cond {min(conds):.3g}..{max(conds):.3g}), every row covered", ev)

    return _guarded(cid, P, body)

