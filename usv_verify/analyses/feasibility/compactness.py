"""Compactness of a set ``P_a`` (section II.D, stated after Assumption 2): a certified box, or a recession ray.

:func:`bounded` (``assumption.compact``): LP duals bound every coordinate (a
certified box, re-verified in exact rationals), or a recession direction
``d != 0`` with ``S d <= 0`` and a point of ``P_a`` falsify it.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from usv_verify.analyses import exact as ex
from usv_verify.model.constraints import Polytope
from usv_verify.verdicts import CheckResult, Verdict

from . import certificate_check as cc
from .assumption1 import _feasibility
from .certificate_check import FEAS_TOL, _check_polytope, _CheckFailed, _Ctx, _fmt, _guarded, _OPTIMAL, _result, _value

__all__ = ["bounded"]


def _cone_direction(P: Polytope, c: np.ndarray, ctx: _Ctx) -> np.ndarray | None:
    """``d`` with ``S d <= 0``, ``||d||_inf <= 1`` maximising ``c . d``; None if ``max c.d = 0``."""
    d = cp.Variable(P.n)
    prob = cp.Problem(cp.Maximize(c @ d), [P.S @ d <= 0, d <= 1, d >= -1])
    status = cc._solve(prob, ctx)
    if status not in _OPTIMAL:
        raise _CheckFailed(f"the recession-cone LP (feasible, bounded) returned status {status!r}")
    dv = _value(d, "direction d")
    if float(c @ dv) <= 1e-7:  # max c.d over the cone cut by the unit box: 0 iff no such direction
        return None
    sd = P.S @ dv
    if not np.all(sd <= FEAS_TOL * P.row_norms * float(np.max(np.abs(dv)))):
        raise _CheckFailed(f"recession direction d = {dv.tolist()} fails re-verification: max(S d) = {sd.max():.3g}")
    return dv


def _cone_certificates(P: Polytope, ctx: _Ctx) -> list[np.ndarray] | None:
    """For each ``c = +-e_i``: ``y >= 0`` with ``S^T y = c`` (so ``{S d <= 0} = {0}``); None if some fails."""
    out = []
    for c in np.vstack([np.eye(P.n), -np.eye(P.n)]):
        y = cp.Variable(P.m, nonneg=True)
        prob = cp.Problem(cp.Minimize(cp.sum(y)), [P.S.T @ y == c])
        status = cc._solve(prob, ctx)
        if status not in _OPTIMAL:
            return None
        y_c = np.clip(_value(y, "cone multipliers"), 0.0, None)
        if np.linalg.norm(P.S.T @ y_c - c) > FEAS_TOL * max(1.0, float(y_c @ P.row_norms)):
            return None
        out.append(y_c)
    return out


def _exact_dual(P: Polytope, ctx: _Ctx, y_float, c, what: str) -> ex.Vec | None:
    """Exact ``y >= 0`` with ``S^T y = c`` from the solver's ``y`` (then ``c . eta <= -y . T`` on ``P_a``)."""
    SQ, _ = ctx.qdata(P)
    A = [[SQ[j][i] for j in range(P.m)] for i in range(P.n)]
    y, how = ex.nonneg_solution(A, ex.qvec(c), y_float)
    ctx.exact(y is not None, f"{what}: no exact y >= 0 with S^T y = c near the solver's multipliers", how)
    return y


def bounded(P: Polytope) -> CheckResult:
    """``assumption.compact``: is ``P_a`` bounded (it is closed, so compact)?

    For every ``c = +-e_i`` the LP ``max c . eta`` over ``P_a`` is solved; its
    dual ``y >= 0``, ``S^T y = c`` (re-verified) bounds ``c . eta <= -y . T``.
    With dual residuals ``r`` the bound becomes ``c . eta <= -y.T + ||r||_1 B``
    for ``B = ||eta||_inf``, so ``B <= max(U, 0) / (1 - max ||r||_1)`` and the
    evidence gives that certified box besides the LP one. Falsified with a
    recession direction ``d != 0``, ``S d <= 0`` and a point ``eta0`` of
    ``P_a``: ``eta0 + k d`` stays in ``P_a`` for all ``k >= 0``.

    An empty ``P_a`` is trivially bounded; it is ``proved`` only when
    ``{S d <= 0} = {0}`` is certified (bounded for every ``T``), else
    ``inconclusive`` (the claim is vacuous; see ``assumption1.nonempty``).
    """
    P = _check_polytope(P)
    cid = "assumption.compact"

    def body(ctx: _Ctx) -> CheckResult:
        feas = _feasibility(P, ctx)
        if feas.kind == "empty":
            certs = _cone_certificates(P, ctx)
            if certs is not None:
                for k, (y_c, c) in enumerate(zip(certs, np.vstack([np.eye(P.n), -np.eye(P.n)]))):
                    _exact_dual(P, ctx, y_c, c, f"cone certificate {k}")
                return _result(cid, Verdict.PROVED, P, ctx,
                               "P_a is empty (trivially bounded); moreover y >= 0, S^T y = +-e_i certify "
                               "{S d <= 0} = {0}, so it is bounded for every T",
                               {"empty": True, "cone_certificates": certs})
            return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                           "P_a is empty, so trivially bounded: the claim is vacuous (Assumption 1 requires "
                           "nonempty); {S d <= 0} is not {0}, so no boundedness certificate independent of T",
                           {"empty": True})
        x0 = feas.point
        upper, lower, resid, gaps = np.empty(P.n), np.empty(P.n), [], []
        duals, exact_bound = {}, {}
        ok0, _ = ex.point_in(*ctx.qdata(P), ex.qvec(x0))
        x0_exact = bool(ok0)
        for sign, label in ((1.0, "+"), (-1.0, "-")):
            for i in range(P.n):
                c = sign * np.eye(P.n)[i]
                eta = cp.Variable(P.n)
                con = P.S @ eta + P.T <= 0
                prob = cp.Problem(cp.Maximize(c @ eta), [con])
                status = cc._solve(prob, ctx)
                if status not in _OPTIMAL:
                    d = _cone_direction(P, c, ctx)
                    if d is None:
                        raise _CheckFailed(
                            f"LP max {label}eta_{i} returned {status!r} but no recession direction with "
                            f"{label}d_{i} > 0 exists"
                        )
                    SQ, _ = ctx.qdata(P)
                    dq = ex.qvec(d)
                    d_ok = any(dq) and all(ex.dot(srow, dq) <= 0 for srow in SQ)
                    ctx.exact(d_ok and x0_exact, "recession direction: S d <= 0, d != 0 and the point in P_a "
                                                 "do not all hold exactly")
                    return _result(
                        cid, Verdict.FALSIFIED, P, ctx,
                        f"unbounded: eta0 + k d stays in P_a for all k >= 0 with d = {d.tolist()} "
                        f"(LP max {label}eta_{i}: {status})",
                        {"unbounded_coordinate": f"{label}eta_{i}", "lp_status": status},
                        {"direction": d, "point": x0, "S_d": P.S @ d,
                         "meaning": "S d <= 0 and d != 0: eta0 + k d in P_a for every k >= 0"},
                    )
                y = _value(con, f"dual of max {label}eta_{i}")
                if np.min(y) < -FEAS_TOL * max(1.0, float(np.max(np.abs(y)))):
                    raise _CheckFailed(f"dual multipliers of max {label}eta_{i} are negative: {y.tolist()}")
                y = np.clip(y, 0.0, None)
                y_q = _exact_dual(P, ctx, y, c, f"max {label}eta_{i}")
                if y_q is not None:
                    exact_bound[f"{label}eta_{i}"] = float(-ex.dot(y_q, ctx.qdata(P)[1]))
                r = P.S.T @ y - c
                bound = float(-y @ P.T)
                primal = float(c @ _value(eta, "eta"))
                (upper if sign > 0 else lower)[i] = sign * bound
                resid.append(float(np.sum(np.abs(r))))
                gaps.append(bound - primal)
                duals[f"{label}eta_{i}"] = y
        rho = max(resid)
        if rho >= 0.5:
            raise _CheckFailed(f"dual residuals too large for a certificate: max ||S^T y - c||_1 = {rho:.3g}")
        U = max(float(np.max(upper)), float(np.max(-lower)), 0.0)
        B = U / (1.0 - rho)
        cert_upper, cert_lower = upper + rho * B, lower - rho * B
        if not (np.all(x0 <= cert_upper + 1e-12 * (1 + B)) and np.all(x0 >= cert_lower - 1e-12 * (1 + B))):
            raise _CheckFailed(f"the point {x0.tolist()} of P_a lies outside the certified box")
        if min(gaps) < -1e-7 * (1 + B):
            raise _CheckFailed(f"dual bound below the primal optimum (gap {min(gaps):.3g}): inconsistent LP answers")
        return _result(
            cid, Verdict.PROVED, P, ctx,
            f"bounded: P_a within the box {_fmt(lower)} <= eta <= {_fmt(upper)}",
            {"box_lower": lower, "box_upper": upper, "certified_lower": cert_lower, "certified_upper": cert_upper,
             "exact_bounds": exact_bound, "max_dual_residual_l1": rho, "max_duality_gap": max(gaps),
             "dual_multipliers": duals},
        )

    return _guarded(cid, P, body)

