"""Continuous-time autonomy holds, compiled: DOP853 with dense output and event location, over a batch of holds.

:func:`usv_verify.analyses.handover.continuous.hold_continuous` integrates one hold with ``solve_ivp``
(DOP853, rtol 1e-8, atol 1e-10) in chunks of 0.5 s, the right-hand side and both events (the barrier,
terminal; leaving P_a, not terminal) called back in Python, and reads its metrics on a 0.5 ms grid of the
dense output. This module runs the same algorithm in machine code, the right-hand side being
:func:`usv_verify.sim.compiled_loop.rhs_row`:

* the integrator is scipy's DOP853 step for step (:class:`scipy.integrate.DOP853`: its coefficients,
  imported from scipy, its initial step, error norm, step-size control, 7th-order dense output and
  its count of evaluations), so that the two take the same steps up to rounding;
* events as in ``solve_ivp``: a sign change of an event function between two accepted steps in its
  direction is located on the step's dense output to ``4 eps (1 + |t|)`` (bisection; ``solve_ivp``
  uses Brent's method with the same tolerance); the barrier stops the chunk at its root;
* the metrics as in ``hold_continuous``: the smallest row margin, the peak speed and the recovery
  test on the grid and at every step end, the first exit and its face, and the same stopping rules.

:func:`run_holds` returns, per hold, the numbers ``hold_continuous`` turns into a
:class:`~usv_verify.analyses.handover.continuous.ContinuousOutcome` (the messages stay there, single-sourced).
Whether a hold runs here or in ``solve_ivp`` is chosen by :func:`choose_integrator`
(:func:`preferred_integrator` forces one, e.g. ``solve_ivp`` as the reference).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
from typing import NamedTuple

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from usv_verify.errors import InvalidParameter

from . import compiled_jit as _j
from . import compiled_loop as _L
from . import compiled_scalar as _s
from . import compiled_types as _t
from .compiled_jit import enable_cache, noticed_call

__all__ = ["INTEGRATORS", "preferred_integrator", "choose_integrator", "run_holds", "HoldNumbers", "noticed_call",
           "enable_cache",
           "OK", "BREACHED", "PRECONDITION", "FAILED_NFEV", "FAILED_STEP", "MSG_INSIDE", "MSG_RECOVERED",
           "MSG_BACK", "MSG_STILL_OUT", "MSG_OUT_AT_END", "MSG_OUTSIDE"]

#: the integrators of a continuous hold: ``auto`` (compiled where it can), ``compiled``, ``solve_ivp``
INTEGRATORS = ("auto", "compiled", "solve_ivp")

_PREFERRED: contextvars.ContextVar[str | None] = contextvars.ContextVar("usv_verify_integrator", default=None)


@contextlib.contextmanager
def preferred_integrator(name: str | None):
    """Inside the block every continuous hold uses ``name`` (None: no change; ``auto``: the default)."""
    if name is None:
        yield
        return
    if name not in INTEGRATORS:
        raise InvalidParameter("integrator", name, f"must be one of {list(INTEGRATORS)}")
    token = _PREFERRED.set(name)
    try:
        yield
    finally:
        _PREFERRED.reset(token)


def choose_integrator(problem, asked: str | None = None) -> tuple[str, str]:
    """``(integrator, why)``: ``asked`` (else the enclosing :func:`preferred_integrator`, else ``auto``);
    ``auto`` is ``compiled`` unless :func:`usv_verify.sim.compiled_loop.unsupported_reason` says why not."""
    wanted = asked or _PREFERRED.get() or "auto"
    if wanted not in INTEGRATORS:
        raise InvalidParameter("integrator", wanted, f"must be one of {list(INTEGRATORS)}")
    if wanted == "solve_ivp":
        return "solve_ivp", "asked for"
    reason = _L.unsupported_reason(problem)
    if reason is None:
        return "compiled", "supported"
    if wanted == "compiled":
        raise InvalidParameter("integrator", "compiled", f"cannot integrate this hold: {reason}")
    return "solve_ivp", reason


#: status codes of a hold (mapped onto :class:`usv_verify.sim.types.Status` by the caller)
OK, BREACHED, PRECONDITION, FAILED_NFEV, FAILED_STEP = range(5)
#: which message an ``OK`` hold ends with (see ``hold_continuous``)
MSG_INSIDE, MSG_RECOVERED, MSG_BACK, MSG_STILL_OUT, MSG_OUT_AT_END, MSG_OUTSIDE = range(6)

# -- scipy's DOP853 tableau (scipy.integrate._ivp.dop853_coefficients; as scipy.integrate.DOP853 slices it)
_NS = _dop.N_STAGES  # 12
_NSE = _dop.N_STAGES_EXTENDED  # 16
_A = np.ascontiguousarray(_dop.A, dtype=float)
_B = np.ascontiguousarray(_dop.B, dtype=float)
_C = np.ascontiguousarray(_dop.C, dtype=float)
_E3 = np.ascontiguousarray(_dop.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop.E5, dtype=float)
_D = np.ascontiguousarray(_dop.D, dtype=float)
_NPOW = _dop.INTERPOLATOR_POWER  # 7
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERR_EXP = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)
_EPS = float(np.finfo(float).eps)
_N = _L.N_STATE

#: float outputs per hold: smallest margin, its time, first exit, peak speed, recovery, end, failure time
(F_MIN, F_TMIN, F_EXIT, F_SPEED, F_REC, F_TEND, F_TFAIL, N_F) = range(8)
#: integer outputs per hold: status, face of the smallest margin, exit face, evaluations, message
(I_STATUS, I_FACE, I_EXITFACE, I_NFEV, I_MSG, N_I) = range(6)


class Scratch(NamedTuple):
    """Work arrays of one hold (allocated by the driver: the kernel allocates nothing)."""

    K: np.ndarray  # (16, 21) stages
    F: np.ndarray  # (7, 21) dense-output coefficients
    y: np.ndarray
    yn: np.ndarray
    yt: np.ndarray
    f: np.ndarray
    ed: np.ndarray
    edd: np.ndarray
    d: np.ndarray
    rm: np.ndarray
    rs: np.ndarray
    rd: np.ndarray
    nbad: np.ndarray  # (1,) int64: evaluations of the right-hand side where the controller's output was invalid


def _scratch(m: int) -> Scratch:
    e = np.empty
    return Scratch(e((_NSE, _N)), e((_NPOW, _N)), e(_N), e(_N), e(_N), e(_N), e(3), e(3), e(3), e(m),
                   e(m, dtype=np.bool_), e(m, dtype=np.bool_), np.zeros(1, dtype=np.int64))


_njit = _j.njit


@_njit
def _rms(v, scale):
    s = 0.0
    for k in range(v.shape[0]):
        q = v[k] / scale[k]
        s += q * q
    return math.sqrt(s / v.shape[0])


@_njit
def _rhs(H, i, t, y, X, W, dy):
    """``dy = f(t, y)`` (:func:`compiled_loop.rhs_row`), counting in ``X.nbad[0]`` the evaluations where the
    controller's output is invalid (``ClosedLoop.invalid`` of the ``solve_ivp`` path)."""
    if not _L.rhs_row(H, i, t, y, W, X.ed, X.edd, X.d, dy):
        X.nbad[0] += 1


@_njit
def _stage(H, i, t, h, s, y, X, W):
    """Stage ``s`` of the tableau: ``K[s] = f(t + c_s h, y + h sum_j a_sj K[j])``."""
    K, yt = X.K, X.yt
    for k in range(_N):
        acc = 0.0
        for j in range(s):
            acc += K[j, k] * _A[s, j]
        yt[k] = y[k] + acc * h
    _rhs(H, i, t + _C[s] * h, yt, X, W, K[s])


@_njit
def _attempt(H, i, t, h, X, W, rtol, atol):
    """One DOP853 step of size ``h`` from ``(t, X.y)`` with ``K[0] = X.f``: ``X.yn``, ``K[12] = f(t + h,
    yn)``; returns the error norm (scipy's ``_estimate_error_norm``)."""
    K, y, yn = X.K, X.y, X.yn
    for k in range(_N):
        K[0, k] = X.f[k]
    for s in range(1, _NS):
        _stage(H, i, t, h, s, y, X, W)
    for k in range(_N):
        acc = 0.0
        for j in range(_NS):
            acc += K[j, k] * _B[j]
        yn[k] = y[k] + h * acc
    _rhs(H, i, t + h, yn, X, W, K[_NS])
    e5 = 0.0
    e3 = 0.0
    for k in range(_N):
        sc = atol + max(abs(y[k]), abs(yn[k])) * rtol
        a5 = 0.0
        a3 = 0.0
        for j in range(_NS + 1):
            a5 += K[j, k] * _E5[j]
            a3 += K[j, k] * _E3[j]
        a5 /= sc
        a3 /= sc
        e5 += a5 * a5
        e3 += a3 * a3
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * _N)


@_njit
def _dense(H, i, t_old, h, X, W):
    """The extra stages and the interpolant of the accepted step ``[t_old, t_old + h]`` (``X.y`` its start,
    ``X.yn`` its end, ``K[0]``/``K[12]`` the derivatives there) into ``X.F``."""
    K, F, y, yn = X.K, X.F, X.y, X.yn
    for s in range(_NS + 1, _NSE):
        _stage(H, i, t_old, h, s, y, X, W)
    for k in range(_N):
        dlt = yn[k] - y[k]
        F[0, k] = dlt
        F[1, k] = h * K[0, k] - dlt
        F[2, k] = 2.0 * dlt - h * (K[_NS, k] + K[0, k])
        for r in range(_NPOW - 3):
            acc = 0.0
            for j in range(_NSE):
                acc += _D[r, j] * K[j, k]
            F[3 + r, k] = h * acc


@_njit
def _interp(X, t_old, h, t, out):
    """The dense output at ``t`` (scipy's ``Dop853DenseOutput``) into ``out``."""
    x = (t - t_old) / h
    F = X.F
    for k in range(_N):
        v = 0.0
        for r in range(_NPOW):
            v += F[_NPOW - 1 - r, k]
            v *= x if r % 2 == 0 else 1.0 - x
        out[k] = v + X.y[k]


@_njit
def _event(H, i, which, t, y, W, X):
    """Event 0: the barrier (:func:`compiled_loop.barrier_row`); 1: the signed margin to P_a."""
    if which == 0:
        return _L.barrier_row(H, i, t, y, W, X.ed, X.edd)
    return _s._signed_margin(y, H.S, H.T, H.norms)


@_njit
def _root(H, i, which, t_old, h, t_new, X, W, yb):
    """The root of event ``which`` on the step's dense output, bracketed by ``[t_old, t_new]`` (from >= 0 to
    <= 0), to ``4 eps (1 + |t|)``."""
    a, b = t_old, t_new
    _interp(X, t_old, h, a, yb)
    if _event(H, i, which, a, yb, W, X) == 0.0:
        return a
    while b - a > 4.0 * _EPS * (1.0 + abs(b)):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        _interp(X, t_old, h, m, yb)
        fm = _event(H, i, which, m, yb, W, X)
        if fm == 0.0:
            return m
        if fm > 0.0:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


@_njit
def _initial_step(H, i, t0, t_bound, X, W, rtol, atol):
    """scipy's ``select_initial_step`` (order 7) from ``(t0, X.y)`` with ``X.f`` (one evaluation)."""
    y, f, yt, K = X.y, X.f, X.yt, X.K
    span = abs(t_bound - t0)
    if span == 0.0:
        return 0.0
    d0 = 0.0
    d1 = 0.0
    for k in range(_N):
        sc = atol + abs(y[k]) * rtol
        d0 += (y[k] / sc) ** 2
        d1 += (f[k] / sc) ** 2
    d0 = math.sqrt(d0 / _N)
    d1 = math.sqrt(d1 / _N)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, span)
    for k in range(_N):
        yt[k] = y[k] + h0 * f[k]
    _rhs(H, i, t0 + h0, yt, X, W, K[1])
    d2 = 0.0
    for k in range(_N):
        sc = atol + abs(y[k]) * rtol
        d2 += ((K[1, k] - f[k]) / sc) ** 2
    d2 = math.sqrt(d2 / _N) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, span)


@_njit
def _settled_safe(H, i, t, y, X):
    """In R_s and P_a (:func:`usv_verify.analyses.handover.budget.safe_set_test`) and settled on the reference."""
    S, T, rs, rd = H.S, H.T, X.rs, X.rd
    b1, b2 = H.b1, H.b2
    c, s = math.cos(y[2]), math.sin(y[2])
    w0, w1, w2 = c * y[3] - s * y[4], s * y[3] + c * y[4], y[5]
    for r in range(S.shape[0]):
        x = y[0] * S[r, 0] + y[1] * S[r, 1] + y[2] * S[r, 2] + T[r]
        xd = w0 * S[r, 0] + w1 * S[r, 1] + w2 * S[r, 2]
        g2 = 1.0 / (x + b2) - 1.0 / b2 if x > -b2 else _s._INF
        g1 = 1.0 / (x + b1) - 1.0 / b1 if x > -b1 else _s._INF
        rs[r] = (x < -b2) or (xd <= g2)
        rd[r] = (x >= -b1) and ((not H.printed_band) or x < 0.0) and (xd >= g1)
    groups = H.groups
    for q in range(groups.shape[0]):
        for p in range(groups.shape[1]):
            if (not rs[groups[q, p]]) or rd[groups[q, p]]:
                return False
    if not _s._signed_margin(y, S, T, H.norms) > 0.0:
        return False
    _L.reference_row(H, i, t, X.ed, X.edd)
    rate = (w0 - X.edd[0], w1 - X.edd[1], w2 - X.edd[2])
    for p in range(3):
        if not abs(_s._tracking_error(y, X.ed, p)) <= H.psi_inf_e:
            return False
        if not abs(rate[p]) <= H.psi_inf_v:
            return False
    return True


@_njit
def _point(H, i, t, y, t_h, acc, X):
    """One point of the check grid or a step end: the row margins (smallest, its time and face), the
    speed, the first recovery; returns the smallest margin at the point. ``acc`` = (min, t_min, face,
    speed, recovered, chunk start) of the chunk."""
    S, T, norms, rm = H.S, H.T, H.norms, X.rm
    m = _s._INF
    face = 0
    for r in range(S.shape[0]):
        rm[r] = -(y[0] * S[r, 0] + y[1] * S[r, 1] + y[2] * S[r, 2] + T[r]) / norms[r]
        if rm[r] < m:
            m, face = rm[r], r
    if m < acc[0]:
        acc[0], acc[1], acc[2] = m, t - t_h, face
    acc[3] = max(acc[3], math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5]))
    if math.isnan(acc[4]) and _settled_safe(H, i, t, y, X):
        acc[4] = t
    return m


@_njit
def _face_at(H, y):
    m = _s._INF
    face = 0
    for r in range(H.S.shape[0]):
        v = -(y[0] * H.S[r, 0] + y[1] * H.S[r, 1] + y[2] * H.S[r, 2] + H.T[r]) / H.norms[r]
        if v < m:
            m, face = v, r
    return face


@_njit
def _chunk(H, i, t, t1, t_h, grid_dt, X, W, rtol, atol, nfev, max_nfev, acc, ev, yb):
    """``solve_ivp`` over ``[t, t1]`` from ``X.y`` with both events, the check points processed into ``acc``,
    the first exit of the chunk into ``ev`` = (time, face). Returns ``(code, t_stop, m_last, nfev)``:
    code 0 reached ``t1``, 1 barrier event, -1 step too small, -2 more than ``max_nfev`` evaluations.
    ``X.y`` is the state at ``t_stop`` on return."""
    if nfev + 2 > max_nfev:
        return -2, t, 0.0, max_nfev + 1
    _rhs(H, i, t, X.y, X, W, X.f)
    h_abs = _initial_step(H, i, t, t1, X, W, rtol, atol)
    nfev += 2
    gb = _event(H, i, 0, t, X.y, W, X)
    gl = _event(H, i, 1, t, X.y, W, X)
    m_last = 0.0
    kg = 0  # next grid point t + kg grid_dt
    while True:
        min_step = 10.0 * abs(np.nextafter(t, _s._INF) - t)
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                return -1, t, m_last, nfev
            t_new = t + h_abs
            if t_new - t1 > 0.0:
                t_new = t1
            h = t_new - t
            h_abs = abs(h)
            if nfev + 12 > max_nfev:
                return -2, t, m_last, max_nfev + 1
            nfev += 12
            err = _attempt(H, i, t, h, X, W, rtol, atol)
            if err < 1.0:
                factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, _SAFETY * err ** _ERR_EXP)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            fct = _SAFETY * err ** _ERR_EXP
            h_abs *= fct if fct > _MIN_FACTOR else _MIN_FACTOR
            rejected = True
        if nfev + 3 > max_nfev:
            return -2, t, m_last, max_nfev + 1
        nfev += 3
        _dense(H, i, t, h, X, W)
        gb_new = _event(H, i, 0, t_new, X.yn, W, X)
        gl_new = _event(H, i, 1, t_new, X.yn, W, X)
        stop = gb >= 0.0 and gb_new <= 0.0
        t_end = _root(H, i, 0, t, h, t_new, X, W, yb) if stop else t_new
        if gl >= 0.0 and gl_new <= 0.0 and math.isnan(ev[0]):
            te = _root(H, i, 1, t, h, t_new, X, W, yb)
            if not (stop and te > t_end):
                _interp(X, t, h, te, yb)
                ev[0], ev[1] = te, _face_at(H, yb)
        while True:  # the check grid inside the step, then its end
            tg = acc[5] + kg * grid_dt  # np.arange(t_chunk, t_stop, GRID_DT)
            if not tg < t_end:
                break
            if tg >= t:
                _interp(X, t, h, tg, yb)
                _point(H, i, tg, yb, t_h, acc, X)
            kg += 1
        if stop:
            _interp(X, t, h, t_end, yb)
        else:
            for k in range(_N):
                yb[k] = X.yn[k]
        m_last = _point(H, i, t_end, yb, t_h, acc, X)
        for k in range(_N):
            X.y[k] = yb[k]
            X.f[k] = X.K[_NS, k]
        t = t_end
        gb, gl = gb_new, gl_new
        if stop:
            return 1, t, m_last, nfev
        if t >= t1:
            return 0, t, m_last, nfev


@_njit
def _hold_row(H, i, y0, t_h, hold, chunk, grid_dt, after_exit, max_nfev, rtol, atol, X, W, yb, acc, cacc,
              ev, of, oi):
    """Hold ``i`` (``hold_continuous``'s loop of chunks): results into ``of[i]``, ``oi[i]``."""
    for k in range(_N):
        X.y[k] = y0[k]
    acc[0] = _s._INF
    acc[3] = math.sqrt(y0[3] * y0[3] + y0[4] * y0[4] + y0[5] * y0[5])
    face0 = 0
    for r in range(H.S.shape[0]):
        v = -(y0[0] * H.S[r, 0] + y0[1] * H.S[r, 1] + y0[2] * H.S[r, 2] + H.T[r]) / H.norms[r]
        if v < acc[0]:
            acc[0], face0 = v, r
    acc[1], acc[2], acc[4] = 0.0, face0, np.nan
    exit_t, exit_face = np.nan, -1
    oi[i, I_STATUS], oi[i, I_MSG], of[i, F_TFAIL] = OK, MSG_INSIDE, np.nan
    nfev = 0
    t = t_h
    if _L.barrier_row(H, i, t, X.y, W, X.ed, X.edd) <= 0.0:
        oi[i, I_STATUS] = PRECONDITION
    ended = False
    while oi[i, I_STATUS] == OK and t < t_h + hold - 1e-12:
        t1 = min(t + chunk, t_h + hold)
        for k in range(5):
            cacc[k] = acc[k]
        cacc[5] = t
        ev[0], ev[1] = np.nan, -1.0
        code, t_stop, m_last, nfev = _chunk(H, i, t, t1, t_h, grid_dt, X, W, rtol, atol, nfev, max_nfev, cacc,
                                            ev, yb)
        if code == -2:
            oi[i, I_STATUS] = FAILED_NFEV
            break
        for k in range(5):
            acc[k] = cacc[k]
        if math.isnan(exit_t) and not math.isnan(ev[0]):
            exit_t, exit_face = ev[0] - t_h, int(ev[1])
        t = t_stop
        if code == -1:
            oi[i, I_STATUS], of[i, F_TFAIL] = FAILED_STEP, t
            break
        if code == 1:
            oi[i, I_STATUS] = BREACHED
            break
        rec = acc[4]
        if not math.isnan(rec) or (not math.isnan(exit_t) and m_last > 0.0):
            oi[i, I_MSG] = MSG_RECOVERED if not math.isnan(rec) else MSG_BACK
            ended = True
            break
        if not math.isnan(exit_t) and t - t_h >= exit_t + after_exit:
            oi[i, I_MSG] = MSG_STILL_OUT
            ended = True
            break
    if oi[i, I_STATUS] == OK and not ended:
        if not math.isnan(exit_t):
            oi[i, I_MSG] = MSG_OUT_AT_END
        elif acc[0] < 0.0:
            oi[i, I_MSG] = MSG_OUTSIDE
    of[i, F_MIN], of[i, F_TMIN], oi[i, I_FACE] = acc[0], acc[1], int(acc[2])
    of[i, F_EXIT], oi[i, I_EXITFACE] = exit_t, exit_face
    of[i, F_SPEED] = acc[3]
    of[i, F_REC] = acc[4] - t_h
    of[i, F_TEND] = t - t_h
    oi[i, I_NFEV] = nfev


@_njit
def _hold_rows(H, Y0, T_h, hold, chunk, grid_dt, after_exit, max_nfev, rtol, atol, X, W, yb, acc, cacc, ev, of, oi):
    """Every hold of the batch, one after the other (:func:`_hold_row`)."""
    for i in range(Y0.shape[0]):
        _hold_row(H, i, Y0[i], T_h[i], hold, chunk, grid_dt, after_exit, max_nfev, rtol, atol, X, W, yb, acc,
                  cacc, ev, of, oi)


class HoldNumbers(NamedTuple):
    """What :func:`run_holds` returns per hold (arrays of B): ``status`` (:data:`OK` ... :data:`FAILED_STEP`),
    ``message`` (:data:`MSG_INSIDE` ...: how an ``OK`` hold ended), ``min_margin`` and ``t_min`` (s after the
    hand-over) with ``face_min`` (a row of the set), ``exit_time`` (NaN: none) and ``exit_face`` (-1),
    ``peak_speed``, ``recovered_at`` (NaN: not), ``t_end`` (relative), ``t_fail`` (absolute time of a
    too-small step), ``nfev``."""

    status: np.ndarray
    message: np.ndarray
    min_margin: np.ndarray
    t_min: np.ndarray
    face_min: np.ndarray
    exit_time: np.ndarray
    exit_face: np.ndarray
    peak_speed: np.ndarray
    recovered_at: np.ndarray
    t_end: np.ndarray
    t_fail: np.ndarray
    nfev: np.ndarray


#: the dispatchers of this module and of compiled_loop (their on-disk caches are enabled at the first run)
_OWN = (_hold_rows,)


@functools.cache
def _enable_cache() -> None:
    enable_cache(_hold_rows)


def run_holds(problem, clock, y0, t_start, hold: float, *, chunk: float = 0.5, grid_dt: float = 0.0005,
              after_exit: float = 1.0, max_nfev: int = 20_000, rtol: float = 1e-8, atol: float = 1e-10,
              barrier_tol: float = 1e-4, params=None) -> HoldNumbers:
    """The continuous holds of ``problem`` (its controller, reference of 1 or B rows, plant, set, switch) from
    ``y0`` (B, 21) at the absolute times ``t_start`` (B,) with the envelope clocks of ``clock`` (B rows),
    each for ``hold`` s (the algorithm of ``hold_continuous``). ``params`` (a :class:`LoopParams`) replaces
    the packed problem: tests plant faults that way."""
    y0 = np.ascontiguousarray(np.atleast_2d(y0), dtype=float)
    B = y0.shape[0]
    H = _L.loop_params(problem, clock, barrier_tol) if params is None else params
    X = _scratch(H.S.shape[0])
    W = _t._work(H.S.shape[0])
    of = np.full((B, N_F), np.nan)
    oi = np.zeros((B, N_I), dtype=np.int64)
    args = (H, y0, np.ascontiguousarray(t_start, dtype=float), float(hold), float(chunk), float(grid_dt),
            float(after_exit), int(max_nfev), float(rtol), float(atol), X, W, np.empty(_N), np.empty(6),
            np.empty(6), np.empty(2), of, oi)
    _enable_cache()
    with np.errstate(all="ignore"):
        noticed_call(_hold_rows, "the continuous-time hold kernel", *args)
    return HoldNumbers(status=oi[:, I_STATUS].copy(), message=oi[:, I_MSG].copy(), min_margin=of[:, F_MIN].copy(),
                       t_min=of[:, F_TMIN].copy(), face_min=oi[:, I_FACE].copy(), exit_time=of[:, F_EXIT].copy(),
                       exit_face=oi[:, I_EXITFACE].copy(), peak_speed=of[:, F_SPEED].copy(),
                       recovered_at=of[:, F_REC].copy(), t_end=of[:, F_TEND].copy(), t_fail=of[:, F_TFAIL].copy(),
                       nfev=oi[:, I_NFEV].copy())
