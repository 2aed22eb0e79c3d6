"""The loop's phases for one row at a time, compiled (the numpy loop's, :class:`usv_verify.sim.simulator._NumpyLoop`).

Each phase advances one row ``i`` of :class:`~.compiled_types.State` with that row's work arrays
(:class:`~.compiled_types.Work`): the human's force (:func:`_human_input`), the switch (eq. 20, 47-48,
:func:`_switch_phase`), engagement (:func:`_engage_row`), the control law with its barrier checks and the Euler
advance of the controller's states (:func:`_control_law_phase`), the blend (eq. 46) and saturation
(:func:`_blend_phase`), the summaries (:func:`_accumulate_phase`), the series (:func:`_record`) and one RK4 step
of the plant with the input held (:func:`_rk4_row`, :func:`_track_margin`), each in the numpy loop's order of
operations. The hand-over kernels (:mod:`.compiled_snapshots`, :mod:`.compiled_sampled`) run rows through
them, and so does the batch-innermost kernel measured in ``benchmarks/engine_lanes.py``.

The per-step phases are inlined into their caller at numba's IR level (:data:`~.compiled_jit.phase`), the
phases that run only while the autonomy is engaged, or once per row, are calls.
"""

from __future__ import annotations

import math

import numpy as np

from .compiled_jit import njit as _njit
from .compiled_jit import phase as _phase
from .compiled_scalar import (
    _INF,
    _PI,
    AUTO,
    BREACHED,
    DIVERGED,
    EE_A,
    EE_INF,
    EE_KIND,
    EE_PSI0,
    EE_RATE,
    EV_A,
    EV_INF,
    EV_KIND,
    EV_PSI0,
    EV_RATE,
    F_B,
    F_BBAR,
    F_M,
    F_TAU,
    G_DELTA,
    G_FORM,
    G_KETA,
    G_RHO,
    G_SIGMA,
    HUMAN,
    PLANT_DIVERGED,
    PRECONDITION,
    SHARED,
    _alpha,
    _derivs,
    _envelope,
    _envelope_start,
    _ev2_over_2vz,
    _fmax,
    _fmin,
    _nan_to_num,
    _policy_uh,
    _position_level,
    _regressor,
    _signed_margin,
    _tracking_error,
    _velocity_level,
)
from .compiled_types import (
    R_ED,
    R_EE,
    R_ETA,
    R_EV,
    R_PE,
    R_PV,
    R_TAU,
    R_UH,
    R_US,
    R_V,
    R_ZE,
    R_ZV,
)


@_phase
def _human_input(i, j, t, P, St, A, X, W):
    """The human's force: the joystick's, or the policy's reaction (:func:`_policy_uh`)."""
    hi = i if P.per_joy else 0
    if P.has_policy:
        return _policy_uh(P.pol, hi, t, St.eta, i, St.kagg[i], A.last_switch[i], P.S, P.T, P.norms, P.jgain,
                          W.uhp)
    return X.uh[j, hi]


@_phase
def _switch_phase(i, n, t, P, St, A, W):
    """The switch of row ``i`` (:meth:`_NumpyLoop.switch_phase`): eq. 20 per constraint row and
    eq. 47-48 per group on a shared row, k = 0 on an autonomy row; ``(just engaged, engaged)``."""
    md = P.mode[i]
    just = False
    eng = False
    if md == SHARED:
        b1, b2, S, T, eta, V, rsafe, rdang = P.b1, P.b2, P.S, P.T, St.eta, St.V, W.rsafe, W.rdang
        c, s = math.cos(eta[i, 2]), math.sin(eta[i, 2])
        w0, w1, w2 = c * V[i, 0] - s * V[i, 1], s * V[i, 0] + c * V[i, 1], V[i, 2]
        for r in range(S.shape[0]):
            x = eta[i, 0] * S[r, 0] + eta[i, 1] * S[r, 1] + eta[i, 2] * S[r, 2] + T[r]
            xd = w0 * S[r, 0] + w1 * S[r, 1] + w2 * S[r, 2]
            g2 = 1.0 / (x + b2) - 1.0 / b2 if x > -b2 else _INF
            g1 = 1.0 / (x + b1) - 1.0 / b1 if x > -b1 else _INF
            rsafe[r] = (x < -b2) or (xd <= g2)
            rdang[r] = (x >= -b1) and ((not P.printed_band) or x < 0.0) and (xd >= g1)
        groups, kg = P.groups, St.kg
        kmin = _INF
        for q in range(groups.shape[0]):
            dang = False
            safe = True
            for p in range(groups.shape[1]):
                dang = dang or rdang[groups[q, p]]
                safe = safe and rsafe[groups[q, p]]
            kg[i, q] = 0.0 if dang else (1.0 if safe else kg[i, q])
            kmin = min(kmin, kg[i, q])
        if kmin != St.kagg[i]:
            A.handovers[i] += 1
            A.min_dwell[i] = _fmin(A.min_dwell[i], t - A.last_switch[i])
            A.last_switch[i] = t
        eng = kmin == 0.0
        just = eng and not St.engaged[i]
        St.kagg[i] = kmin
    elif md == AUTO:
        just = n == 0
        eng = True
        St.kagg[i] = 0.0
        for q in range(St.kg.shape[1]):
            St.kg[i, q] = 0.0
    St.engaged[i] = eng
    return just, eng


@_njit
def _engage_row(i, t, ed, edd, P, St, W):
    """Engagement of row ``i`` (:meth:`FtppcDesign.engage`): the filter's initial value and the
    envelope clock."""
    g = P.g
    if P.mode[i] == AUTO:  # FilterInit.ALPHA on the global clock
        St.t0[i] = 0.0
        _position_level(g, max(t, 0.0), W.p0e, St.eta[i], ed, W.ee, W.pse, W.ze, W.ve, W.ce)
        _alpha(St.eta[i], edd, W.ze, W.ve, W.ce, W.tmp)
        for p in range(3):
            St.alpha_c[i, p] = _nan_to_num(W.tmp[p])
        return
    # FilterInit.VELOCITY, restarted clock per row
    if P.restart[i]:
        St.t0[i] = t
        for p in range(3):
            e = _tracking_error(St.eta[i], ed, p)
            need = _PI * abs(e) / (2.0 * math.atan(0.5 * g[G_KETA]))
            width_p = max(g[EE_PSI0] + g[EE_INF], need)
            St.psi0e[i, p] = width_p - g[EE_INF]
            St.psi0v[i, p] = g[EV_PSI0]
            W.p0e[p] = _envelope_start(g[EE_KIND], St.psi0e[i, p], g[EE_A])
            W.p0v[p] = _envelope_start(g[EV_KIND], St.psi0v[i, p], g[EV_A])
    else:
        St.t0[i] = 0.0
    for p in range(3):
        St.alpha_c[i, p] = St.V[i, p]


@_njit
def _control_law_row(i, t, ed, edd, same_env, P, St, W):
    """The control law of row ``i`` (eq. 31, 36, 21-22, 37) into ``W.tau``; the filter and adaptive
    rates into ``W``. Returns whether the row is inside both barriers and whether ``tau`` is finite."""
    g, V_i = P.g, St.V[i]
    tloc = max(t - St.t0[i], 0.0)
    ok, pe, pe_dot = _position_level(g, tloc, W.p0e, St.eta[i], ed, W.ee, W.pse, W.ze, W.ve, W.ce)
    ok = _velocity_level(g, tloc, W.p0e, W.p0v, pe, pe_dot, same_env, V_i, St.alpha_c[i], W) and ok
    _alpha(St.eta[i], edd, W.ze, W.ve, W.ce, W.tmp)
    for p in range(3):
        om = St.alpha_c[i, p] - W.tmp[p]
        kp = St.kappa[i, p]
        W.acd[p] = -(1.0 / g[F_TAU] + 0.5) * om - kp * math.tanh(kp * om / g[F_M])
        W.kd[p] = g[F_B] * abs(om) - g[F_BBAR] * kp
    _regressor(V_i, P.Cm, P.CD, W.w)
    Mhat, w = St.Mhat, W.w
    for p in range(3):
        mw = Mhat[i, p, 0] * w[0] + Mhat[i, p, 1] * w[1] + Mhat[i, p, 2] * w[2]
        T4 = _ev2_over_2vz(W.zv[p], W.psv[p], W.vv[p], g[G_FORM], g[G_SIGMA])
        W.tmp[p] = W.cv[p] - T4 + mw + W.acd[p]
    finite = True
    CM, tmp = P.CM, W.tmp
    for p in range(3):
        W.tau[p] = tmp[0] * CM[p, 0] + tmp[1] * CM[p, 1] + tmp[2] * CM[p, 2]
        finite = finite and math.isfinite(W.tau[p])
    return ok, finite


@_njit
def _advance_row(i, P, St, W):
    """Explicit Euler over one period of the filter and adaptive states (:meth:`FtppcDesign.advance`)."""
    g, h, Mhat = P.g, P.h, St.Mhat
    for p in range(3):
        vz = W.vv[p] * W.zv[p]
        for q in range(3):
            Mhat[i, p, q] = Mhat[i, p, q] + h * (-g[G_RHO] * Mhat[i, p, q] - g[G_DELTA] * vz * W.w[q])
        St.alpha_c[i, p] = St.alpha_c[i, p] + h * W.acd[p]
        St.kappa[i, p] = St.kappa[i, p] + h * W.kd[p]


@_njit
def _stop_row(i, n, t, just, ok, St, A, W):
    """Row ``i`` stops at a control sample whose output is invalid: the precondition failed at
    engagement (Remark 6), the barrier was breached, or tau is not finite inside the barrier."""
    St.status[i] = PRECONDITION if just else (DIVERGED if ok else BREACHED)
    St.t_stop[i] = t
    St.alive[i] = False
    St.engaged[i] = False
    outside = False
    for p in range(3):
        outside = outside or not (abs(W.ee[p]) < W.pse[p])
    if outside:
        A.funnel_viol[i] += 1
    St.n_last[i] = n


@_phase
def _control_law_phase(i, n, t, just, ed, edd, same_env, P, St, A, W):
    """The control law of row ``i`` where engaged (tau 0 elsewhere), the stop of an invalid output and
    the controller's states advanced by one period; returns whether the row still runs."""
    W.tau[0] = W.tau[1] = W.tau[2] = 0.0
    for p in range(3):
        W.ev[p] = St.V[i, p] - St.alpha_c[i, p]
    if not St.engaged[i]:
        return True
    ok, finite = _control_law_row(i, t, ed, edd, same_env, P, St, W)
    if not (ok and finite):
        _stop_row(i, n, t, just, ok, St, A, W)
        return False
    _advance_row(i, P, St, W)
    ze, zv = W.ze, W.zv
    A.max_z_eta[i] = _fmax(A.max_z_eta[i], max(abs(ze[0]), abs(ze[1]), abs(ze[2])))
    A.max_z_V[i] = _fmax(A.max_z_V[i], max(abs(zv[0]), abs(zv[1]), abs(zv[2])))
    return True


@_phase
def _blend_phase(i, uh, P, St, W):
    """Eq. 46 (either reading) and the thruster saturation: ``W.u`` and ``St.u_s[i]``."""
    md, k, tau, u = P.mode[i], St.kagg[i], W.tau, W.u
    if md == AUTO:
        for p in range(3):
            u[p] = tau[p]
    elif md == HUMAN:
        for p in range(3):
            u[p] = uh[p]
    elif P.printed[i]:  # eq. 46 as printed: tau times the number of autonomy groups
        wsum = 0.0
        for q in range(St.kg.shape[1]):
            wsum += 1.0 - St.kg[i, q]
        for p in range(3):
            u[p] = k * uh[p] + wsum * tau[p]
    else:
        for p in range(3):
            u[p] = k * uh[p] + (1.0 - k) * tau[p]
    for p in range(3):
        if P.has_lim:
            u[p] = min(max(u[p], -P.lim[p]), P.lim[p])
        St.u_s[i, p] = u[p]


@_phase
def _accumulate_phase(i, n, t, ed, P, St, A, W):
    """The running summaries of one control sample (:meth:`_NumpyLoop.accumulate_phase`)."""
    for p in range(3):
        A.peak_tau[i, p] = _fmax(A.peak_tau[i, p], abs(W.tau[p]))
        A.peak_u[i, p] = _fmax(A.peak_u[i, p], abs(W.u[p]))
    if n < P.n_steps and St.kagg[i] == 0.0:
        A.autonomy_time[i] += P.h
    if t >= P.settle_after - 1e-12:
        err = -_INF
        for p in range(3):
            err = max(err, abs(_tracking_error(St.eta[i], ed, p)))
        A.max_err[i] = _fmax(A.max_err[i], err)


@_njit
def _record(i, r, t, live, eng, ed, uh, k, P, St, R, W):
    """Row ``i``'s sample ``r`` of the series, masked as the numpy engine masks them: ``W.tau``,
    ``W.u`` where ``live``, ``W.ze``, ``W.zv`` where ``eng``. Stopped rows read NaN but for the
    envelopes and ``e_V`` (the controller's view of its frozen state); envelopes and ``e_V`` are NaN
    in a batch without any controller (all human)."""
    nan, g, Rf = np.nan, P.g, R.Rf
    tloc = max(t - St.t0[i], 0.0)
    eta_i = St.eta[i]
    for p in range(3):
        Rf[r, i, R_ED, p] = ed[p]
        Rf[r, i, R_UH, p] = uh[p]
        if P.all_human:
            Rf[r, i, R_PE, p] = Rf[r, i, R_PV, p] = Rf[r, i, R_EV, p] = nan
        else:
            Rf[r, i, R_PE, p] = _envelope(g[EE_KIND], W.p0e[p], g[EE_INF], g[EE_RATE], g[EE_A], tloc)[0]
            Rf[r, i, R_PV, p] = _envelope(g[EV_KIND], W.p0v[p], g[EV_INF], g[EV_RATE], g[EV_A], tloc)[0]
            Rf[r, i, R_EV, p] = W.ev[p]
        if live:
            Rf[r, i, R_ETA, p] = eta_i[p]
            Rf[r, i, R_V, p] = St.V[i, p]
            Rf[r, i, R_TAU, p] = W.tau[p]
            Rf[r, i, R_US, p] = W.u[p]
            Rf[r, i, R_EE, p] = _tracking_error(eta_i, ed, p)
        else:
            for q in (R_ETA, R_V, R_TAU, R_US, R_EE):
                Rf[r, i, q, p] = nan
        Rf[r, i, R_ZE, p] = W.ze[p] if eng else nan
        Rf[r, i, R_ZV, p] = W.zv[p] if eng else nan
    R.Rs[r, i, 0] = k if live else nan
    R.Rs[r, i, 1] = _signed_margin(eta_i, P.S, P.T, P.norms) if live else nan
    R.Rb[r, i] = eng


@_njit
def _record_stopped(i, n, j, t, P, St, A, R, X, W):
    """Sample ``n`` of the series of row ``i`` after it stopped (NaN but for the controller's view)."""
    uh = _human_input(i, j, t, P, St, A, X, W)
    for p in range(3):
        W.ev[p] = St.V[i, p] - St.alpha_c[i, p]
    _record(i, n // P.rec_every, t, False, False, X.ed[j, i if P.per_ref else 0], uh, np.nan, P, St, R, W)


@_phase
def _rk4_row(i, j, P, St, X, W):
    """One RK4 step of eq. 2 for row ``i`` with ``St.u_s[i]`` held (:func:`usv_verify.sim.simulator.rk4_step`)
    into ``W.se``, ``W.sv``; returns whether the new state is finite."""
    dt, d, eta, V, u = P.dt, X.d, St.eta, St.V, St.u_s[i]
    se, sv = W.se, W.sv
    half = 0.5 * dt
    _derivs(eta[i], V[i], u, d[j, 0], P.Pm, P.PD, P.PMinv, W.k1e, W.k1v)
    for p in range(3):
        se[p] = eta[i, p] + half * W.k1e[p]
        sv[p] = V[i, p] + half * W.k1v[p]
    _derivs(se, sv, u, d[j, 1], P.Pm, P.PD, P.PMinv, W.k2e, W.k2v)
    for p in range(3):
        se[p] = eta[i, p] + half * W.k2e[p]
        sv[p] = V[i, p] + half * W.k2v[p]
    _derivs(se, sv, u, d[j, 1], P.Pm, P.PD, P.PMinv, W.k3e, W.k3v)
    for p in range(3):
        se[p] = eta[i, p] + dt * W.k3e[p]
        sv[p] = V[i, p] + dt * W.k3v[p]
    _derivs(se, sv, u, d[j, 2], P.Pm, P.PD, P.PMinv, W.k4e, W.k4v)
    c6 = dt / 6.0
    fin = True
    for p in range(3):
        se[p] = eta[i, p] + c6 * (W.k1e[p] + 2.0 * (W.k2e[p] + W.k3e[p]) + W.k4e[p])
        sv[p] = V[i, p] + c6 * (W.k1v[p] + 2.0 * (W.k2v[p] + W.k3v[p]) + W.k4v[p])
        fin = fin and math.isfinite(se[p]) and math.isfinite(sv[p])
    return fin


@_phase
def _track_margin(i, t_next, P, St, A, W):
    """The new state of row ``i`` (from ``W.se``, ``W.sv``) after a plant step; the smallest signed
    margin, its time, the first exit and the peak speed."""
    V = St.V
    for p in range(3):
        St.eta[i, p] = W.se[p]
        V[i, p] = W.sv[p]
    mg = _signed_margin(St.eta[i], P.S, P.T, P.norms)
    A.max_speed[i] = _fmax(A.max_speed[i], math.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1] + V[i, 2] * V[i, 2]))
    if mg < A.min_margin[i]:
        A.min_margin[i] = mg
        A.t_min_margin[i] = t_next
        if mg < 0.0 and math.isnan(A.first_exit[i]):
            A.first_exit[i] = t_next


@_njit
def _plant_diverged(i, n, t, P, St):
    """Row ``i``'s plant state is not finite after the step from ``t``: it stops (its last finite
    state kept, as :meth:`_NumpyLoop.plant_step` does)."""
    St.status[i] = PLANT_DIVERGED
    St.t_stop[i] = t + P.dt
    St.alive[i] = False
    St.n_last[i] = n + 1
