"""What makes a scenario file meaningful beyond its types: a nonempty set (Remark 4, an LP), the initial state, Remark 6.

:func:`_check_set`: at most the row limit, at least one invertible constraint
group (Remark 4) and ``P_a`` nonempty (eq. 18; a group's vertex proves it, else
one linear program, scipy's HiGHS, decides). :func:`_check_initial`: the
initial state lies in ``P_a`` and Remark 6 holds at ``t = 0`` (``|z| < k`` at
both levels with the controller engaged there).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from usv_verify import _validate as _limits
from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.model.controller import FilterInit, FtppcDesign
from usv_verify.model.reference import Reference

from .config_errors import _show
from .toml_reader import _Ctx

def _feasible_vertex(P: Polytope, groups) -> bool:
    """Some group's vertex ``-S_inv T`` satisfies every row (so the set is nonempty); numpy only."""
    if groups.groups[0].S_inv is None:
        return False
    S_inv = np.stack([g.S_inv for g in groups.groups])
    with np.errstate(all="ignore"):
        x = -np.einsum("gij,gj->gi", S_inv, groups.T)
        vals = x @ P.S.T + P.T
        scale = np.abs(x) @ np.abs(P.S).T + np.abs(P.T) + 1.0
    return bool(np.any(np.all(np.isfinite(vals) & (vals <= 1e-9 * scale), axis=1)))


def _check_set(ctx: _Ctx, P: Polytope, form_key: str) -> int:
    """At most the row limit, at least one invertible constraint group (Remark 4), and nonempty.

    With a group the set is pointed (rank S = n), so it is nonempty exactly when some basic solution
    is feasible: a group's vertex that satisfies every row proves it without an LP. Otherwise (no
    feasible vertex among the well-conditioned groups, or fewer rows than coordinates) one linear
    program decides (scipy's HiGHS, imported only then). Returns the number of groups.
    """
    if P.m > _limits.MAX_CONSTRAINT_ROWS:
        ctx.fail(form_key, f"{P.m} rows", f"at most {_limits.MAX_CONSTRAINT_ROWS} constraint rows (the groups of "
                 f"Remark 4 are every {P.n}-row subset, C({P.m}, {P.n}) = {math.comb(P.m, P.n)}; docs/limits.md)")
    try:
        with np.errstate(all="ignore"):
            groups = constraint_groups(P)
    except InvalidParameter as err:
        ctx.fail(form_key, P.S.tolist(), err.allowed)
    except (ValueError, ArithmeticError) as err:  # numpy's LinAlgError is a ValueError
        ctx.fail(form_key, P.S.tolist(), f"the constraint groups cannot be formed ({err}); rescale S and T")
    if _feasible_vertex(P, groups):
        return groups.n_groups
    from scipy.optimize import linprog

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        res = linprog(np.zeros(P.n), A_ub=P.S, b_ub=-P.T, bounds=[(None, None)] * P.n, method="highs")
    if res.status == 2:
        ctx.fail("set", P.name, "the set {eta : S eta + T <= 0} is empty (the linear program is infeasible); "
                 "its constraints contradict each other", show_value=False)
    ok = False
    if res.status == 0 and res.x is not None and np.all(np.isfinite(res.x)):
        x = np.asarray(res.x)
        scale = np.abs(P.S) @ np.abs(x) + np.abs(P.T) + 1.0
        ok = bool(np.all(P.S @ x + P.T <= 1e-9 * scale))
    if not ok:
        ctx.fail("set", P.name, f"cannot decide whether the set is nonempty (linprog status {res.status}: "
                 f"{res.message}); rescale S and T", show_value=False)
    return groups.n_groups


def _check_initial(ctx: _Ctx, key: str, shown: Any, P: Polytope, design: FtppcDesign, reference: Reference,
                   eta0: np.ndarray, V0: np.ndarray) -> None:
    """The initial state lies in P_a, and Remark 6 holds at t = 0 (``|z| < k`` at both levels)."""
    with np.errstate(all="ignore"):
        values = P.values(eta0)
    scale = P.row_norms
    if not np.all(values <= 0.0):
        j = int(np.argmax(values / scale))
        ctx.fail(key, shown, f"the initial state eta0 = {_show(eta0.tolist())} lies outside the set {P.name}: "
                 f"row {j} gives S[{j}] . eta0 + T[{j}] = {values[j]:.6g} > 0")
    with np.errstate(all="ignore"):
        eta_d, eta_d_dot = reference.evaluate(0.0)
        e, v = eta0[None, :], V0[None, :]
        state = design.engage(design.initial_state(1), np.array([True]), 0.0, e, v, eta_d, eta_d_dot,
                              restart_clock=False, init=FilterInit.ALPHA)
        out = design.output(0.0, e, v, eta_d, eta_d_dot, state)
    g = design.gains
    dofs = {"eta": ("x", "y", "phi"), "V": ("u", "v", "r")}
    for level, z, k, err, psi in (("eta", out.z_eta[0], g.k_eta, out.e_eta[0], out.psi_eta[0]),
                                  ("V", out.z_V[0], g.k_V, out.e_V[0], out.psi_V[0])):
        bad = np.flatnonzero(~(np.abs(z) < k))
        if bad.size:
            j = int(bad[0])
            zj = "undefined (|e| >= psi, outside the funnel)" if not np.isfinite(z[j]) else f"{abs(z[j]):.6g}"
            if key == "initial.eta0" and level == "V":
                key, shown = "initial.V0", V0.tolist()
            ctx.fail(key, shown,
                     f"Remark 6 fails at t = 0: |z_{level}[{dofs[level][j]}]| = {zj} >= k_{level} = {k:g} "
                     f"(|e_{level}| = {abs(err[j]):.6g}, psi_{level}(0) = {psi[j]:.6g}); start closer to the "
                     f"reference or raise controller.k_{level}")
    if not bool(out.valid[0]):
        ctx.fail(key, shown, "the controller output at t = 0 is not finite")

