"""The shared-mode loop with a snapshot at every engagement of the autonomy, compiled (the hand-over collection).

:func:`usv_verify.analyses.handover.states.collect_handovers` runs shared-mode trajectories in the numpy
engine with a subclass of its loop that records, at every engagement, the full state (time, eta, V, the
reference, the controller state before and after the engagement, the switch) and times every hold of the
autonomy (to the hand-back, or censored at the horizon). This module runs the compiled engine's loop
(:func:`usv_verify.sim.compiled._run_row`, the same phases in the same order) with those records added, so
that the two agree to rounding. :func:`run_with_snapshots` returns the
:class:`~usv_verify.sim.types.SimResult` and the records as arrays; ``None`` when a row engages more often
than the records hold (the caller then runs the numpy loop).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from . import compiled as _c
from . import compiled_jit as _j
from . import compiled_marshal as _m
from . import compiled_phases as _ph
from . import compiled_scalar as _s
from . import compiled_types as _t
from .compiled_jit import enable_cache, noticed_call
from .types import initial_accumulators, make_result

__all__ = ["Snapshots", "run_with_snapshots", "unsupported_reason"]

#: the fields of one record: t, eta, V, eta_d, eta_d_dot, the controller before and after (alpha_c,
#: kappa_hat, Mhat, t0, psi0_eta, psi0_V), k, last_switch, then k_groups
_R_T, _R_ETA, _R_V, _R_ED, _R_EDD, _R_PRE, _R_POST, _R_K, _R_LAST, _R_KG = 0, 1, 4, 7, 10, 13, 35, 57, 58, 59
_N_CS = 22  # 3 + 3 + 9 + 1 + 3 + 3


def unsupported_reason(problem, options) -> str | None:
    """Why the compiled loop cannot run ``problem`` (:func:`usv_verify.sim.compiled.unsupported_reason`)."""
    return _c.unsupported_reason(problem, options)


class Snapshots(NamedTuple):
    """Per row ``i``: ``count[i]`` engagements, the first ``min(count, cap)`` recorded in ``rec[i]`` (see the
    field offsets above), ``n_holds[i]`` holds in ``holds[i]`` as (t_on, duration, censored)."""

    count: np.ndarray
    rec: np.ndarray
    n_holds: np.ndarray
    holds: np.ndarray


_njit = _j.njit


@_njit
def _cstate_into(i, St, out, o):
    for p in range(3):
        out[o + p] = St.alpha_c[i, p]
        out[o + 3 + p] = St.kappa[i, p]
        out[o + 16 + p] = St.psi0e[i, p]
        out[o + 19 + p] = St.psi0v[i, p]
        for q in range(3):
            out[o + 6 + 3 * p + q] = St.Mhat[i, p, q]
    out[o + 15] = St.t0[i]


@_njit
def _snap_row(i, n0, n1, P, St, A, X, W, rec, count, holds, n_holds, was, t_on, overflow):
    """Row ``i`` over ``n0 <= n < n1`` (:func:`compiled._run_row` without the series) with the records."""
    same_env = _s._row_setup(i, P.g, St.psi0e, St.psi0v, W.p0e, W.p0v)
    cap = rec.shape[1]
    for n in range(n0, n1):
        j = n - n0
        t = n * P.dt
        if not St.alive[i]:
            break
        if n % P.ce == 0:
            ri = i if P.per_ref else 0
            ed, edd = X.ed[j, ri], X.edd[j, ri]
            uh = _ph._human_input(i, j, t, P, St, A, X, W)
            just, eng = _ph._switch_phase(i, n, t, P, St, A, W)
            if was[i] and not eng:  # handed back: a complete hold
                k = n_holds[i]
                if k >= holds.shape[1]:
                    overflow[0] = True
                    return
                holds[i, k, 0], holds[i, k, 1], holds[i, k, 2] = t_on[i], t - t_on[i], 0.0
                n_holds[i] = k + 1
            if just:
                c = count[i]
                if c < cap:
                    r = rec[i, c]
                    _cstate_into(i, St, r, _R_PRE)
                _ph._engage_row(i, t, ed, edd, P, St, W)
                if c < cap:
                    r = rec[i, c]
                    _cstate_into(i, St, r, _R_POST)
                    r[_R_T] = t
                    for p in range(3):
                        r[_R_ETA + p] = St.eta[i, p]
                        r[_R_V + p] = St.V[i, p]
                        r[_R_ED + p] = ed[p]
                        r[_R_EDD + p] = edd[p]
                    r[_R_K] = St.kagg[i]
                    r[_R_LAST] = A.last_switch[i]
                    for q in range(St.kg.shape[1]):
                        r[_R_KG + q] = St.kg[i, q]
                t_on[i] = t
                count[i] = c + 1
            if not _ph._control_law_phase(i, n, t, just, ed, edd, same_env, P, St, A, W):
                was[i] = False
                break
            was[i] = St.engaged[i]
            _ph._blend_phase(i, uh, P, St, W)
            _ph._accumulate_phase(i, n, t, ed, P, St, A, W)
        if n == P.n_steps:
            break
        if not _ph._rk4_row(i, j, P, St, X, W):
            _ph._plant_diverged(i, n, t, P, St)
            was[i] = False
            break
        _ph._track_margin(i, t + P.dt, P, St, A, W)


@_njit
def _snap_block(n0, n1, P, St, A, X, W, rec, count, holds, n_holds, was, t_on, overflow):
    for i in range(St.eta.shape[0]):
        if St.alive[i]:
            _snap_row(i, n0, n1, P, St, A, X, W, rec, count, holds, n_holds, was, t_on, overflow)


@functools.cache
def _enable_cache() -> None:
    enable_cache(_snap_block)


def run_with_snapshots(problem, modes, options, row_clocks, row_blends, max_per_row: int):
    """``(SimResult, Snapshots)`` of the compiled loop, or None when a row's holds overflow the records."""
    _j.enable_disk_cache()
    _enable_cache()
    ctrl = problem.controller
    settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
    P = _m._params(problem, modes, options, row_clocks, row_blends, settle_after)
    St = _m._initial_state(problem, P)
    A = initial_accumulators(problem.polytope, St.eta, St.V)
    W = _t._work(P.S.shape[0])
    B, G = problem.batch, P.groups.shape[0]
    samples = P.n_steps // P.ce + 1
    cap = int(min(max_per_row, samples))
    rec = np.zeros((B, cap, _R_KG + G))
    holds = np.zeros((B, cap + 1, 3))
    count, n_holds = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.int64)
    was, t_on, overflow = np.zeros(B, dtype=np.bool_), np.full(B, np.nan), np.zeros(1, dtype=np.bool_)
    nb = _m._block_length(problem)
    with np.errstate(all="ignore"):
        for n0 in range(0, P.n_steps + 1, nb):
            if not St.alive.any():
                break
            n1 = min(n0 + nb, P.n_steps + 1)
            noticed_call(_snap_block, "the hand-over collection kernel", n0, n1, P, St, A,
                         _m._exogenous(problem, n0, n1, P.dt), W, rec, count, holds, n_holds, was, t_on, overflow)
    if overflow[0]:
        return None
    t_end = P.n_steps * P.dt
    for i in np.flatnonzero(was & St.alive):  # still engaged at the horizon: censored
        k = n_holds[i]
        holds[i, k] = (t_on[i], t_end - t_on[i], 1.0)
        n_holds[i] = k + 1
    statuses, messages = _m._statuses(problem, St)
    res = make_result(problem, (modes, row_clocks, row_blends), options, status=statuses, t_stop=St.t_stop,
                      messages=messages, settle_after=settle_after, acc=A, eta=St.eta, V=St.V, series=None,
                      engine="compiled")
    return res, Snapshots(count=count, rec=rec, n_holds=n_holds, holds=holds)


def cstate_of(r: np.ndarray, offset: int) -> dict:
    """The controller state of a record at ``offset`` as the dict of ``CSTATE_FIELDS`` (arrays of one row)."""
    o = offset
    return {"alpha_c": r[o:o + 3].copy(), "kappa_hat": r[o + 3:o + 6].copy(), "Mhat": r[o + 6:o + 15].reshape(3, 3).copy(),
            "t0": np.array(r[o + 15]), "psi0_eta": r[o + 16:o + 19].copy(), "psi0_V": r[o + 19:o + 22].copy()}


#: offsets of the record's pieces, for the caller
OFFSETS = {"t": _R_T, "eta": _R_ETA, "V": _R_V, "eta_d": _R_ED, "eta_d_dot": _R_EDD, "before": _R_PRE,
           "after": _R_POST, "k": _R_K, "last_switch": _R_LAST, "k_groups": _R_KG}
