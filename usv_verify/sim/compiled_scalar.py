"""The model's pieces for one row, compiled: the scalar re-implementation of eq. 2, 20-37 the kernels share.

Each function here computes what a model function of :mod:`usv_verify.model` computes for one row (3-vectors
and scalars, numba-compiled, :data:`~usv_verify.sim.compiled_jit.njit`), in the same order of operations, so
that a kernel built from them agrees with the numpy engine to rounding: the envelopes (:func:`_envelope`), the
barrier levels and their terms (:func:`_level`, :func:`_position_level`, :func:`_velocity_level`), eq. 31
(:func:`_alpha`), the regressor (:func:`_regressor`), eq. 2 (:func:`_derivs`), the signed margin to P_a
(:func:`_signed_margin`) and the human's policy (:func:`_policy_uh`). The row-wise phases
(:mod:`.compiled_phases`), the continuous closed loop (:mod:`.compiled_loop`) and the hand-over kernels inline them.

Also here: the integer codes the kernels keep (stop codes, row modes) and the layout of the controller's
scalars in one float array ``g`` (:func:`_controller_scalars` packs it).
"""

from __future__ import annotations

import math

import numpy as np

from usv_verify.model.controller import FtppcDesign, TermForm
from usv_verify.model.performance import FixedTimeEnvelope

from .compiled_jit import njit as _njit
from .types import StopCode

__all__ = ["OK", "DIVERGED", "BREACHED", "PRECONDITION", "PLANT_DIVERGED", "AUTO", "HUMAN", "SHARED", "N_CTRL"]

#: the stop codes a row's status is kept as (:class:`StopCode`, mapped onto :class:`Status` by
#: :data:`usv_verify.sim.types.STOP_CODES`), as plain ints for numba
OK, DIVERGED, BREACHED, PRECONDITION, PLANT_DIVERGED = (int(StopCode[name]) for name in (
    "OK", "DIVERGED", "BREACHED", "PRECONDITION", "PLANT_DIVERGED"))
#: row modes
AUTO, HUMAN, SHARED = 0, 1, 2
#: controller scalars, packed into one float array: indices
(G_KETA, G_KV, G_LETA, G_LV, G_DELTA, G_RHO, G_SIGMA, G_FORM, F_TAU, F_M, F_B, F_BBAR,
 EE_KIND, EE_PSI0, EE_INF, EE_RATE, EE_A, EV_KIND, EV_PSI0, EV_INF, EV_RATE, EV_A, N_CTRL) = range(23)

_PI = math.pi
_TWO_OVER_PI = 2.0 / math.pi
_INF = math.inf


@_njit
def _envelope(kind, p0, psi_inf, rate, a, t):
    """``(psi, psi_dot)``: :meth:`FixedTimeEnvelope.value_rate` (kind 0) or the exponential one (kind 1).

    ``p0`` is :func:`_envelope_start` of the initial width: ``psi0**a`` for kind 0 (the same power
    the numpy engine takes every sample, taken once here), ``psi0`` for kind 1.
    """
    if kind == 0.0:
        base = p0 - a * rate * t
        if base > 0.0:
            r = base ** ((1.0 - a) / a)
        else:
            base = 0.0
            r = 0.0
        return base * r + psi_inf, -rate * r
    decay = p0 * math.exp(-rate * t)
    return decay + psi_inf, -rate * decay


@_njit
def _envelope_start(kind, psi0, a):
    return psi0 ** a if kind == 0.0 else psi0


@_njit
def _wrap(a):
    """:func:`usv_verify.model.plant.wrap_angle` of one angle."""
    w = (a + _PI) % (2.0 * _PI) - _PI
    if w >= _PI:
        w -= 2.0 * _PI
    return w


@_njit
def _level(e, psi, psi_dot, k, l, form, sigma):
    """One DOF of :meth:`FtppcDesign._levels`: ``(z, inside, v, common)`` (see controller.py)."""
    ratio = e / psi
    inside = abs(ratio) < 1.0
    z = math.tan((0.5 * _PI) * ratio) if inside else np.nan
    k2 = k * k
    c = _PI / (2.0 * k2)
    z2 = z * z
    theta = c * z2
    tn = math.tan(theta)
    sec2 = 1.0 + tn * tn
    q = (0.5 * _PI) * (1.0 + z2)
    v = sec2 - (k2 / q) * tn
    a3 = (0.5 * k2) * psi_dot / (v * q * q)
    if form == 0.0:  # limit-stable
        toz = c * z * (tn / theta if theta > 0.0 else 1.0)
    else:  # sigma guard
        toz = tn / z if abs(z) >= sigma else 0.0
    T1 = (l * psi) * toz / (q * sec2)
    T2 = T1 * (k2 * tn) / (v * q)
    T3a = a3 * toz
    T3b = a3 * z * tn
    common = psi_dot * _TWO_OVER_PI * math.atan(z) - T1 - T2 - T3a - T3b
    return z, inside, v, common


@_njit
def _ev2_over_2vz(z, psi, v, form, sigma):
    """:func:`usv_verify.model.controller._ev2_over_2vz` of one DOF."""
    if form == 0.0:
        if abs(z) < 1e-4:
            aoz = 1.0 - z * z / 3.0
        else:
            aoz = math.atan(z) / z
        return (psi * _TWO_OVER_PI) ** 2 * z * aoz ** 2 / (2.0 * v)
    if abs(z) >= sigma:
        e_V = psi * _TWO_OVER_PI * math.atan(z)
        return e_V * e_V / (2.0 * v * z)
    return 0.0


@_njit
def _nan_to_num(x):
    if math.isnan(x):
        return 0.0
    if x == _INF:
        return 1.7976931348623157e308
    if x == -_INF:
        return -1.7976931348623157e308
    return x


@_njit
def _fmax(a, b):
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b


@_njit
def _fmin(a, b):
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a <= b else b


@_njit
def _tracking_error(eta_i, ed, p):
    """DOF ``p`` of :func:`usv_verify.model.controller.tracking_error` (heading wrapped)."""
    e = eta_i[p] - ed[p]
    return _wrap(e) if p == 2 else e


@_njit
def _position_level(g, tloc, p0e, eta_i, ed, ee, pse, ze, ve, ce):
    """Step 1 of :meth:`FtppcDesign._levels` for one row: errors, envelopes, ``z``, ``v`` and the
    shared terms of the three position DOF into the (3,) arrays; returns ``(inside barrier,
    psi, psi_dot of the last DOF)``. Envelopes whose starts agree share one power (same
    arguments, same values)."""
    ok = True
    pe, pe_dot = _envelope(g[EE_KIND], p0e[0], g[EE_INF], g[EE_RATE], g[EE_A], tloc)
    for p in range(3):
        if p > 0 and p0e[p] != p0e[p - 1]:
            pe, pe_dot = _envelope(g[EE_KIND], p0e[p], g[EE_INF], g[EE_RATE], g[EE_A], tloc)
        e = _tracking_error(eta_i, ed, p)
        ee[p] = e
        pse[p] = pe
        z, inside, v, common = _level(e, pe, pe_dot, g[G_KETA], g[G_LETA], g[G_FORM], g[G_SIGMA])
        ok = ok and inside and abs(z) < g[G_KETA]
        ze[p], ve[p], ce[p] = z, v, common
    return ok, pe, pe_dot


@_njit
def _alpha(eta_i, edd, ze, ve, ce, out):
    """Eq. 31 (:meth:`FtppcDesign._alpha`): ``alpha = J^T (eta_d_dot + common - v z)`` into ``out``."""
    j0 = edd[0] + ce[0] - ve[0] * ze[0]
    j1 = edd[1] + ce[1] - ve[1] * ze[1]
    j2 = edd[2] + ce[2] - ve[2] * ze[2]
    c, s = math.cos(eta_i[2]), math.sin(eta_i[2])
    out[0] = c * j0 + s * j1
    out[1] = -s * j0 + c * j1
    out[2] = j2


@_njit
def _velocity_level(g, tloc, p0e, p0v, pe, pe_dot, same_env, V_i, alpha_i, W):
    """Step 2 of :meth:`FtppcDesign._levels` for one row: the velocity envelopes, ``z_V``, ``v``
    and the shared terms into ``W``; returns whether every ``|z_V| < k_V``."""
    ok = True
    # the velocity envelopes share the position's power when their starts agree
    if same_env and p0v[0] == p0e[2]:
        pv, pv_dot = pe, pe_dot
    else:
        pv, pv_dot = _envelope(g[EV_KIND], p0v[0], g[EV_INF], g[EV_RATE], g[EV_A], tloc)
    for p in range(3):
        if p > 0 and p0v[p] != p0v[p - 1]:
            pv, pv_dot = _envelope(g[EV_KIND], p0v[p], g[EV_INF], g[EV_RATE], g[EV_A], tloc)
        W.psv[p] = pv
        z, inside, v, common = _level(V_i[p] - alpha_i[p], pv, pv_dot, g[G_KV], g[G_LV], g[G_FORM], g[G_SIGMA])
        ok = ok and inside and abs(z) < g[G_KV]
        W.zv[p], W.vv[p], W.cv[p] = z, v, common
    return ok


@_njit
def _regressor(V_i, Cm, CD, w):
    """``w = C(V) V + D V`` of the controller's model into ``w`` (eq. 36)."""
    a_ = Cm[1] * V_i[1] + Cm[2] * V_i[2]
    b_ = Cm[0] * V_i[0]
    w[0] = -a_ * V_i[2] + (V_i[0] * CD[0, 0] + V_i[1] * CD[0, 1] + V_i[2] * CD[0, 2])
    w[1] = b_ * V_i[2] + (V_i[0] * CD[1, 0] + V_i[1] * CD[1, 1] + V_i[2] * CD[1, 2])
    w[2] = (a_ * V_i[0] - b_ * V_i[1]) + (V_i[0] * CD[2, 0] + V_i[1] * CD[2, 1] + V_i[2] * CD[2, 2])


@_njit
def _derivs(eta, V, u, d, Pm, PD, PMinv, ke, kv):
    """Eq. 2 (:func:`usv_verify.model.plant.derivatives`) into ``ke``, ``kv``."""
    a = Pm[1] * V[1] + Pm[2] * V[2]
    b = Pm[0] * V[0]
    f0 = u[0] - (-a * V[2]) - (V[0] * PD[0, 0] + V[1] * PD[0, 1] + V[2] * PD[0, 2]) + d[0]
    f1 = u[1] - (b * V[2]) - (V[0] * PD[1, 0] + V[1] * PD[1, 1] + V[2] * PD[1, 2]) + d[1]
    f2 = u[2] - (a * V[0] - b * V[1]) - (V[0] * PD[2, 0] + V[1] * PD[2, 1] + V[2] * PD[2, 2]) + d[2]
    c, s = math.cos(eta[2]), math.sin(eta[2])
    ke[0] = c * V[0] - s * V[1]
    ke[1] = s * V[0] + c * V[1]
    ke[2] = V[2]
    for i in range(3):
        kv[i] = f0 * PMinv[i, 0] + f1 * PMinv[i, 1] + f2 * PMinv[i, 2]


@_njit
def _signed_margin(eta_i, S, T, norms):
    """:meth:`Polytope.signed_margin` of one point: ``min_j -(s_j . eta + t_j) / ||s_j||``."""
    mg = _INF
    for q in range(S.shape[0]):
        x = eta_i[0] * S[q, 0] + eta_i[1] * S[q, 1] + eta_i[2] * S[q, 2] + T[q]
        mg = min(mg, -x / norms[q])
    return mg


@_njit
def _row_setup(i, g, psi0e, psi0v, p0e, p0v):
    """The envelope starts of row ``i`` into ``p0e``, ``p0v``; returns whether the position and
    velocity envelopes share their parameters (then they may share one power, see _envelope)."""
    for p in range(3):
        p0e[p] = _envelope_start(g[EE_KIND], psi0e[i, p], g[EE_A])
        p0v[p] = _envelope_start(g[EV_KIND], psi0v[i, p], g[EV_A])
    return (g[EE_KIND] == g[EV_KIND] and g[EE_INF] == g[EV_INF] and g[EE_RATE] == g[EV_RATE]
            and g[EE_A] == g[EV_A])


@_njit
def _policy_uh(pol, hi, t, eta, i, k_prev, t_last, S, T, norms, gain, out):
    """:func:`usv_verify.model.human.policy_levers` of row ``i`` times the gain, into ``out``."""
    theta = _PI * pol[hi, 0]
    a = 0.5 * (pol[hi, 1] + 1.0)
    c_r = pol[hi, 2]
    g_back = pol[hi, 3]
    tau_r = pol[hi, 4] + 1.0
    m_b = 0.25 * (pol[hi, 5] + 1.0)
    g_band = pol[hi, 6]
    rel = theta - eta[i, 2]
    c, s = math.cos(rel), math.sin(rel)
    if k_prev == 1.0 and math.isfinite(t_last) and t - t_last < tau_r:
        l0, l1, l2 = g_back * c, g_back * s, g_back * c_r
    else:
        band = g_band if _signed_margin(eta[i], S, T, norms) < m_b else 1.0
        l0, l1, l2 = a * c * band, a * s * band, c_r * band
    out[0] = min(max(l0, -1.0), 1.0) * gain[0]
    out[1] = min(max(l1, -1.0), 1.0) * gain[1]
    out[2] = min(max(l2, -1.0), 1.0) * gain[2]
    return out


def _controller_scalars(ctrl: FtppcDesign) -> np.ndarray:
    """The scalars of ``ctrl`` (gains, filter, both envelopes) as the kernels read them: ``g[G_KETA]``, ..."""
    gn, f = ctrl.gains, ctrl.filt
    out = np.zeros(N_CTRL)
    out[[G_KETA, G_KV, G_LETA, G_LV, G_DELTA, G_RHO, G_SIGMA]] = (
        gn.k_eta, gn.k_V, gn.l_eta, gn.l_V, gn.delta, gn.rho, gn.sigma)
    out[G_FORM] = 0.0 if gn.form is TermForm.LIMIT_STABLE else 1.0
    out[[F_TAU, F_M, F_B, F_BBAR]] = (f.tau_f, f.m, f.b, f.b_bar)
    for base, env in ((EE_KIND, ctrl.env_eta), (EV_KIND, ctrl.env_V)):
        if isinstance(env, FixedTimeEnvelope):
            out[base:base + 5] = (0.0, env.psi0, env.psi_inf, env.lam, env.a)
        else:
            out[base:base + 5] = (1.0, env.psi0, env.psi_inf, env.rate_l, 1.0)
    return out


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)
