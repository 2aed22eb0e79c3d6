"""The sampled autonomy hold from given controller states, compiled (the numpy ``_HoldLoop`` of the hand-over study).

:func:`usv_verify.analyses.handover.sampled.hold_sampled` holds k = 0 from hand-over states: the numpy engine in
autonomy mode with each row's controller state installed at n = 0 (no engagement), and the hold's own
metrics after every plant step (smallest row margin, its time, face and the step's motion, the first
exit and its face, the peak speed) and at every control sample (the commanded tau at the hand-over and
its peak, the recovery: in R_s and settled on the reference, after which the metrics stop). This module
runs the same loop row by row in machine code, from the phases of :mod:`usv_verify.sim.compiled` (the
control law, the Euler advance, RK4), so the two agree to rounding. It adds the reading
``saturated-antiwindup`` (:class:`~usv_verify.model.handover_readings.SaturatedDesign`) between the
control law and the advance, as the wrapper does.

:func:`unsupported_reason` says when it cannot (a design or an object the kernel does not know, a
disturbance: the rows' shifted disturbances stay in numpy); :func:`run_sampled_holds` returns the
metrics and the statuses (the messages of stopped rows from the controller's own output, as the
compiled engine words them).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from usv_verify.model.controller import ControllerState
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw

from . import compiled as _c
from . import compiled_jit as _j
from . import compiled_loop as _L
from . import compiled_marshal as _m
from . import compiled_phases as _ph
from . import compiled_scalar as _s
from . import compiled_types as _t
from .compiled_jit import enable_cache, noticed_call
from .types import ClockMode, Mode

__all__ = ["unsupported_reason", "run_sampled_holds", "SampledNumbers"]


def unsupported_reason(problem, options) -> str | None:
    """Why the compiled sampled hold cannot run ``problem`` (None: it can)."""
    base, _ = _L.base_design(problem.controller)
    if base is None:
        return f"controller {type(problem.controller).__name__} is not an FtppcDesign (or a reading's wrapper)"
    if type(problem.disturbance) is not Disturbance or not problem.disturbance.is_zero:
        return "a disturbance (each row's is shifted to its own clock: numpy only)"
    reason = _c.unsupported_reason(_with_base(problem, base), options)
    if reason is not None:
        return reason
    ref = problem.reference
    if type(ref) not in (Reference, _L.NearestShrunkenTarget):
        return f"reference {type(ref).__name__} is not one the kernel knows"
    return None


def _with_base(problem, base):
    from dataclasses import replace
    ref = problem.reference if type(problem.reference) is Reference else Reference(c0=np.zeros(3))
    return replace(problem, controller=base, reference=ref)


class SampledNumbers(NamedTuple):
    """Per row: the hold's metrics (as ``_HoldLoop`` keeps them) and the loop's status and message."""

    min_margin: np.ndarray
    t_min: np.ndarray
    face_min: np.ndarray
    exit_time: np.ndarray
    exit_face: np.ndarray
    peak_speed: np.ndarray
    peak_tau: np.ndarray
    tau0: np.ndarray
    recovered: np.ndarray
    slack: np.ndarray
    status: list
    messages: list


_njit = _j.njit


@_njit
def _in_rs_settled(P, eta, V, ed, edd, ee, psi_inf, psi_inf_v, rs, rd):
    """In R_s and P_a and settled (``|e_eta| <= psi_inf``, ``|J V - eta_d_dot| <= psi_inf_V``)."""
    c, s = math.cos(eta[2]), math.sin(eta[2])
    w0, w1, w2 = c * V[0] - s * V[1], s * V[0] + c * V[1], V[2]
    rate = (w0 - edd[0], w1 - edd[1], w2 - edd[2])
    for p in range(3):
        if not (abs(ee[p]) <= psi_inf and abs(rate[p]) <= psi_inf_v):
            return False
    S, T, b1, b2 = P.S, P.T, P.b1, P.b2
    for r in range(S.shape[0]):
        x = eta[0] * S[r, 0] + eta[1] * S[r, 1] + eta[2] * S[r, 2] + T[r]
        xd = w0 * S[r, 0] + w1 * S[r, 1] + w2 * S[r, 2]
        g2 = 1.0 / (x + b2) - 1.0 / b2 if x > -b2 else _s._INF
        g1 = 1.0 / (x + b1) - 1.0 / b1 if x > -b1 else _s._INF
        rs[r] = (x < -b2) or (xd <= g2)
        rd[r] = (x >= -b1) and ((not P.printed_band) or x < 0.0) and (xd >= g1)
    for q in range(P.groups.shape[0]):
        for p in range(P.groups.shape[1]):
            if (not rs[P.groups[q, p]]) or rd[P.groups[q, p]]:
                return False
    return _s._signed_margin(eta, S, T, P.norms) > 0.0


@_njit
def _advance(i, P, St, W, frozen):
    """Explicit Euler over one period (:func:`compiled._advance_row`, ``Mhat`` kept when ``frozen``)."""
    g, h, Mhat = P.g, P.h, St.Mhat
    for p in range(3):
        vz = W.vv[p] * W.zv[p]
        if not frozen:
            for q in range(3):
                Mhat[i, p, q] = Mhat[i, p, q] + h * (-g[_s.G_RHO] * Mhat[i, p, q] - g[_s.G_DELTA] * vz * W.w[q])
        St.alpha_c[i, p] = St.alpha_c[i, p] + h * W.acd[p]
        St.kappa[i, p] = St.kappa[i, p] + h * W.kd[p]


@_njit
def _control_sample(i, n, t, same_env, P, St, X, W, sat, sat_lim, psi_inf, psi_inf_v, M, Mi, active):
    """One control sample of row ``i``; returns whether the row still runs."""
    ed, edd = X.ed[n, i], X.edd[n, i]
    ok, finite = _ph._control_law_row(i, t, ed, edd, same_env, P, St, W)
    if not (ok and finite):
        St.status[i] = _s.PRECONDITION if n == 0 else (_s.DIVERGED if ok else _s.BREACHED)
        St.t_stop[i] = t
        St.alive[i] = False
        return False
    frozen = _L.saturate_tau(W, sat_lim) if sat else False
    _advance(i, P, St, W, frozen)
    if active:
        if n == 0:
            for p in range(3):
                M[i, 6 + p] = abs(W.tau[p])
        for p in range(3):
            M[i, 3 + p] = _s._fmax(M[i, 3 + p], abs(W.tau[p]))
        if _in_rs_settled(P, St.eta[i], St.V[i], ed, edd, W.ee, psi_inf, psi_inf_v, W.rsafe, W.rdang):
            M[i, 9] = t
            Mi[i, 2] = 0
    for p in range(3):
        u = W.tau[p]
        St.u_s[i, p] = min(max(u, -P.lim[p]), P.lim[p]) if P.has_lim else u
    return True


@_njit
def _plant_step(i, n, t, P, St, X, W, M, Mi):
    """One RK4 step of row ``i`` and the hold's margins; returns whether the row still runs."""
    V = St.V
    v_prev = math.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1] + V[i, 2] * V[i, 2])
    if not _ph._rk4_row(i, 0, P, St, X, W):
        St.status[i] = _s.PLANT_DIVERGED
        St.t_stop[i] = t + P.dt
        St.alive[i] = False
        return False
    for p in range(3):
        St.eta[i, p] = W.se[p]
        V[i, p] = W.sv[p]
    if Mi[i, 2] == 0:  # recovered: the metrics stopped
        return True
    S, T, norms, eta = P.S, P.T, P.norms, St.eta[i]
    m = _s._INF
    face = 0
    for r in range(S.shape[0]):
        v = -(eta[0] * S[r, 0] + eta[1] * S[r, 1] + eta[2] * S[r, 2] + T[r]) / norms[r]
        if v < m:
            m, face = v, r
    v_new = math.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1] + V[i, 2] * V[i, 2])
    if m < M[i, 0]:
        M[i, 0], M[i, 1], Mi[i, 0] = m, t + P.dt, face
        M[i, 10] = P.dt * max(v_prev, v_new)
    if m < 0.0 and math.isnan(M[i, 2]):
        M[i, 2], Mi[i, 1] = t + P.dt, face
    M[i, 11] = _s._fmax(M[i, 11], v_new)
    return True


@_njit
def _sampled_rows(P, St, X, W, sat, sat_lim, psi_inf, psi_inf_v, M, Mi):
    """Every row of the batch over the horizon (control samples every ``P.ce`` plant steps)."""
    for i in range(St.eta.shape[0]):
        same_env = _s._row_setup(i, P.g, St.psi0e, St.psi0v, W.p0e, W.p0v)
        for n in range(P.n_steps + 1):
            t = n * P.dt
            if n % P.ce == 0:
                if not _control_sample(i, n, t, same_env, P, St, X, W, sat, sat_lim, psi_inf, psi_inf_v, M, Mi,
                                       Mi[i, 2] == 1):
                    break
            if n == P.n_steps:
                break
            if not _plant_step(i, n, t, P, St, X, W, M, Mi):
                break


@functools.cache
def _enable_cache() -> None:
    enable_cache(_sampled_rows)


def run_sampled_holds(problem, options, cstate: ControllerState) -> SampledNumbers:
    """The autonomy hold of every row of ``problem`` (its controller possibly a reading's wrapper, its
    reference one row per hold on the row's own clock) over ``options`` (horizon, plant step, controller
    period) from the controller states ``cstate`` (B rows, clock origin relative)."""
    base, sat = _L.base_design(problem.controller)
    B = problem.batch
    kproblem = _with_base(problem, base)
    rows = [Mode.AUTO] * B
    P = _m._params(kproblem, rows, options, [ClockMode.RESTART] * B, [BlendLaw.CONSISTENT] * B, 0.0)
    St = _m._initial_state(kproblem, P)
    for name, field in (("alpha_c", "alpha_c"), ("kappa", "kappa_hat"), ("Mhat", "Mhat"), ("t0", "t0"),
                        ("psi0e", "psi0_eta"), ("psi0v", "psi0_V")):
        getattr(St, name)[...] = np.asarray(getattr(cstate, field), dtype=float)
    St.engaged[:] = True
    t = np.arange(P.n_steps + 1) * P.dt
    ed, edd = problem.reference.evaluate(t[:, None, None])
    shape = (t.size, B, 3)
    X = _t.Exogenous(np.ascontiguousarray(np.broadcast_to(ed, shape)), np.ascontiguousarray(np.broadcast_to(edd, shape)),
                     np.zeros((1, 1, 3)), np.zeros((1, 3, 3)))
    W = _t._work(P.S.shape[0])
    rm = problem.polytope.row_margins(problem.eta0)
    M = np.full((B, 12), np.nan)
    M[:, 0], M[:, 1], M[:, 3:6], M[:, 10] = rm.min(axis=1), 0.0, 0.0, 0.0
    M[:, 11] = np.linalg.norm(problem.V0, axis=1)
    Mi = np.zeros((B, 3), dtype=np.int64)
    Mi[:, 0], Mi[:, 1], Mi[:, 2] = rm.argmin(axis=1), -1, 1
    _enable_cache()
    with np.errstate(all="ignore"):
        noticed_call(_sampled_rows, "the sampled hold kernel", P, St, X, W, sat is not None,
                     np.zeros(3) if sat is None else np.asarray(sat, dtype=float), float(base.env_eta.psi_inf),
                     float(base.env_V.psi_inf), M, Mi)
    statuses, messages = _m._statuses(problem, St)
    return SampledNumbers(min_margin=M[:, 0], t_min=M[:, 1], face_min=Mi[:, 0], exit_time=M[:, 2],
                          exit_face=Mi[:, 1], peak_speed=M[:, 11], peak_tau=M[:, 3:6], tau0=M[:, 6:9],
                          recovered=M[:, 9], slack=M[:, 10], status=statuses, messages=messages)
