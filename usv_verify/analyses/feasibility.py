"""Certificate-backed checks of Assumption 1, Lemma 1 and Remark 4 (section II.D, eq. 18-20).

Every check takes a :class:`~usv_verify.model.constraints.Polytope`
``P_a = {eta : S eta + T <= 0}`` (``S`` of shape ``(m, n)``) -- the paper's
four sets or any user-supplied one -- and returns a
:class:`~usv_verify.verdicts.CheckResult`:

* :func:`nonempty` -- ``assumption1.nonempty``: ``P_a`` is nonempty (Assumption 1);
* :func:`bounded` -- ``assumption.compact``: ``P_a`` is compact (stated after
  Assumption 2);
* :func:`rank_condition` -- ``assumption1.rank``: ``rank(S_sel) < rank([S_sel T_sel])``
  for every choice of ``l in [n+1, m]`` rows (Assumption 1);
* :func:`max_violated` -- ``lemma1.literal``: Lemma 1 as printed, at any ``eta``
  at most ``n`` constraints are violated;
* :func:`max_active` -- ``lemma1.active``: at any point of ``P_a`` at most ``n``
  constraints are active (the sound content of Lemma 1);
* :func:`max_near` -- ``lemma1.near-b2``: the constraints within ``b2`` of their
  boundary at one point of ``P_a`` fit in one group (what eq. 20 needs);
* :func:`groups_invertible` -- ``remark4.groups``: every group has an invertible
  ``S^i`` and ``N_c <= C(m, n)`` (Remark 4);
* :func:`check_all` -- all of them, in this order.

How a verdict is earned
-----------------------
* ``proved`` (strength ``rigorous``): a certificate re-verified in exact rational
  arithmetic by :mod:`usv_verify.analyses.exact` -- points ``S x + T <= 0``
  exactly, multipliers ``y >= 0`` with ``S^T y = c`` exactly (rounded from the
  solver and, where rounding breaks the equality, repaired on the solver's
  support), exact ranks and determinants. A result whose certificates pass the
  numpy re-verification below but not the exact one is reported
  ``not-refuted`` with strength ``numerical`` (evidence ``exact_verification``
  lists what failed). ``falsified`` is ``rigorous`` when its witness passes the
  exact check, else ``numerical``.
* Before the exact step: a certificate re-verified in numpy -- a point of ``P_a``, Farkas
  multipliers, LP dual multipliers (a bounding box, or that a set of rows cannot
  be violated / active / near together), or an exhaustive enumeration whose
  every positive answer carries a verified point and every negative answer a
  verified dual certificate. Dual certificates computed in floating point have
  a residual ``r = S^T y - c``; where it is not exactly zero, the evidence
  states the radius ``||eta|| <= R`` within which the certificate is rigorous
  (``min_certificate_radius``; ``None`` means every residual was exactly 0).
* ``falsified``: a witness (point, direction, rows) re-verified in numpy.
* ``inconclusive``: the check ran but cannot decide -- an empty ``P_a`` where
  the claim is vacuous, an LP value inside the ambiguity band, or an
  enumeration budget (``max_lps``) exhausted.
* ``error``: the solver raised (``cvxpy.error.SolverError``), returned an
  unexpected status, or its answer failed re-verification. Never ``proved``.

Tolerances (explicit, module constants)
---------------------------------------
* A point ``x`` is in ``P_a`` when ``s_j x + t_j <= tol_j`` for every row with
  ``tol_j = FEAS_TOL (||s_j|| max(1, ||x||_inf) + |t_j|)``, the rounding scale
  of the row value; "active" means ``|s_j x + t_j| <= tol_j``.
* Literal Lemma 1: a set ``R`` of rows counts as simultaneously violable when
  ``max delta s.t. s_j eta + t_j >= delta ||s_j|| (j in R)`` exceeds
  ``VIOLATION_EPS = 1e-6`` (a distance, units of eta), and as impossible when
  the LP dual certifies ``delta <= 0``; anything else (an optimum in
  ``(0, eps]``, or in ``[-eps, 0]`` without a certificate) is ambiguous and
  turns a would-be ``proved`` into ``inconclusive``.
* Ranks: ``numpy.linalg.matrix_rank`` on row-normalised ``[S T]`` with
  ``tol = RANK_RTOL * max(1, sigma_max)``.

Two facts the checks rest on (proved here, in words)
----------------------------------------------------
* *(n+1)-subsets suffice for the rank condition.* ``rank(S_R) < rank([S_R T_R])``
  says (Rouche-Capelli) that ``S_R eta + T_R = 0`` has no solution, i.e. the
  hyperplanes of ``R`` have no common point. A solution for ``R`` solves every
  subset of ``R``, so a failing ``l``-subset (``l > n+1``) has failing
  ``(n+1)``-subsets; conversely a failing ``(n+1)``-subset is itself one of the
  ``l = n+1`` cases. Hence the condition for all ``l in [n+1, m]`` is
  equivalent to the condition for ``l = n+1`` alone.
* *The families enumerated are downward closed* (a subset of a simultaneously
  violable / active / near set is one too), so a level-wise (Apriori)
  enumeration that only extends members is exhaustive.

The rank condition implies ``lemma1.active`` but not conversely: it also
forbids ``n+1`` hyperplanes meeting *outside* ``P_a`` (e.g. redundant rows),
and it implies nothing about ``lemma1.literal`` (the hexagonal prism).

All LPs go through cvxpy with :data:`LP_SOLVER` (HiGHS). cvxpy warnings raised
during a solve are recorded in ``evidence["solver_warnings"]`` instead of being
raised or printed: they are part of the result a reader must see.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import sys
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from usv_verify import _validate as v
from usv_verify.analyses import exact as ex
from usv_verify.model.constraints import GroupSet, Polytope, constraint_groups
from usv_verify.errors import InvalidParameter
from usv_verify.verdicts import CheckResult, Strength, Verdict

__all__ = [
    "CLAIM_IDS",
    "LP_SOLVER",
    "FEAS_TOL",
    "RANK_RTOL",
    "VIOLATION_EPS",
    "MAX_LPS",
    "nonempty",
    "bounded",
    "rank_condition",
    "max_violated",
    "max_active",
    "max_near",
    "groups_invertible",
    "check_all",
]

CLAIM_IDS = {
    "assumption1.nonempty": "P_a = {eta : S eta + T <= 0} is nonempty (Assumption 1)",
    "assumption.compact": "P_a is compact (stated after Assumption 2)",
    "assumption1.rank": "rank(S_sel) < rank([S_sel T_sel]) for every l in [n+1, m] rows (Assumption 1)",
    "lemma1.literal": "for any eta at most n constraints are violated (Lemma 1 as printed)",
    "lemma1.active": "at any point of P_a at most n constraints are active (sound reading of Lemma 1)",
    "lemma1.near-b2": "rows within b2 of their boundary at one point of P_a fit in one group (eq. 20)",
    "remark4.groups": "every constraint group has invertible S^i and N_c <= C(m, n) (Remark 4)",
}

LP_SOLVER = "HIGHS"
FEAS_TOL = 1e-9  # relative; see _row_tol
RANK_RTOL = 1e-9  # relative to the largest singular value of the row-normalised [S T] block
VIOLATION_EPS = 1e-6  # distance (units of eta); ambiguity band of the literal Lemma 1 LP
MAX_LPS = 5000  # default enumeration budget per check (about 2 ms per LP with HiGHS)
MAX_RANK_SUBSETS = 2_000_000  # (n+1)-subsets examined by rank_condition

_OPTIMAL = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


class _CheckFailed(Exception):
    """The check itself failed (unexpected status, failed re-verification): Verdict.ERROR."""


# --------------------------------------------------------------------------
# Plumbing: solving, context, results
# --------------------------------------------------------------------------


@dataclass
class _Ctx:
    """Per-check bookkeeping: LP count and cvxpy warnings (reported, not raised)."""

    n_lps: int = 0
    solver_warnings: list[str] = field(default_factory=list)
    #: exact re-verification: certificates checked, how many needed a repair, what failed
    exact_checked: int = 0
    exact_repaired: int = 0
    exact_failures: list[str] = field(default_factory=list)
    #: exact check of a falsifying witness (None: none made; then the certificates above decide)
    witness_exact: bool | None = None
    _q: tuple | None = None

    def qdata(self, P: Polytope) -> tuple[ex.Mat, ex.Vec]:
        """``S`` and ``T`` of ``P`` as exact rationals (cached)."""
        if self._q is None or self._q[0] is not P:
            self._q = (P, ex.qmat(P.S), ex.qvec(P.T))
        return self._q[1], self._q[2]

    def exact(self, ok: bool, what: str, how: str = "exact", witness: bool = False) -> bool:
        """Record one exact re-verification of a certificate the verdict rests on (``witness``: of the
        falsifying witness alone, which decides the strength of a ``falsified``)."""
        if witness:
            self.witness_exact = bool(ok)
            if not ok:
                self.exact_failures.append(f"witness: {what}")
            return ok
        self.exact_checked += 1
        if ok and how == "repaired":
            self.exact_repaired += 1
        if not ok and len(self.exact_failures) < 20:
            self.exact_failures.append(what)
        elif not ok:
            self.exact_failures[-1] = f"... and more (last: {what})"
        return ok


@contextlib.contextmanager
def _c_stdout_silenced():
    """HiGHS prints a licence banner on C-level stdout once per process; keep it out of
    our stdout (which may be a JSON document)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured stdout (pytest): nothing to protect
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _solve(problem: cp.Problem, ctx: _Ctx) -> str:
    """Solve ``problem`` with :data:`LP_SOLVER`; returns the cvxpy status.

    Warnings cvxpy emits during the solve (e.g. "Solution may be inaccurate")
    are recorded into ``ctx`` for the evidence; re-verification decides whether
    the answer is usable, so a warning alone neither raises nor is lost.
    """
    ctx.n_lps += 1
    with warnings.catch_warnings(record=True) as caught, _c_stdout_silenced():
        warnings.simplefilter("always")
        problem.solve(solver=LP_SOLVER)
    for w in caught:
        msg = f"{w.category.__name__}: {w.message}"
        if msg not in ctx.solver_warnings and len(ctx.solver_warnings) < 20:
            ctx.solver_warnings.append(msg)
    return problem.status


def _value(var: cp.Expression | cp.Constraint, what: str) -> np.ndarray:
    val = var.dual_value if isinstance(var, cp.Constraint) else var.value
    if val is None:
        raise _CheckFailed(f"the solver returned no value for {what}")
    arr = np.atleast_1d(np.asarray(val, dtype=float))
    if not np.all(np.isfinite(arr)):
        raise _CheckFailed(f"the solver returned a non-finite value for {what}: {arr.tolist()}")
    return arr


def _check_polytope(P) -> Polytope:
    if not isinstance(P, Polytope):
        raise InvalidParameter(
            "P", type(P).__name__,
            "must be a usv_verify.model.constraints.Polytope (build one with Polytope(S=..., T=...))",
        )
    return P


def _check_budget(max_lps) -> int:
    if isinstance(max_lps, bool) or not isinstance(max_lps, (int, np.integer)) or max_lps < 1:
        raise InvalidParameter("max_lps", max_lps, "must be an integer >= 1")
    return int(max_lps)


def _fmt(x: np.ndarray) -> list[float]:
    """Rounded for summaries (6 decimals, no ``-0.0``); the evidence keeps full precision."""
    return (np.round(np.asarray(x, dtype=float), 6) + 0.0).tolist()


def _label(P: Polytope) -> str:
    return P.name or f"P (m={P.m}, n={P.n})"


def _json(x: Any) -> Any:
    """numpy -> plain Python, recursively, so evidence is JSON-serialisable."""
    if isinstance(x, dict):
        return {str(k): _json(val) for k, val in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(val) for val in x]
    if isinstance(x, np.ndarray):
        return _json(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        xf = float(x)
        return xf if math.isfinite(xf) else None
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def _result(
    claim_id: str,
    verdict: Verdict,
    P: Polytope,
    ctx: _Ctx,
    summary: str,
    evidence: dict[str, Any] | None = None,
    witness: dict[str, Any] | None = None,
) -> CheckResult:
    ev = {"polytope": P.name, "m": P.m, "n": P.n, "solver": LP_SOLVER, "n_lps": ctx.n_lps}
    ev.update(evidence or {})
    ev["solver_warnings"] = list(ctx.solver_warnings)
    exact_ok = ctx.exact_checked > 0 and not ctx.exact_failures
    if verdict is Verdict.FALSIFIED and ctx.witness_exact is not None:
        exact_ok = ctx.witness_exact
    ev["exact_verification"] = {"certificates_checked": ctx.exact_checked, "repaired": ctx.exact_repaired,
                                "failures": list(ctx.exact_failures), "passed": exact_ok,
                                "arithmetic": "fractions.Fraction / flint.fmpq_mat (exact rationals)"}
    strength = Strength.NUMERICAL
    if verdict in (Verdict.PROVED, Verdict.FALSIFIED) and exact_ok:
        strength = Strength.RIGOROUS
    elif verdict is Verdict.PROVED:
        verdict = Verdict.NOT_REFUTED
        why = (f"exact re-verification failed: {ctx.exact_failures[0]}" if ctx.exact_failures
               else "no certificate was re-verified exactly")
        summary = f"{summary} [numerical only, not proved: {why}]"
        ev["downgraded_from"] = "proved"
    return CheckResult(
        claim_id=claim_id,
        verdict=verdict,
        summary=f"{_label(P)}: {summary}",
        evidence=_json(ev),
        witness=None if witness is None else _json(witness),
        strength=strength,
    )


def _guarded(claim_id: str, P: Polytope, body: Callable[[_Ctx], CheckResult]) -> CheckResult:
    """Run ``body``; solver failures and failed re-verifications become Verdict.ERROR."""
    ctx = _Ctx()
    if LP_SOLVER not in cp.installed_solvers():
        return _result(
            claim_id, Verdict.ERROR, P, ctx,
            f"LP solver {LP_SOLVER} is not installed (cvxpy has {cp.installed_solvers()}); install highspy",
        )
    try:
        return body(ctx)
    except cp.error.SolverError as err:
        return _result(claim_id, Verdict.ERROR, P, ctx, f"solver failure: {err}", {"error": str(err)})
    except _CheckFailed as err:
        return _result(claim_id, Verdict.ERROR, P, ctx, f"check failed: {err}", {"error": str(err)})
    except np.linalg.LinAlgError as err:
        return _result(claim_id, Verdict.ERROR, P, ctx, f"linear algebra failure: {err}", {"error": str(err)})


# --------------------------------------------------------------------------
# Tolerances and numpy re-verification
# --------------------------------------------------------------------------


def _row_tol(P: Polytope, x: np.ndarray) -> np.ndarray:
    """Per-row tolerance ``FEAS_TOL (||s_j|| max(1, ||x||_inf) + |t_j|)``, units of ``s_j x + t_j``."""
    scale = max(1.0, float(np.max(np.abs(x))))
    return FEAS_TOL * (P.row_norms * scale + np.abs(P.T))


def _verify_point(P: Polytope, x: np.ndarray) -> tuple[bool, float]:
    """``x in P_a`` up to :func:`_row_tol`; returns (ok, max row value / tol_j)."""
    vals = P.values(x)
    ratio = float(np.max(vals / _row_tol(P, x)))
    return bool(np.all(np.isfinite(vals)) and ratio <= 1.0), ratio


def _certificate_radius(slack: float, residual: np.ndarray) -> float | None:
    """Radius within which ``slack + r . eta`` keeps its sign: ``slack / ||r||`` (None: r == 0)."""
    rho = float(np.linalg.norm(residual))
    return None if rho == 0.0 else slack / rho


# --------------------------------------------------------------------------
# Assumption 1: nonempty
# --------------------------------------------------------------------------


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
    status = _solve(prob, ctx)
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
    status = _solve(prob, ctx)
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


# --------------------------------------------------------------------------
# Compactness
# --------------------------------------------------------------------------


def _cone_direction(P: Polytope, c: np.ndarray, ctx: _Ctx) -> np.ndarray | None:
    """``d`` with ``S d <= 0``, ``||d||_inf <= 1`` maximising ``c . d``; None if ``max c.d = 0``."""
    d = cp.Variable(P.n)
    prob = cp.Problem(cp.Maximize(c @ d), [P.S @ d <= 0, d <= 1, d >= -1])
    status = _solve(prob, ctx)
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
        status = _solve(prob, ctx)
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
                status = _solve(prob, ctx)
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


# --------------------------------------------------------------------------
# Assumption 1: rank condition
# --------------------------------------------------------------------------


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


MAX_EXACT_SUBSETS = 50_000  # (n+1)-subsets the exact rank check examines (pure Python)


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


# --------------------------------------------------------------------------
# Exhaustive level-wise enumeration of downward-closed row families
# --------------------------------------------------------------------------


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
        status = _solve(self.prob, ctx)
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
        status = _solve(self.prob, ctx)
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


def _empty_vacuous(cid: str, P: Polytope, ctx: _Ctx, feas: _Feasibility) -> CheckResult:
    return _result(cid, Verdict.INCONCLUSIVE, P, ctx,
                   "P_a is empty (see assumption1.nonempty): the claim about its points is vacuous",
                   {"empty": True, "farkas_rows": feas.witness["rows"] if feas.witness else None})


# --------------------------------------------------------------------------
# Lemma 1, three readings
# --------------------------------------------------------------------------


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


# --------------------------------------------------------------------------
# Remark 4: groups
# --------------------------------------------------------------------------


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


def check_all(P: Polytope, b2: float, max_lps: int = MAX_LPS) -> list[CheckResult]:
    """All seven checks of this module on ``P`` (``b2`` for :func:`max_near`), in the order of :data:`CLAIM_IDS`."""
    P = _check_polytope(P)
    b2 = v.positive("b2", b2)
    return [
        nonempty(P),
        bounded(P),
        rank_condition(P),
        max_violated(P, max_lps=max_lps),
        max_active(P, max_lps=max_lps),
        max_near(P, b2, max_lps=max_lps),
        groups_invertible(P),
    ]
