"""A batch-innermost kernel for the discrete-time engine: every phase a loop over the lanes, vectorised.

Measured against the package's row-wise kernel (usv_verify/sim/compiled_rows.py) by
``benchmarks/engine_layout.py`` and kept here, out of the package, because it did not pay on the invariance
campaigns (benchmarks/ENGINE.md, section 2): their batches are small (6 to 25 rows mostly), where the per-step
cost of some thirty loops over the lanes eats the vectors' gain. Bit-identical to the row-wise kernel on the
benchmark's rows (the same operations in the same order, libm's sin and cos).


:func:`_run_lanes` runs steps ``n0 <= n < n1`` of :func:`usv_verify.sim.simulator.simulate` for the whole
batch: step by step, phase by phase, and inside each phase one loop over the batch's rows (the *lanes*) on
arrays shaped ``(k, n)`` with the batch last and contiguous (:class:`~.compiled_types.Lanes`). Such a loop
has no call and no branch (the phases' conditions are selects, the row's state is kept where a mask says
so), so LLVM runs it four lanes per AVX2 instruction. Each loop reads few arrays and writes one to three:
LLVM checks at run time that the arrays a loop writes do not overlap those it reads, and with more of them
its cost model keeps the loop scalar. The masks that select among doubles are doubles (1.0, 0.0), and
explicit selects stand for ``max``/``min`` where the operands are masks: both vectorise better.

Per control sample (the numpy loop's order, :class:`usv_verify.sim.simulator._NumpyLoop`): the human's force
(:func:`_lanes_human`), the switch (eq. 20, 47-48: :func:`_lanes_switch`), the engaged rows' engagement and
control law (:func:`_lanes_control`: row by row, through :mod:`.compiled_phases`, out of line, since the
autonomy is engaged on few rows of a shared-mode batch and its tan, atan, tanh and powers are libm's), the
blend (eq. 46) and saturation (:func:`_lanes_blend`), the summaries (:func:`_lanes_accumulate`) and the
series (:func:`_lanes_record`, row by row); per plant step one RK4 step with the input held
(:func:`_lanes_plant`), stage by stage. Every expression is the row-wise kernel's, in its order of
operations, so that the engine agrees with the numpy loop to rounding (``benchmarks/engine_layout.py`` checks it). The sines and cosines are libm's, one call per lane in a loop of
their own ahead of the vectorised arithmetic: a vectorised sin/cos (fdlibm's, within 1 ulp of glibc's)
made the kernel ~20 % faster but moved rows that breach their barrier by up to 6e-8 relative (the breach
amplifies a last-bit difference), past the engines' 1e-9 agreement (benchmarks/ENGINE.md, section 2). No
fastmath, for the same reason and for the NaN and infinity paths (a stopped row's NaN series, a diverging
plant), which are the numpy engine's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from usv_verify.sim.compiled_jit import njit as _njit
from usv_verify.sim.compiled_jit import phase as _phase
from usv_verify.sim.compiled_phases import (
    _control_law_phase,
    _engage_row,
    _plant_diverged,
)
from usv_verify.sim.compiled_scalar import (
    _INF,
    _PI,
    AUTO,
    EE_A,
    EE_INF,
    EE_KIND,
    EE_RATE,
    EV_A,
    EV_INF,
    EV_KIND,
    EV_RATE,
    SHARED,
    _envelope,
    _fmax,
    _fmin,
    _row_setup,
    _wrap,
)
from usv_verify.sim.compiled_types import (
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
    Exogenous,
    Params,
    State,
)

__all__ = ["run_lanes"]

_TWO_PI = 2.0 * math.pi


@_phase
def _column(a, r):
    """The column of lane ``r`` in a block of signals ``a`` (steps, 3, columns): one column for the batch, or
    one per lane."""
    return r if a.shape[2] > 1 else 0


# -- the human and the switch ---------------------------------------------------------------------------
@_phase
def _lanes_margin(P, y, mg):
    """:func:`~.compiled_scalar._signed_margin` of every lane's eta (``y[0:3]``) into ``mg``."""
    S, T, norms = P.S, P.T, P.norms
    for r in range(mg.shape[0]):
        mg[r] = _INF
    for q in range(S.shape[0]):
        s0, s1, s2, tq, nq = S[q, 0], S[q, 1], S[q, 2], T[q], norms[q]
        for r in range(mg.shape[0]):
            x = y[0, r] * s0 + y[1, r] * s1 + y[2, r] * s2 + tq
            mg[r] = min(mg[r], -x / nq)


@_phase
def _lanes_human(j, t, P, St, A, X, W, L):
    """The human's force of every lane into ``L.uh``: the joystick's (``X.uh``), or the policy's reaction
    (:func:`~.compiled_scalar._policy_uh`, to the switch as it stands before this sample's update)."""
    uh, y, pol = L.uh, L.y, L.pol
    if not P.has_policy:
        one = X.uh.shape[2] == 1  # one joystick for the batch
        for p in range(3):
            u = X.uh[j, p, 0]
            if one:
                for r in range(uh.shape[1]):
                    uh[p, r] = u
            else:
                for r in range(uh.shape[1]):
                    uh[p, r] = X.uh[j, p, r]
        return
    _lanes_margin(P, y, L.mg)
    g0, g1, g2 = P.jgain[0], P.jgain[1], P.jgain[2]
    for r in range(uh.shape[1]):  # libm's cos and sin, lane by lane (scalar calls, as the numpy engine's)
        rel = _PI * pol[0, r] - y[2, r]
        L.trig[0, r] = math.sin(rel)
        L.trig[1, r] = math.cos(rel)
    for r in range(uh.shape[1]):
        a = 0.5 * (pol[1, r] + 1.0)
        c_r, g_back, tau_r, g_band = pol[2, r], pol[3, r], pol[4, r] + 1.0, pol[6, r]
        m_b = 0.25 * (pol[5, r] + 1.0)
        s, c = L.trig[0, r], L.trig[1, r]
        t_last = A.last_switch[r]
        back = (St.kagg[r] == 1.0) & (t_last - t_last == 0.0) & (t - t_last < tau_r)  # the middle: finite
        band = g_band if L.mg[r] < m_b else 1.0
        l0 = g_back * c if back else a * c * band
        l1 = g_back * s if back else a * s * band
        l2 = g_back * c_r if back else c_r * band
        uh[0, r] = min(max(l0, -1.0), 1.0) * g0
        uh[1, r] = min(max(l1, -1.0), 1.0) * g1
        uh[2, r] = min(max(l2, -1.0), 1.0) * g2


@_phase
def _lanes_earth(L):
    """The earth-frame velocity ``J(psi) V`` of every lane into ``L.w``."""
    y, w = L.y, L.w
    for r in range(y.shape[1]):  # libm's cos and sin, lane by lane
        L.trig[0, r] = math.sin(y[2, r])
        L.trig[1, r] = math.cos(y[2, r])
    for r in range(y.shape[1]):
        s, c = L.trig[0, r], L.trig[1, r]
        v0, v1 = y[3, r], y[4, r]
        w[0, r] = c * v0 - s * v1
        w[1, r] = s * v0 + c * v1
        w[2, r] = y[5, r]


@_phase
def _lanes_running(P, St, L):
    """The lanes that run the switch: ``L.run_s`` (alive, shared), ``L.run_a`` (alive, autonomy), as 1.0 or
    0.0 (float masks: LLVM vectorises their selects among doubles, not those of booleans)."""
    for r in range(L.run_s.shape[0]):
        L.run_s[r] = 1.0 if St.alive[r] & (P.mode[r] == SHARED) else 0.0
    for r in range(L.run_s.shape[0]):
        L.run_a[r] = 1.0 if St.alive[r] & (P.mode[r] == AUTO) else 0.0


@_phase
def _lanes_conditions(P, L):
    """Eq. 20 per constraint row and lane (:func:`~.compiled_phases._switch_phase`'s ``rsafe``, ``rdang``):
    ``L.rsafe``, ``L.rdang`` (m, n), float masks as ``L.run_s``."""
    S, T, b1, b2, band = P.S, P.T, P.b1, P.b2, P.printed_band
    y, w, rsafe, rdang = L.y, L.w, L.rsafe, L.rdang
    i1, i2 = 1.0 / b1, 1.0 / b2
    for q in range(S.shape[0]):
        s0, s1, s2, tq = S[q, 0], S[q, 1], S[q, 2], T[q]
        for r in range(y.shape[1]):
            x = y[0, r] * s0 + y[1, r] * s1 + y[2, r] * s2 + tq
            xd = w[0, r] * s0 + w[1, r] * s1 + w[2, r] * s2
            g2 = 1.0 / (x + b2) - i2 if x > -b2 else _INF
            g1 = 1.0 / (x + b1) - i1 if x > -b1 else _INF
            rsafe[q, r] = 1.0 if (x < -b2) | (xd <= g2) else 0.0
            rdang[q, r] = 1.0 if (x >= -b1) & ((not band) | (x < 0.0)) & (xd >= g1) else 0.0


@_phase
def _lanes_groups(P, L):
    """Eq. 47-48 per group: the groups' ``k`` of the running shared lanes (``L.kg``), and ``L.kmin`` over the
    groups. ``L.dang``, ``L.safe``: float masks, as ``L.run_s`` (selects, not ``max``/``min``: cheaper)."""
    groups, kg, kmin, dang, safe = P.groups, L.kg, L.kmin, L.dang, L.safe
    for q in range(groups.shape[0]):
        for r in range(kmin.shape[0]):
            dang[r] = 0.0
            safe[r] = 1.0
        for p in range(groups.shape[1]):
            row = groups[q, p]
            for r in range(kmin.shape[0]):
                rd, rs = L.rdang[row, r], L.rsafe[row, r]
                dang[r] = 1.0 if rd != 0.0 else dang[r]
                safe[r] = 0.0 if rs == 0.0 else safe[r]
        for r in range(kmin.shape[0]):
            old = kg[q, r]
            k = 0.0 if dang[r] != 0.0 else (1.0 if safe[r] != 0.0 else old)
            kg[q, r] = k if L.run_s[r] != 0.0 else old
    for r in range(kmin.shape[0]):
        kmin[r] = _INF
    for q in range(groups.shape[0]):
        for r in range(kmin.shape[0]):
            kmin[r] = min(kmin[r], kg[q, r])


@_phase
def _lanes_switch(n, t, P, St, A, L):
    """The switch of every running lane (the row-wise :func:`~.compiled_phases._switch_phase`): eq. 20 and
    47-48 on the shared lanes, hand-overs and dwell, k = 0 on the autonomy lanes; ``St.engaged``, ``L.just``."""
    _lanes_running(P, St, L)
    _lanes_earth(L)
    _lanes_conditions(P, L)
    _lanes_groups(P, L)
    for r in range(L.kmin.shape[0]):  # the hand-overs (before k is updated)
        last, dwell, ho = A.last_switch[r], A.min_dwell[r], A.handovers[r]
        switched = (L.run_s[r] != 0.0) & (L.kmin[r] != St.kagg[r])
        A.handovers[r] = ho + 1 if switched else ho
        A.min_dwell[r] = _fmin(dwell, t - last) if switched else dwell
        A.last_switch[r] = t if switched else last
    for r in range(L.kmin.shape[0]):
        shared, auto, km, k_old, was = L.run_s[r] != 0.0, L.run_a[r] != 0.0, L.kmin[r], St.kagg[r], St.engaged[r]
        on = shared & (km == 0.0)
        L.just[r] = (on & (not was)) | (auto & (n == 0))
        St.kagg[r] = km if shared else (0.0 if auto else k_old)
        St.engaged[r] = (on | auto) if St.alive[r] else was
    for q in range(L.kg.shape[0]):
        for r in range(L.kg.shape[1]):
            L.kg[q, r] = 0.0 if L.run_a[r] != 0.0 else L.kg[q, r]


# -- the control law (row by row), the blend, the summaries, the series ----------------------------------
@_phase
def _lane_to_row(i, j, St, L, X, W):
    """Lane ``i``'s plant state into ``St`` (row ``i``), its reference into ``L.ed``, ``L.edd`` and its envelope
    starts into ``W``, for the row-wise phases."""
    for p in range(3):
        St.eta[i, p] = L.y[p, i]
        St.V[i, p] = L.y[3 + p, i]
        St.u_s[i, p] = L.us[p, i]
        L.ed[p] = X.ed[j, p, _column(X.ed, i)]
        L.edd[p] = X.edd[j, p, _column(X.edd, i)]
        W.p0e[p] = L.p0[i, p]
        W.p0v[p] = L.p0[i, 3 + p]


@_phase
def _lanes_control(n, j, t, same_env, P, St, A, L, X, W):
    """``L.tau``: 0, and the control law on the engaged rows (:func:`_control_rows`, called only when a row is
    engaged: in a shared-mode batch the autonomy is engaged on few rows)."""
    tau = L.tau
    engaged = False
    for p in range(3):
        for r in range(tau.shape[1]):
            tau[p, r] = 0.0
    for r in range(tau.shape[1]):
        engaged = engaged | (St.alive[r] & St.engaged[r])
    if engaged:
        _control_rows(n, j, t, same_env, P, St, A, L, X, W)


@_njit
def _control_rows(n, j, t, same_env, P, St, A, L, X, W):
    """The engaged rows' engagement and control law, row by row (:func:`~.compiled_phases._engage_row`,
    :func:`~.compiled_phases._control_law_phase`: the barrier checks, the stops, the Euler advance) into
    ``L.tau`` and, for the series, ``L.zs`` and ``L.ev``. Out of line, so that the hot loops of the kernel stay
    together in its code."""
    tau = L.tau
    for i in range(tau.shape[1]):
        if not (St.alive[i] and St.engaged[i]):
            continue
        _lane_to_row(i, j, St, L, X, W)
        just = L.just[i]
        if just:
            _engage_row(i, t, L.ed, L.edd, P, St, W)
            for p in range(3):
                L.p0[i, p] = W.p0e[p]
                L.p0[i, 3 + p] = W.p0v[p]
                L.ev[p, i] = L.y[3 + p, i] - St.alpha_c[i, p]  # the series' e_V: after the engagement
        if _control_law_phase(i, n, t, just, L.ed, L.edd, same_env, P, St, A, W):
            for p in range(3):
                tau[p, i] = W.tau[p]
                L.zs[p, i] = W.ze[p]
                L.zs[3 + p, i] = W.zv[p]


@_phase
def _blend_one(md, printed, k, wsum, uh, tau):
    """Eq. 46 of one DOF: the autonomy's ``tau``, the human's ``uh``, or the blend (as printed: ``tau`` times
    the number of autonomy groups)."""
    shared = k * uh + wsum * tau if printed else k * uh + (1.0 - k) * tau
    return tau if md == AUTO else (shared if md == SHARED else uh)


@_phase
def _lanes_blend(P, St, L):
    """Eq. 46 (either reading) and the thruster saturation of every running lane: ``L.us``."""
    kg, wsum, uh, tau, us = L.kg, L.wsum, L.uh, L.tau, L.us
    for r in range(wsum.shape[0]):
        wsum[r] = 0.0
    for q in range(kg.shape[0]):
        for r in range(wsum.shape[0]):
            wsum[r] += 1.0 - kg[q, r]
    lim0, lim1, lim2, has_lim = P.lim[0], P.lim[1], P.lim[2], P.has_lim
    for r in range(wsum.shape[0]):
        md, pr, k, ws, alive = P.mode[r], P.printed[r], St.kagg[r], wsum[r], St.alive[r]
        u0 = _blend_one(md, pr, k, ws, uh[0, r], tau[0, r])
        u1 = _blend_one(md, pr, k, ws, uh[1, r], tau[1, r])
        u2 = _blend_one(md, pr, k, ws, uh[2, r], tau[2, r])
        if has_lim:
            u0 = min(max(u0, -lim0), lim0)
            u1 = min(max(u1, -lim1), lim1)
            u2 = min(max(u2, -lim2), lim2)
        o0, o1, o2 = us[0, r], us[1, r], us[2, r]
        us[0, r] = u0 if alive else o0
        us[1, r] = u1 if alive else o1
        us[2, r] = u2 if alive else o2


@_phase
def _error_lane(e0, e1, e):
    """``(max(|e_x|, |e_y|), max(that, |e_psi| wrapped), whether the fast wrap does not apply)`` of one lane:
    ``e + pi`` in ``[0, 2 pi)``, where ``(e + pi) % 2 pi`` is ``e + pi`` itself (:func:`~.compiled_scalar._wrap`,
    the same operations)."""
    a = e + _PI
    w = a - _PI
    w = w - _TWO_PI if w >= _PI else w
    xy = max(max(-_INF, abs(e0)), abs(e1))
    return xy, max(xy, abs(w)), not ((a >= 0.0) & (a < _TWO_PI))


@_phase
def _lanes_error(j, St, A, L, X):
    """``max_abs_error_after_settling`` of every running lane: the largest ``|e_eta|`` (heading wrapped;
    a heading error outside ``[-pi, pi)`` is wrapped row by row, :func:`_wrap_rows`)."""
    y, ed, err, e2 = L.y, X.ed, L.err, L.e2
    if ed.shape[2] == 1:  # one reference for the batch
        d0, d1, d2 = ed[j, 0, 0], ed[j, 1, 0], ed[j, 2, 0]
        for r in range(err.shape[0]):
            e2[r], err[r], L.wrapx[r] = _error_lane(y[0, r] - d0, y[1, r] - d1, y[2, r] - d2)
    else:
        for r in range(err.shape[0]):
            e2[r], err[r], L.wrapx[r] = _error_lane(y[0, r] - ed[j, 0, r], y[1, r] - ed[j, 1, r],
                                                    y[2, r] - ed[j, 2, r])
    far = False
    for r in range(err.shape[0]):
        far = far | L.wrapx[r]
    if far:
        _wrap_rows(j, L, X)
    for r in range(err.shape[0]):
        old = A.max_err[r]
        A.max_err[r] = _fmax(old, err[r]) if St.alive[r] else old


@_njit
def _wrap_rows(j, L, X):
    """The largest ``|e_eta|`` of the lanes whose heading error is outside ``[-pi, pi)``: wrapped by
    :func:`~.compiled_scalar._wrap`, row by row."""
    for r in range(L.err.shape[0]):
        if L.wrapx[r]:
            L.err[r] = max(L.e2[r], abs(_wrap(L.y[2, r] - X.ed[j, 2, _column(X.ed, r)])))


@_phase
def _lanes_accumulate(n, j, t, P, St, A, L, X):
    """The running summaries of one control sample (the row-wise :func:`~.compiled_phases._accumulate_phase`)."""
    for p in range(3):
        for r in range(L.tau.shape[1]):
            pt, pu = L.ptau[p, r], L.pu[p, r]
            L.ptau[p, r] = _fmax(pt, abs(L.tau[p, r])) if St.alive[r] else pt
            L.pu[p, r] = _fmax(pu, abs(L.us[p, r])) if St.alive[r] else pu
    add, h = n < P.n_steps, P.h
    for r in range(L.tau.shape[1]):
        at = A.autonomy_time[r]
        A.autonomy_time[r] = at + h if (St.alive[r] & add & (St.kagg[r] == 0.0)) else at
    if t >= P.settle_after - 1e-12:
        _lanes_error(j, St, A, L, X)


@_phase
def _lanes_ev(St, L):
    """``e_V = V - alpha_c`` of every row before the control law (and after an engagement:
    :func:`_lanes_control`), for the series."""
    for i in range(St.alpha_c.shape[0]):
        for p in range(3):
            L.ev[p, i] = L.y[3 + p, i] - St.alpha_c[i, p]


@_phase
def _record_lane(i, rr, j, t, P, St, R, L, X):
    """Row ``i``'s sample ``rr`` of the series (the row-wise :func:`~.compiled_phases._record`): a stopped row
    reads NaN but for the envelopes and ``e_V``; ``z`` only where engaged."""
    nan, g, Rf = math.nan, P.g, R.Rf
    live = St.alive[i]
    eng = live and St.engaged[i]
    tloc = max(t - St.t0[i], 0.0)
    for p in range(3):
        Rf[rr, i, R_ED, p] = X.ed[j, p, _column(X.ed, i)]
        Rf[rr, i, R_UH, p] = L.uh[p, i]
        if P.all_human:
            Rf[rr, i, R_PE, p] = Rf[rr, i, R_PV, p] = Rf[rr, i, R_EV, p] = nan
        else:
            Rf[rr, i, R_PE, p] = _envelope(g[EE_KIND], L.p0[i, p], g[EE_INF], g[EE_RATE], g[EE_A], tloc)[0]
            Rf[rr, i, R_PV, p] = _envelope(g[EV_KIND], L.p0[i, 3 + p], g[EV_INF], g[EV_RATE], g[EV_A], tloc)[0]
            Rf[rr, i, R_EV, p] = L.ev[p, i]
        e = L.y[p, i] - X.ed[j, p, _column(X.ed, i)]
        Rf[rr, i, R_ETA, p] = L.y[p, i] if live else nan
        Rf[rr, i, R_V, p] = L.y[3 + p, i] if live else nan
        Rf[rr, i, R_TAU, p] = L.tau[p, i] if live else nan
        Rf[rr, i, R_US, p] = L.us[p, i] if live else nan
        Rf[rr, i, R_EE, p] = (_wrap(e) if p == 2 else e) if live else nan
        Rf[rr, i, R_ZE, p] = L.zs[p, i] if eng else nan
        Rf[rr, i, R_ZV, p] = L.zs[3 + p, i] if eng else nan
    R.Rs[rr, i, 0] = St.kagg[i] if live else nan
    R.Rs[rr, i, 1] = L.mg[i] if live else nan
    R.Rb[rr, i] = eng


@_njit
def _lanes_record(rr, j, t, P, St, R, L, X):
    """Sample ``rr`` of the series of every row (the padding lanes have none); out of line."""
    _lanes_margin(P, L.y, L.mg)
    for i in range(R.Rb.shape[1]):
        _record_lane(i, rr, j, t, P, St, R, L, X)


@_phase
def _lanes_sample(n, j, t, same_env, P, St, A, R, X, W, L):
    """One control sample of every lane (:meth:`_NumpyLoop.control_sample`)."""
    rec = P.rec and n % P.rec_every == 0
    _lanes_human(j, t, P, St, A, X, W, L)
    _lanes_switch(n, t, P, St, A, L)
    if rec:
        _lanes_ev(St, L)
    _lanes_control(n, j, t, same_env, P, St, A, L, X, W)
    _lanes_blend(P, St, L)
    _lanes_accumulate(n, j, t, P, St, A, L, X)
    if rec:
        _lanes_record(n // P.rec_every, j, t, P, St, R, L, X)


# -- the plant ------------------------------------------------------------------------------------------
@_phase
def _derivs_lane(s, co, v0, v1, v2, u0, u1, u2, d, K):
    """Eq. 2 of one lane (:func:`~.compiled_scalar._derivs`, the same operations): ``(eta_dot, V_dot)`` from
    the heading's sine and cosine, ``V``, ``u``, the disturbance ``d`` and ``K`` (the plant's m11, m22, m23,
    D, M^-1)."""
    a = K[1] * v1 + K[2] * v2
    b = K[0] * v0
    f0 = u0 - (-a * v2) - (v0 * K[3] + v1 * K[4] + v2 * K[5]) + d[0]
    f1 = u1 - (b * v2) - (v0 * K[6] + v1 * K[7] + v2 * K[8]) + d[1]
    f2 = u2 - (a * v0 - b * v1) - (v0 * K[9] + v1 * K[10] + v2 * K[11]) + d[2]
    return (co * v0 - s * v1, s * v0 + co * v1, v2, f0 * K[12] + f1 * K[13] + f2 * K[14],
            f0 * K[15] + f1 * K[16] + f2 * K[17], f0 * K[18] + f1 * K[19] + f2 * K[20])


@_phase
def _plant_constants(P):
    """The plant's scalars as one tuple (loop invariants, read once per step): see :func:`_derivs_lane`."""
    m, D, M = P.Pm, P.PD, P.PMinv
    return (m[0], m[1], m[2], D[0, 0], D[0, 1], D[0, 2], D[1, 0], D[1, 1], D[1, 2], D[2, 0], D[2, 1], D[2, 2],
            M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])


@_phase
def _rk4_stage(h, d, K, y, us, kin, kout, trig):
    """One stage of RK4 for every lane: ``kout = f(eta + h kin, V + h kin)`` (eq. 2, :func:`_derivs_lane`;
    ``h = 0``: the first stage, at the lane's state itself, ``kin`` not read). The heading's sine and cosine
    first, libm's, lane by lane (scalar calls, as the numpy engine's); then the rest, vectorised."""
    first = h == 0.0
    for r in range(y.shape[1]):
        e2 = y[2, r] if first else y[2, r] + h * kin[2, r]
        trig[0, r] = math.sin(e2)
        trig[1, r] = math.cos(e2)
    for r in range(y.shape[1]):
        v0 = y[3, r] if first else y[3, r] + h * kin[3, r]
        v1 = y[4, r] if first else y[4, r] + h * kin[4, r]
        v2 = y[5, r] if first else y[5, r] + h * kin[5, r]
        k0, k1, k2, k3, k4, k5 = _derivs_lane(trig[0, r], trig[1, r], v0, v1, v2, us[0, r], us[1, r], us[2, r],
                                              d, K)
        kout[0, r], kout[1, r], kout[2, r], kout[3, r], kout[4, r], kout[5, r] = k0, k1, k2, k3, k4, k5


@_phase
def _lanes_rk4(j, P, L, X):
    """One RK4 step of eq. 2 of every lane with ``L.us`` held (the row-wise :func:`~.compiled_phases._rk4_row`,
    the same operations) into ``L.z``; ``L.fin``: the new state is finite. Stage by stage, each a loop over
    the lanes: one lane's four stages are one long chain of dependent operations, the lanes of a stage are
    independent (so the processor overlaps them). Each loop reads few arrays and writes one (the loop
    invariants read before it), so that LLVM's runtime alias checks stay few."""
    dt, K, y, z, us, k1, k2, k3, k4 = P.dt, _plant_constants(P), L.y, L.z, L.us, L.k1, L.k2, L.k3, L.k4
    dj = X.d[j]
    d0, d1, d2 = (dj[0, 0], dj[0, 1], dj[0, 2]), (dj[1, 0], dj[1, 1], dj[1, 2]), (dj[2, 0], dj[2, 1], dj[2, 2])
    half, c6 = 0.5 * dt, dt / 6.0
    _rk4_stage(0.0, d0, K, y, us, k4, k1, L.trig)
    _rk4_stage(half, d1, K, y, us, k1, k2, L.trig)
    _rk4_stage(half, d1, K, y, us, k2, k3, L.trig)
    _rk4_stage(dt, d2, K, y, us, k3, k4, L.trig)
    for c in range(6):
        for r in range(y.shape[1]):
            z[c, r] = y[c, r] + c6 * (k1[c, r] + 2.0 * (k2[c, r] + k3[c, r]) + k4[c, r])
    for r in range(y.shape[1]):
        n0, n1, n2, n3, n4, n5 = z[0, r], z[1, r], z[2, r], z[3, r], z[4, r], z[5, r]
        L.fin[r] = ((n0 - n0 == 0.0) & (n1 - n1 == 0.0) & (n2 - n2 == 0.0) & (n3 - n3 == 0.0)  # x - x == 0:
                    & (n4 - n4 == 0.0) & (n5 - n5 == 0.0))  # x finite


@_phase
def _lanes_track(t_next, St, A, L):
    """The new state of every lane that runs and stayed finite; the smallest signed margin, its time, the
    first exit and the peak speed (the row-wise :func:`~.compiled_phases._track_margin`). A loop writes
    few arrays: with more, LLVM's cost of the alias checks outweighs the vectors."""
    y, z = L.y, L.z
    for k in range(6):
        for r in range(y.shape[1]):
            y[k, r] = z[k, r] if (St.alive[r] & L.fin[r]) else y[k, r]
    for r in range(y.shape[1]):
        v0, v1, v2 = y[3, r], y[4, r], y[5, r]
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        top = A.max_speed[r]
        A.max_speed[r] = _fmax(top, speed) if (St.alive[r] & L.fin[r]) else top
    for r in range(y.shape[1]):
        m, old, t_old, first = L.mg[r], A.min_margin[r], A.t_min_margin[r], A.first_exit[r]
        new = St.alive[r] & L.fin[r] & (m < old)
        A.min_margin[r] = m if new else old
        A.t_min_margin[r] = t_next if new else t_old
        A.first_exit[r] = t_next if (new & (m < 0.0) & (first != first)) else first


@_phase
def _lanes_plant(n, j, t, P, St, A, X, W, L):
    """One plant step of every lane (:meth:`_NumpyLoop.plant_step`): RK4 with the input held; a lane whose new
    state is not finite stops with its last finite state (:func:`~.compiled_phases._plant_diverged`)."""
    _lanes_rk4(j, P, L, X)
    diverged = False
    _lanes_margin(P, L.z, L.mg)  # of the new state (kept where it is finite)
    _lanes_track(t + P.dt, St, A, L)
    for r in range(L.y.shape[1]):
        diverged = diverged | (St.alive[r] & (not L.fin[r]))
    if diverged:
        _lanes_diverged(n, t, P, St, L)


@_njit
def _lanes_diverged(n, t, P, St, L):
    """The lanes whose new state is not finite stop (:func:`~.compiled_phases._plant_diverged`)."""
    for r in range(L.y.shape[1]):
        if St.alive[r] and not L.fin[r]:
            _plant_diverged(r, n, t, P, St)


@_phase
def _any_alive(St):
    for r in range(St.alive.shape[0]):
        if St.alive[r]:
            return True
    return False


@_njit
def _run_lanes(n0, n1, P, St, A, R, X, W, L):
    """Steps ``n0 <= n < n1`` of :func:`usv_verify.sim.simulator.simulate` for every lane, in place.

    The exogenous signals of step ``n`` are ``X.*[n - n0]``, one column per lane. Step by step, phase by
    phase (see the module docstring), each phase a loop over the lanes. With ``P.rec``, every
    ``P.rec_every``-th step is written to the series, stopped rows included, and ``St.n_last`` gets the step
    at which the numpy loop would have stopped for the row; without, the block ends when every lane stopped.
    """
    g = P.g
    same_env = (g[EE_KIND] == g[EV_KIND] and g[EE_INF] == g[EV_INF] and g[EE_RATE] == g[EV_RATE]
                and g[EE_A] == g[EV_A])
    for n in range(n0, n1):
        j = n - n0
        t = n * P.dt
        if not P.rec and not _any_alive(St):
            break
        if n % P.ce == 0:
            _lanes_sample(n, j, t, same_env, P, St, A, R, X, W, L)
        if n == P.n_steps:
            break
        _lanes_plant(n, j, t, P, St, A, X, W, L)


class Lanes(NamedTuple):
    """The batch-innermost engine's arrays (:mod:`.compiled_lanes`), each ``(k, n)`` or ``(n,)`` over the
    ``n`` lanes (the batch padded to a multiple of :data:`LANE_WIDTH`, the padding rows stopped from the
    start). Its own copies while a run lasts: the plant state ``y`` (eta, V), the held input ``us``, the
    peaks of ``|tau|`` and ``|u_s|`` (``ptau``, ``pu``), the groups' ``k`` (``kg``), the policy's parameters
    (``pol``: 7 rows) and per row the envelope starts ``p0`` (n, 6: eta's, V's; row-major, the row-wise
    control law reads them). Per step: the RK4 stages ``k1`` .. ``k4`` (6, n) and result ``z``, its
    ``fin`` (finite), ``trig`` (sin, cos of one angle per lane), the human's force ``uh``, the control
    output ``tau``, the earth-frame velocity ``w``, the switch's running lanes ``run_s`` (shared) and
    ``run_a`` (autonomy), its per-constraint ``rsafe``, ``rdang`` (m, n), per-group ``dang``, ``safe``
    (float masks, 1.0 or 0.0), ``kmin`` and ``just``; ``wsum`` (the blend's), ``mg`` (margins), ``err``,
    ``e2`` and ``wrapx`` (the tracking error, a heading error the fast wrap does not cover), and the
    series' ``ev`` and ``zs`` (z_eta, z_V); one row's reference ``ed``, ``edd`` (3,)."""

    y: np.ndarray
    z: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    us: np.ndarray
    uh: np.ndarray
    tau: np.ndarray
    w: np.ndarray
    ptau: np.ndarray
    pu: np.ndarray
    kg: np.ndarray
    pol: np.ndarray
    p0: np.ndarray
    kmin: np.ndarray
    wsum: np.ndarray
    mg: np.ndarray
    err: np.ndarray
    e2: np.ndarray
    ev: np.ndarray
    zs: np.ndarray
    run_s: np.ndarray
    run_a: np.ndarray
    rsafe: np.ndarray
    rdang: np.ndarray
    dang: np.ndarray
    safe: np.ndarray
    fin: np.ndarray
    trig: np.ndarray
    ed: np.ndarray
    edd: np.ndarray
    just: np.ndarray
    wrapx: np.ndarray


#: the batch is padded to a multiple of this many lanes (two AVX2 vectors: a loop over 8 lanes has no
#: scalar remainder; 16 measured slower on batches of 8 to 17 rows)
LANE_WIDTH = 8


def _lane_count(B: int) -> int:
    """The lanes of a batch of ``B`` rows: ``B`` rounded up to a multiple of :data:`LANE_WIDTH` (the loops
    over the lanes then have no scalar remainder)."""
    return -(-B // LANE_WIDTH) * LANE_WIDTH


def _pad_rows(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` with its rows (first axis) padded to ``n`` by copies of row 0."""
    if a.shape[0] == n:
        return a
    return np.ascontiguousarray(np.concatenate([a, np.repeat(a[:1], n - a.shape[0], axis=0)]))


def _padded(P: Params, St: State, A, n: int):
    """``(P, St, A)`` with ``n`` rows: the padding rows copies of row 0, stopped from the start."""
    B = St.eta.shape[0]
    P = P._replace(mode=_pad_rows(P.mode, n), restart=_pad_rows(P.restart, n), printed=_pad_rows(P.printed, n),
                   pol=_pad_rows(P.pol, n) if P.per_joy else P.pol)
    St = State(*(_pad_rows(a, n) for a in St))
    St.alive[B:] = False
    St.n_last[B:] = 0
    return P, St, type(A)(*(_pad_rows(a, n) for a in A))


def _lanes(P: Params, St: State, A) -> Lanes:
    """The lanes of a run (:class:`Lanes`) from its padded rows: the plant state, held input, peaks and the
    groups' ``k`` transposed (batch last), the policy's parameters per lane, the envelope starts per row."""
    n, m = St.eta.shape[0], P.S.shape[0]
    e = np.empty
    lane = np.ascontiguousarray
    p0 = e((n, 6))
    for i in range(n):
        _row_setup(i, P.g, St.psi0e, St.psi0v, p0[i, :3], p0[i, 3:])
    pol = lane(np.broadcast_to(P.pol, (n, 7)).T) if P.has_policy else np.zeros((7, n))
    return Lanes(
        y=lane(np.concatenate([St.eta.T, St.V.T])), z=np.zeros((6, n)), k1=np.zeros((6, n)), k2=np.zeros((6, n)), k3=np.zeros((6, n)),
        k4=np.zeros((6, n)), us=lane(St.u_s.T), uh=np.zeros((3, n)),
        tau=np.zeros((3, n)), w=np.zeros((3, n)), ptau=lane(A.peak_tau.T), pu=lane(A.peak_u.T), kg=lane(St.kg.T),
        pol=pol, p0=p0, kmin=e(n), wsum=e(n), mg=e(n), err=e(n), e2=e(n), ev=np.zeros((3, n)),
        zs=np.zeros((6, n)), run_s=e(n), run_a=e(n), rsafe=e((m, n)), rdang=e((m, n)),
        dang=e(n), safe=e(n), fin=np.ones(n, dtype=np.bool_),
        trig=np.zeros((2, n)), ed=np.zeros(3), edd=np.zeros(3), just=np.zeros(n, dtype=np.bool_), wrapx=np.zeros(n, dtype=np.bool_))


def _lane_signals(X: Exogenous, n: int) -> Exogenous:
    """One block's signals per lane: ``ed``, ``edd``, ``uh`` as (steps, 3, columns), a signal of one row
    kept as one column (the kernel reads column 0 for every lane), one of a row per scenario padded to the
    ``n`` lanes (copies of row 0); the disturbance as it is (one for the batch)."""
    def lanes(a):
        if a.shape[1] == 1:
            return np.ascontiguousarray(a.transpose(0, 2, 1))
        out = np.empty((a.shape[0], 3, n))
        out[:, :, :a.shape[1]] = a.transpose(0, 2, 1)
        out[:, :, a.shape[1]:] = out[:, :, :1]
        return out
    return Exogenous(lanes(X.ed), lanes(X.edd), lanes(X.uh), X.d)


def _unpadded(St: State, A, L: Lanes, B: int):
    """``(St, A)`` of the ``B`` rows of the run, with the lanes' plant state, held input, peaks and ``k``."""
    St = St._replace(eta=L.y[:3].T.copy(), V=L.y[3:].T.copy(), u_s=L.us.T.copy(), kg=L.kg.T.copy())
    A = A._replace(peak_tau=L.ptau.T.copy(), peak_u=L.pu.T.copy())
    return State(*(a[:B] for a in St)), type(A)(*(a[:B] for a in A))


def run_lanes(problem, modes, options, row_clocks, row_blends):
    """:func:`usv_verify.sim.compiled_marshal.run_compiled` on this kernel: the same packing, blocks and result."""
    from usv_verify.sim import compiled_marshal as M
    from usv_verify.sim.compiled_types import N_REC3, Record, _work
    from usv_verify.sim.types import initial_accumulators, make_result
    settle_after = problem.controller.settling_time if options.settle_after is None else options.settle_after
    P = M._params(problem, modes, options, row_clocks, row_blends, settle_after)
    St = M._initial_state(problem, P)
    A = initial_accumulators(problem.polytope, St.eta, St.V)
    n_rec = P.n_steps // P.rec_every + 1 if P.rec else 0
    B = problem.batch
    R = Record(np.zeros((n_rec, B, N_REC3, 3)), np.zeros((n_rec, B, 2)), np.zeros((n_rec, B), dtype=np.bool_))
    W = _work(P.S.shape[0])
    n = _lane_count(B)
    P, St, A = _padded(P, St, A, n)
    L = _lanes(P, St, A)
    nb = M._block_length(problem)
    with np.errstate(all="ignore"):
        for n0 in range(0, P.n_steps + 1, nb):
            if not St.alive.any() and (not P.rec or St.n_last.max() < n0):
                break
            n1 = min(n0 + nb, P.n_steps + 1)
            _run_lanes(n0, n1, P, St, A, R, _lane_signals(M._exogenous(problem, n0, n1, P.dt), n), W, L)
    St, A = _unpadded(St, A, L, B)
    statuses, messages = M._statuses(problem, St)
    return make_result(problem, (modes, row_clocks, row_blends), options, status=statuses, t_stop=St.t_stop,
                       messages=messages, settle_after=settle_after, acc=A, eta=St.eta, V=St.V,
                       series=M._series(P, St, R), engine="compiled-lanes")
