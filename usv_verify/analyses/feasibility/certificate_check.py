"""The machinery of one certificate check of a set (Assumption 1, Lemma 1, Remark 4): LP, tolerances, verdict.

Every check of :mod:`usv_verify.analyses.feasibility` solves its LPs through
:func:`_solve` (cvxpy, :data:`LP_SOLVER`; warnings recorded, not raised),
re-verifies answers with the tolerances below (:func:`_row_tol`,
:func:`_verify_point`, :func:`_certificate_radius`), records the exact
re-verifications in a :class:`_Ctx` and reports a
:class:`~usv_verify.verdicts.CheckResult` through :func:`_result` (the strength
``rigorous`` only when the exact step passed; evidence in the package's one
JSON encoding, :func:`usv_verify._json.jsonable`). :func:`_guarded` turns solver
failures and failed re-verifications into ``error``. The other modules look
:func:`_solve` up here at call time (``certificate_check._solve``), so a test
can plant a corrupting solver in one place.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from usv_verify._json import jsonable
from usv_verify.analyses import exact as ex
from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import Polytope
from usv_verify.verdicts import CheckResult, Strength, Verdict

__all__ = ["LP_SOLVER", "FEAS_TOL"]

LP_SOLVER = "HIGHS"
FEAS_TOL = 1e-9  # relative; see _row_tol

_OPTIMAL = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


class _CheckFailed(Exception):
    """The check itself failed (unexpected status, failed re-verification): Verdict.ERROR."""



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
        evidence=jsonable(ev),
        witness=None if witness is None else jsonable(witness),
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

