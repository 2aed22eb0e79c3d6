"""The compiled engine: the simulator's closed loop (eq. 2, 21-37, 46-48) as one numba kernel.

:func:`usv_verify.sim.simulator.simulate` is the reference implementation: vectorized numpy over the
batch, one array operation per term. Its cost is dominated by the fixed overhead of those
operations (about 0.3 ms per step whatever the batch), which is what a campaign of a few dozen
trajectories pays. This module runs the *same* loop row by row in machine code: per row and step it does exactly
what the numpy loop does, in the same order of operations, so the two agree to rounding
(``tests/test_compiled.py`` checks every summary, series, status and message on every shipped
scenario, mode, clock, blend law, term form, envelope, disturbance and saturation).

What stays in numpy, single-sourced: the exogenous signals (reference, joystick, disturbance) are
evaluated by their own classes for a block of steps and handed to the kernel as arrays, and the
failure messages of stopped rows are recomputed by :meth:`FtppcDesign.output`.

The engine is chosen by :func:`choose_engine`: ``numpy`` whenever the compiled loop cannot
reproduce the run -- numba missing, or an object the kernel does not know by its exact type (a
controller other than :class:`FtppcDesign`, or a subclassed or wrapped design, envelope, set,
switch, plant, disturbance, reference or joystick: that is how a planted fault is passed in, as a
value), or :attr:`SimOptions.faults` set. Nothing is fingerprinted: a test that monkeypatches a
module function asks for ``engine="numpy"`` itself. ``USV_VERIFY_ENGINE=numpy`` forces the
reference engine everywhere.
"""

from __future__ import annotations

import math
import os

import numpy as np

from usv_verify.errors import InvalidParameter
from usv_verify.model import constraints as _constraints
from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.model.controller import ControllerState, FtppcDesign, FtppcGains, TermForm
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import Joystick, JoystickKind, joystick_force
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw, DangerousReading, SwitchParams

from .types import ENGINES, ClockMode, Mode, Series, SimResult, Status, Summary, failure_reason

__all__ = ["ENGINES", "available", "requested_engine", "choose_engine", "unsupported_reason", "run_compiled"]

try:  # numba is a dependency; the reference engine still runs without it
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only where numba cannot be installed
    _numba = None


def available() -> bool:
    """Whether numba imported (the compiled engine can run at all)."""
    return _numba is not None


# -- what the kernel knows: exact types; anything else (a wrapped or subclassed object) goes to numpy --
def unsupported_reason(problem, options) -> str | None:
    """Why the compiled engine cannot run this simulation (None: it can).

    The kernel re-implements the methods of the objects it is given, so it runs only objects it knows
    by their *exact* type: :class:`FtppcDesign` with its gains, filter, model and one of the two
    envelopes, a plain :class:`Polytope`, :class:`SwitchParams`, :class:`VesselParams`,
    :class:`Disturbance`, :class:`Reference` and :class:`Joystick`. A planted fault is a value -- a
    subclass overriding a method, or a wrapper -- and so runs on the numpy engine, which calls the
    objects' own methods; so does a run with :attr:`SimOptions.faults` set (replaced module-level steps).
    """
    if _numba is None:
        return "numba is not installed"
    if getattr(options, "faults", None):
        return "SimOptions.faults replaces steps of the loop (only the numpy engine runs them)"
    ctrl = problem.controller
    if type(ctrl) is not FtppcDesign:
        return f"controller {type(ctrl).__name__} is not FtppcDesign"
    known = [("gains", ctrl.gains, (FtppcGains,)), ("filter", ctrl.filt, (FilterParams,)),
             ("controller model", ctrl.model, (VesselParams,)),
             ("position envelope", ctrl.env_eta, (FixedTimeEnvelope, ExponentialEnvelope)),
             ("velocity envelope", ctrl.env_V, (FixedTimeEnvelope, ExponentialEnvelope)),
             ("constraint set", problem.polytope, (Polytope,)),
             ("switch", problem.switch, (SwitchParams,)), ("plant", problem.plant, (VesselParams,)),
             ("disturbance", problem.disturbance, (Disturbance,)), ("reference", problem.reference, (Reference,)),
             ("joystick", problem.joystick, (Joystick,))]
    for what, obj, types in known:
        if type(obj) not in types:
            return f"{what} {type(obj).__name__} is not one the kernel knows ({', '.join(t.__name__ for t in types)})"
    if type(problem.joystick.kind) is not JoystickKind:
        return f"joystick kind {problem.joystick.kind!r} is not one the kernel knows"
    return None


def requested_engine(default: str = "auto") -> str:
    """The engine asked for: ``USV_VERIFY_ENGINE`` when set, else ``default``."""
    wanted = os.environ.get("USV_VERIFY_ENGINE", "") or default
    if wanted not in ENGINES:
        raise InvalidParameter("USV_VERIFY_ENGINE", wanted, f"must be one of {list(ENGINES)}")
    return wanted


def choose_engine(problem, options) -> tuple[str, str]:
    """``(engine, why)`` for this run: ``options.engine``, overridden by ``USV_VERIFY_ENGINE``."""
    wanted = requested_engine(options.engine)
    if wanted == "numpy":
        return "numpy", "asked for"
    reason = unsupported_reason(problem, options)
    if reason is None:
        return "compiled", "supported"
    if wanted == "compiled":
        raise InvalidParameter("engine", "compiled", f"cannot run this simulation: {reason}")
    return "numpy", reason


# -- the kernel -------------------------------------------------------------------------------------
# Functions at module level so that numba's on-disk cache (``cache=True``) can keep them between
# processes; they compile on first call, not at import.
if _numba is not None:
    _njit = _numba.njit(cache=True, nogil=True, error_model="numpy")
    #: the phases of the loop body: inlined into the kernel at numba's IR level, so that splitting the
    #: loop into short functions costs nothing at run time (a call per row and step otherwise)
    _phase = _numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
else:  # pragma: no cover
    def _njit(f):
        return f
    _phase = _njit

#: status codes the kernel stops a row with (mapped onto :class:`usv_verify.sim.simulator.Status`)
OK, DIVERGED, BREACHED, PRECONDITION, PLANT_DIVERGED = 0, 1, 2, 3, 4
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


#: series recorded per row and sample (3-vectors), in the order of :class:`usv_verify.sim.simulator.Series`
(R_ETA, R_V, R_ED, R_TAU, R_UH, R_US, R_PE, R_PV, R_EE, R_EV, R_ZE, R_ZV, N_REC3) = range(13)


@_njit
def _record(Rf, Rs, Rb, r, i, live, eng, eta_i, V_i, ed, tau, uh, us, k, ev, ze, zv,
            g, p0e, p0v, t, t0_i, S, T, norms, all_human):
    """Row ``i``'s sample ``r`` of the series, masked as the numpy engine masks them.

    Stopped rows read NaN but for the envelopes and ``e_V`` (the controller's view of its frozen
    state); envelopes and ``e_V`` are NaN in a batch without any controller (all human).
    """
    nan = np.nan
    tloc = max(t - t0_i, 0.0)
    for p in range(3):
        Rf[r, i, R_ED, p] = ed[p]
        Rf[r, i, R_UH, p] = uh[p]
        if all_human:
            Rf[r, i, R_PE, p] = nan
            Rf[r, i, R_PV, p] = nan
            Rf[r, i, R_EV, p] = nan
        else:
            Rf[r, i, R_PE, p] = _envelope(g[EE_KIND], p0e[p], g[EE_INF], g[EE_RATE], g[EE_A], tloc)[0]
            Rf[r, i, R_PV, p] = _envelope(g[EV_KIND], p0v[p], g[EV_INF], g[EV_RATE], g[EV_A], tloc)[0]
            Rf[r, i, R_EV, p] = ev[p]
        if live:
            e = _tracking_error(eta_i, ed, p)
            Rf[r, i, R_ETA, p] = eta_i[p]
            Rf[r, i, R_V, p] = V_i[p]
            Rf[r, i, R_TAU, p] = tau[p]
            Rf[r, i, R_US, p] = us[p]
            Rf[r, i, R_EE, p] = e
        else:
            for q in (R_ETA, R_V, R_TAU, R_US, R_EE):
                Rf[r, i, q, p] = nan
        Rf[r, i, R_ZE, p] = ze[p] if eng else nan
        Rf[r, i, R_ZV, p] = zv[p] if eng else nan
    if live:
        Rs[r, i, 0] = k
        Rs[r, i, 1] = _signed_margin(eta_i, S, T, norms)
    else:
        Rs[r, i, 0] = nan
        Rs[r, i, 1] = nan
    Rb[r, i] = eng


@_njit
def _engage_row(i, md, t, restart_i, g, eta, V, ed, edd, alpha_c, t0, psi0e, psi0v, p0e, p0v, sc):
    """Engagement of row ``i`` (:meth:`FtppcDesign.engage`): the filter's initial value and the
    envelope clock. ``sc`` is the row's scratch (:func:`_scratch`)."""
    ee, pse, ze, ve, ce_, tmp = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]
    if md == AUTO:  # FilterInit.ALPHA on the global clock
        t0[i] = 0.0
        _position_level(g, max(t, 0.0), p0e, eta[i], ed, ee, pse, ze, ve, ce_)
        _alpha(eta[i], edd, ze, ve, ce_, tmp)
        for p in range(3):
            alpha_c[i, p] = _nan_to_num(tmp[p])
        return
    # FilterInit.VELOCITY, restarted clock per row
    if restart_i:
        t0[i] = t
        for p in range(3):
            e = _tracking_error(eta[i], ed, p)
            need = _PI * abs(e) / (2.0 * math.atan(0.5 * g[G_KETA]))
            width_p = max(g[EE_PSI0] + g[EE_INF], need)
            psi0e[i, p] = width_p - g[EE_INF]
            psi0v[i, p] = g[EV_PSI0]
            p0e[p] = _envelope_start(g[EE_KIND], psi0e[i, p], g[EE_A])
            p0v[p] = _envelope_start(g[EV_KIND], psi0v[i, p], g[EV_A])
    else:
        t0[i] = 0.0
    for p in range(3):
        alpha_c[i, p] = V[i, p]


@_njit
def _velocity_level(g, tloc, p0e, p0v, pe, pe_dot, same_env, V_i, alpha_i, sc):
    """Step 2 of :meth:`FtppcDesign._levels` for one row: the velocity envelopes, ``z_V``, ``v``
    and the shared terms into the scratch; returns whether every ``|z_V| < k_V``."""
    psv, zv, vv, cv_ = sc[6], sc[7], sc[8], sc[9]
    ok = True
    # the velocity envelopes share the position's power when their starts agree
    if same_env and p0v[0] == p0e[2]:
        pv, pv_dot = pe, pe_dot
    else:
        pv, pv_dot = _envelope(g[EV_KIND], p0v[0], g[EV_INF], g[EV_RATE], g[EV_A], tloc)
    for p in range(3):
        if p > 0 and p0v[p] != p0v[p - 1]:
            pv, pv_dot = _envelope(g[EV_KIND], p0v[p], g[EV_INF], g[EV_RATE], g[EV_A], tloc)
        psv[p] = pv
        z, inside, v, common = _level(V_i[p] - alpha_i[p], pv, pv_dot, g[G_KV], g[G_LV], g[G_FORM], g[G_SIGMA])
        ok = ok and inside and abs(z) < g[G_KV]
        zv[p], vv[p], cv_[p] = z, v, common
    return ok


@_njit
def _control_law_row(i, t, g, Cm, CM, CD, eta, V, ed, edd, alpha_c, kappa, Mhat, t0, p0e, p0v, same_env,
                     sc, tau):
    """The control law of row ``i`` (eq. 31, 36, 21-22, 37) into ``tau``; the filter and adaptive
    rates into the scratch. Returns whether the row is inside both barriers and ``tau`` is finite."""
    ee, pse, ze, ve, ce_, tmp = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5]
    psv, zv, vv, cv_, acd, kd, w = sc[6], sc[7], sc[8], sc[9], sc[10], sc[11], sc[12]
    tloc = max(t - t0[i], 0.0)
    ok, pe, pe_dot = _position_level(g, tloc, p0e, eta[i], ed, ee, pse, ze, ve, ce_)
    ok = _velocity_level(g, tloc, p0e, p0v, pe, pe_dot, same_env, V[i], alpha_c[i], sc) and ok
    _alpha(eta[i], edd, ze, ve, ce_, tmp)
    for p in range(3):
        om = alpha_c[i, p] - tmp[p]
        kp = kappa[i, p]
        acd[p] = -(1.0 / g[F_TAU] + 0.5) * om - kp * math.tanh(kp * om / g[F_M])
        kd[p] = g[F_B] * abs(om) - g[F_BBAR] * kp
    a_ = Cm[1] * V[i, 1] + Cm[2] * V[i, 2]
    b_ = Cm[0] * V[i, 0]
    w[0] = -a_ * V[i, 2] + (V[i, 0] * CD[0, 0] + V[i, 1] * CD[0, 1] + V[i, 2] * CD[0, 2])
    w[1] = b_ * V[i, 2] + (V[i, 0] * CD[1, 0] + V[i, 1] * CD[1, 1] + V[i, 2] * CD[1, 2])
    w[2] = (a_ * V[i, 0] - b_ * V[i, 1]) + (V[i, 0] * CD[2, 0] + V[i, 1] * CD[2, 1] + V[i, 2] * CD[2, 2])
    for p in range(3):
        mw = Mhat[i, p, 0] * w[0] + Mhat[i, p, 1] * w[1] + Mhat[i, p, 2] * w[2]
        T4 = _ev2_over_2vz(zv[p], psv[p], vv[p], g[G_FORM], g[G_SIGMA])
        tmp[p] = cv_[p] - T4 + mw + acd[p]
    finite = True
    for p in range(3):
        tau[p] = tmp[0] * CM[p, 0] + tmp[1] * CM[p, 1] + tmp[2] * CM[p, 2]
        finite = finite and math.isfinite(tau[p])
    return ok, finite


@_njit
def _advance_row(i, h, g, alpha_c, kappa, Mhat, sc):
    """Explicit Euler over one period of the filter and adaptive states (:meth:`FtppcDesign.advance`)."""
    zv, vv, acd, kd, w = sc[7], sc[8], sc[10], sc[11], sc[12]
    for p in range(3):
        vz = vv[p] * zv[p]
        for q in range(3):
            Mhat[i, p, q] = Mhat[i, p, q] + h * (-g[G_RHO] * Mhat[i, p, q] - g[G_DELTA] * vz * w[q])
        alpha_c[i, p] = alpha_c[i, p] + h * acd[p]
        kappa[i, p] = kappa[i, p] + h * kd[p]


@_phase
def _scratch():
    """Per-row work arrays of the control law: e_eta, psi_eta, z_eta, v_eta, common_eta, tmp,
    psi_V, z_V, v_V, common_V, alpha_c rate, kappa rate, the regressor w (13 separate 3-vectors:
    separate allocations let the compiler see that they do not alias)."""
    return (np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3),
            np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3))


@_njit
def _run_block(n0, n1, n_steps, dt, ce, h, settle_after, mode, restart, printed,
               ed_blk, edd_blk, uh_blk, d_blk, per_row_ref, per_row_joy, pol, jgain, has_policy,
               g, Cm, CM, CD, Pm, PD, PMinv, lim, has_lim,
               S, T, norms, groups, b1, b2, printed_band,
               eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, alive, status, t_stop,
               engaged, kg, kagg, u_s,
               min_margin, t_min, first_exit, max_err, funnel_viol, handovers, peak_tau, peak_u,
               autonomy_time, max_ze, max_zv, last_switch, max_speed, min_dwell,
               rec, rec_every, all_human, Rf, Rs, Rb, n_last):
    """Steps ``n0 <= n < n1`` of :func:`usv_verify.sim.simulator.simulate` for every row, in place.

    The exogenous signals of step ``n`` are ``*_blk[n - n0]``. Row by row (:func:`_run_row`), step
    by step, this is the numpy loop's body: the switch (eq. 47-48), engagement
    (:func:`_engage_row`), the control law with its barrier checks (:func:`_control_law_row`,
    :func:`_advance_row`, :func:`_stop_row`), the blend (eq. 46) and saturation, the summaries, and
    one RK4 step of the plant with the input held. With ``rec``, every ``rec_every``-th step is
    written to the series arrays (:func:`_record`), stopped rows included, and ``n_last`` gets the
    step at which the numpy loop would have stopped for the row.

    The per-step work of the shared rows (switch, blend, summaries, RK4) stays in :func:`_run_row`'s
    loop: every call with array arguments inside it costs reference counts per row and step (the
    split into phase functions measured 2.1x slower on ``benchmarks/bench_sweep.py``); the phases
    that run only while the autonomy is engaged, or once per row, are functions.
    """
    sc = _scratch()
    for i in range(eta.shape[0]):
        if alive[i] or rec:
            _run_row(i, sc, n0, n1, n_steps, dt, ce, h, settle_after, mode, restart, printed,
                 ed_blk, edd_blk, uh_blk, d_blk, per_row_ref, per_row_joy, pol, jgain, has_policy,
                 g, Cm, CM, CD, Pm, PD, PMinv, lim, has_lim,
                 S, T, norms, groups, b1, b2, printed_band,
                 eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, alive, status, t_stop,
                 engaged, kg, kagg, u_s,
                 min_margin, t_min, first_exit, max_err, funnel_viol, handovers, peak_tau, peak_u,
                 autonomy_time, max_ze, max_zv, last_switch, max_speed, min_dwell,
                 rec, rec_every, all_human, Rf, Rs, Rb, n_last)


@_njit
def _run_row(i, sc, n0, n1, n_steps, dt, ce, h, settle_after, mode, restart, printed,
               ed_blk, edd_blk, uh_blk, d_blk, per_row_ref, per_row_joy, pol, jgain, has_policy,
               g, Cm, CM, CD, Pm, PD, PMinv, lim, has_lim,
               S, T, norms, groups, b1, b2, printed_band,
               eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, alive, status, t_stop,
               engaged, kg, kagg, u_s,
               min_margin, t_min, first_exit, max_err, funnel_viol, handovers, peak_tau, peak_u,
               autonomy_time, max_ze, max_zv, last_switch, max_speed, min_dwell,
               rec, rec_every, all_human, Rf, Rs, Rb, n_last):
    """Row ``i`` of :func:`_run_block`: the control samples and plant steps ``n0 <= n < n1``."""
    m = S.shape[0]
    n_groups, width = groups.shape
    rsafe = np.empty(m, dtype=np.bool_)
    rdang = np.empty(m, dtype=np.bool_)
    ze, zv = sc[2], sc[7]
    tau, u, ev, uhp = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    k1e, k1v, k2e, k2v = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    k3e, k3v, k4e, k4v = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    se, sv = np.empty(3), np.empty(3)
    p0e, p0v = np.empty(3), np.empty(3)  # envelope starts of the current row (see _envelope)
    nan3 = np.full(3, np.nan)
    same_env = _row_setup(i, g, psi0e, psi0v, p0e, p0v)
    ri = i if per_row_ref else 0
    hi = i if per_row_joy else 0
    md = mode[i]
    for n in range(n0, n1):
        j = n - n0
        t = n * dt
        if n % ce == 0 and not alive[i]:  # stopped: only its series go on
            if rec and n % rec_every == 0:
                uh = _policy_uh(pol, hi, t, eta, i, kagg[i], last_switch[i], S, T, norms, jgain, uhp) \
                    if has_policy else uh_blk[j, hi]
                _record_stopped(Rf, Rs, Rb, n // rec_every, i, eta, V, alpha_c, ed_blk[j, ri], uh,
                                g, p0e, p0v, t, t0, S, T, norms, all_human, ev, nan3)
            continue
        if not alive[i]:
            continue
        if n % ce == 0:
            ed = ed_blk[j, ri]
            edd = edd_blk[j, ri]
            uh = _policy_uh(pol, hi, t, eta, i, kagg[i], last_switch[i], S, T, norms, jgain, uhp) \
                if has_policy else uh_blk[j, hi]
            just = False
            eng = False
            if md == SHARED:  # eq. 20 per constraint row, eq. 47-48 per group
                c, s = math.cos(eta[i, 2]), math.sin(eta[i, 2])
                w0 = c * V[i, 0] - s * V[i, 1]
                w1 = s * V[i, 0] + c * V[i, 1]
                w2 = V[i, 2]
                for r in range(m):
                    x = eta[i, 0] * S[r, 0] + eta[i, 1] * S[r, 1] + eta[i, 2] * S[r, 2] + T[r]
                    xd = w0 * S[r, 0] + w1 * S[r, 1] + w2 * S[r, 2]
                    g2 = 1.0 / (x + b2) - 1.0 / b2 if x > -b2 else _INF
                    g1 = 1.0 / (x + b1) - 1.0 / b1 if x > -b1 else _INF
                    rsafe[r] = (x < -b2) or (xd <= g2)
                    band = (x >= -b1) and ((not printed_band) or x < 0.0)
                    rdang[r] = band and (xd >= g1)
                kmin = _INF
                for q in range(n_groups):
                    dang = False
                    safe = True
                    for p in range(width):
                        dang = dang or rdang[groups[q, p]]
                        safe = safe and rsafe[groups[q, p]]
                    kn = 0.0 if dang else (1.0 if safe else kg[i, q])
                    kg[i, q] = kn
                    kmin = min(kmin, kn)
                if kmin != kagg[i]:
                    handovers[i] += 1
                    min_dwell[i] = _fmin(min_dwell[i], t - last_switch[i])
                    last_switch[i] = t
                eng = kmin == 0.0
                just = eng and not engaged[i]
                kagg[i] = kmin
            elif md == AUTO:
                just = n == 0
                eng = True
                kagg[i] = 0.0
                for q in range(n_groups):
                    kg[i, q] = 0.0
            engaged[i] = eng
            if just:
                _engage_row(i, md, t, restart[i], g, eta, V, ed, edd, alpha_c, t0, psi0e, psi0v, p0e, p0v, sc)
            tau[0] = tau[1] = tau[2] = 0.0
            for p in range(3):
                ev[p] = V[i, p] - alpha_c[i, p]
            if eng:
                ok, finite = _control_law_row(i, t, g, Cm, CM, CD, eta, V, ed, edd, alpha_c, kappa, Mhat, t0,
                                              p0e, p0v, same_env, sc, tau)
                if not (ok and finite):
                    _stop_row(i, n, t, just, ok, sc, alive, engaged, status, t_stop, funnel_viol, n_last)
                    if not rec:
                        break
                    if n % rec_every == 0:
                        _record(Rf, Rs, Rb, n // rec_every, i, False, False, eta[i], V[i], ed,
                                nan3, uh, nan3, np.nan, ev, nan3, nan3,
                                g, p0e, p0v, t, t0[i], S, T, norms, all_human)
                    continue
                _advance_row(i, h, g, alpha_c, kappa, Mhat, sc)
                max_ze[i] = _fmax(max_ze[i], max(abs(ze[0]), abs(ze[1]), abs(ze[2])))
                max_zv[i] = _fmax(max_zv[i], max(abs(zv[0]), abs(zv[1]), abs(zv[2])))
            k = kagg[i]
            if md == AUTO:  # eq. 46
                for p in range(3):
                    u[p] = tau[p]
            elif md == HUMAN:
                for p in range(3):
                    u[p] = uh[p]
            elif printed[i]:  # eq. 46 as printed: tau times the number of autonomy groups
                wsum = 0.0
                for q in range(n_groups):
                    wsum += 1.0 - kg[i, q]
                for p in range(3):
                    u[p] = k * uh[p] + wsum * tau[p]
            else:
                for p in range(3):
                    u[p] = k * uh[p] + (1.0 - k) * tau[p]
            for p in range(3):
                if has_lim:
                    u[p] = min(max(u[p], -lim[p]), lim[p])
                u_s[i, p] = u[p]
                peak_tau[i, p] = _fmax(peak_tau[i, p], abs(tau[p]))
                peak_u[i, p] = _fmax(peak_u[i, p], abs(u[p]))
            if n < n_steps and k == 0.0:
                autonomy_time[i] += h
            if t >= settle_after - 1e-12:
                err = -_INF
                for p in range(3):
                    err = max(err, abs(_tracking_error(eta[i], ed, p)))
                max_err[i] = _fmax(max_err[i], err)
            if rec and n % rec_every == 0:
                _record(Rf, Rs, Rb, n // rec_every, i, True, eng, eta[i], V[i], ed, tau, uh, u, k, ev, ze, zv,
                        g, p0e, p0v, t, t0[i], S, T, norms, all_human)
        if n == n_steps:
            break
        fin = _rk4_row(i, j, eta, V, u_s, d_blk, dt, Pm, PD, PMinv, k1e, k1v, k2e, k2v, k3e, k3v, k4e, k4v, se, sv)
        if not fin:
            status[i] = PLANT_DIVERGED
            t_stop[i] = t + dt
            alive[i] = False
            n_last[i] = n + 1
            if not rec:
                break
            continue
        for p in range(3):
            eta[i, p] = se[p]
            V[i, p] = sv[p]
        _track_margin(i, t + dt, eta, V, S, T, norms, min_margin, t_min, first_exit, max_speed)


@_phase
def _rk4_row(i, j, eta, V, u_s, d_blk, dt, Pm, PD, PMinv, k1e, k1v, k2e, k2v, k3e, k3v, k4e, k4v, se, sv):
    """One RK4 step of eq. 2 for row ``i`` with ``u_s[i]`` held (:func:`usv_verify.sim.simulator.rk4_step`)
    into ``se``, ``sv`` (the ``k*`` are scratch); returns whether the new state is finite."""
    half = 0.5 * dt
    _derivs(eta[i], V[i], u_s[i], d_blk[j, 0], Pm, PD, PMinv, k1e, k1v)
    for p in range(3):
        se[p] = eta[i, p] + half * k1e[p]
        sv[p] = V[i, p] + half * k1v[p]
    _derivs(se, sv, u_s[i], d_blk[j, 1], Pm, PD, PMinv, k2e, k2v)
    for p in range(3):
        se[p] = eta[i, p] + half * k2e[p]
        sv[p] = V[i, p] + half * k2v[p]
    _derivs(se, sv, u_s[i], d_blk[j, 1], Pm, PD, PMinv, k3e, k3v)
    for p in range(3):
        se[p] = eta[i, p] + dt * k3e[p]
        sv[p] = V[i, p] + dt * k3v[p]
    _derivs(se, sv, u_s[i], d_blk[j, 2], Pm, PD, PMinv, k4e, k4v)
    c6 = dt / 6.0
    fin = True
    for p in range(3):
        se[p] = eta[i, p] + c6 * (k1e[p] + 2.0 * (k2e[p] + k3e[p]) + k4e[p])
        sv[p] = V[i, p] + c6 * (k1v[p] + 2.0 * (k2v[p] + k3v[p]) + k4v[p])
        fin = fin and math.isfinite(se[p]) and math.isfinite(sv[p])
    return fin


@_phase
def _track_margin(i, t_next, eta, V, S, T, norms, min_margin, t_min, first_exit, max_speed):
    """The smallest signed margin, its time, the first exit and the peak speed after a plant step."""
    mg = _signed_margin(eta[i], S, T, norms)
    max_speed[i] = _fmax(max_speed[i], math.sqrt(V[i, 0] * V[i, 0] + V[i, 1] * V[i, 1] + V[i, 2] * V[i, 2]))
    if mg < min_margin[i]:
        min_margin[i] = mg
        t_min[i] = t_next
        if mg < 0.0 and math.isnan(first_exit[i]):
            first_exit[i] = t_next


@_njit
def _record_stopped(Rf, Rs, Rb, r, i, eta, V, alpha_c, ed, uh, g, p0e, p0v, t, t0, S, T, norms, all_human,
                    ev, nan3):
    """Sample ``r`` of the series of row ``i`` after it stopped (NaN but for the controller's view)."""
    for p in range(3):
        ev[p] = V[i, p] - alpha_c[i, p]
    _record(Rf, Rs, Rb, r, i, False, False, eta[i], V[i], ed, nan3, uh, nan3, np.nan, ev, nan3, nan3,
            g, p0e, p0v, t, t0[i], S, T, norms, all_human)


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


@_njit
def _stop_row(i, n, t, just, ok, sc, alive, engaged, status, t_stop, funnel_viol, n_last):
    """Row ``i`` stops at a control sample whose output is invalid: the precondition failed at
    engagement (Remark 6), the barrier was breached, or tau is not finite inside the barrier."""
    ee, pse = sc[0], sc[1]
    status[i] = PRECONDITION if just else (DIVERGED if ok else BREACHED)
    t_stop[i] = t
    alive[i] = False
    engaged[i] = False
    outside = False
    for p in range(3):
        outside = outside or not (abs(ee[p]) < pse[p])
    if outside:
        funnel_viol[i] += 1
    n_last[i] = n


# -- the driver -------------------------------------------------------------------------------------
def _controller_scalars(ctrl: FtppcDesign) -> np.ndarray:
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


def _block_length(problem) -> int:
    """Steps per block of precomputed exogenous signals: about 8 MB per signal array."""
    rows = max(problem.reference.batch, problem.joystick.batch, 1)
    return int(min(4096, max(64, 350_000 // rows)))


def _exogenous(problem, n0: int, n1: int, dt: float):
    """Reference, joystick force and disturbance of steps ``n0 <= n < n1``, as arrays.

    Evaluated by their own classes (the single source of those signals) at ``t = n dt`` for the
    reference and the joystick, at ``t``, ``t + dt/2``, ``t + dt`` for the disturbance (as
    :func:`usv_verify.sim.simulator.rk4_step` does).
    """
    t = np.arange(n0, n1) * dt
    ed, edd = problem.reference.evaluate(t[:, None, None])
    js = problem.joystick
    uh = np.zeros((t.size, 1, 3)) if js.is_feedback else joystick_force(js.evaluate_at(t), problem.joystick_gain)
    d = np.zeros((t.size, 3, 3))
    if not problem.disturbance.is_zero:
        for c_i, c in enumerate((0.0, 0.5, 1.0)):
            d[:, c_i] = problem.disturbance.evaluate((t + c * dt)[:, None])
    shape = (t.size, problem.reference.batch, 3)
    return (np.ascontiguousarray(np.broadcast_to(ed, shape)), np.ascontiguousarray(np.broadcast_to(edd, shape)),
            np.ascontiguousarray(uh), d)


def run_compiled(problem, modes, options, row_clocks, row_blends):
    """The compiled counterpart of :func:`usv_verify.sim.simulator.simulate`.

    Arguments as there, already one per row; returns the same :class:`SimResult`, with
    ``engine="compiled"``.
    """
    ctrl: FtppcDesign = problem.controller
    B = problem.batch
    dt, h, every = options.dt, options.control_period, options.control_every
    n_steps = options.n_steps
    settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
    code = {Mode.AUTO: AUTO, Mode.HUMAN: HUMAN, Mode.SHARED: SHARED}
    mode = np.array([code[m] for m in modes], dtype=np.int64)
    restart = np.array([c is ClockMode.RESTART for c in row_clocks], dtype=np.bool_)
    printed = np.array([b is BlendLaw.PRINTED_EQ46 for b in row_blends], dtype=np.bool_)
    poly = problem.polytope
    groups = constraint_groups(poly)
    g = _controller_scalars(ctrl)
    model, plant = ctrl.model, problem.plant
    Cm = np.array([model.m11, model.m22, model.m23])
    Pm = np.array([plant.m11, plant.m22, plant.m23])
    lim = np.zeros(3) if problem.actuator_limits is None else np.asarray(problem.actuator_limits, dtype=float)

    eta, V = problem.eta0.copy(), problem.V0.copy()
    st = ctrl.initial_state(B)
    alpha_c, kappa, Mhat = st.alpha_c.copy(), st.kappa_hat.copy(), np.ascontiguousarray(st.Mhat)
    t0, psi0e, psi0v = st.t0.copy(), st.psi0_eta.copy(), st.psi0_V.copy()
    alive = np.ones(B, dtype=np.bool_)
    status = np.zeros(B, dtype=np.int64)
    t_stop = np.full(B, np.nan)
    engaged = np.zeros(B, dtype=np.bool_)
    kg = np.ones((B, groups.n_groups))
    kagg = np.ones(B)
    u_s = np.zeros((B, 3))
    margin0 = poly.signed_margin(eta)
    min_margin, t_min = margin0.copy(), np.zeros(B)
    first_exit = np.where(margin0 < 0, 0.0, np.nan)
    max_err = np.full(B, np.nan)
    funnel_viol = np.zeros(B, dtype=np.int64)
    handovers = np.zeros(B, dtype=np.int64)
    peak_tau, peak_u = np.zeros((B, 3)), np.zeros((B, 3))
    autonomy_time = np.zeros(B)
    max_ze, max_zv = np.zeros(B), np.zeros(B)
    last_switch = np.full(B, np.nan)
    max_speed = np.linalg.norm(V, axis=1)
    min_dwell = np.full(B, np.nan)

    S = np.ascontiguousarray(poly.S, dtype=float)
    T = np.ascontiguousarray(poly.T, dtype=float)
    norms = np.ascontiguousarray(poly.row_norms, dtype=float)
    rows = np.ascontiguousarray(groups.rows, dtype=np.int64)
    printed_band = problem.switch.dangerous_reading is DangerousReading.PRINTED
    per_ref, per_joy = problem.reference.batch > 1, problem.joystick.batch > 1
    has_policy = problem.joystick.is_feedback
    pol = np.ascontiguousarray(problem.joystick.policy, dtype=float)
    jgain = np.ascontiguousarray(problem.joystick_gain, dtype=float)
    rec = bool(options.keep_series)
    rec_every = every * options.record_every
    n_rec = n_steps // rec_every + 1 if rec else 0
    Rf = np.zeros((n_rec, B, N_REC3, 3))
    Rs = np.zeros((n_rec, B, 2))
    Rb = np.zeros((n_rec, B), dtype=np.bool_)
    n_last = np.full(B, n_steps, dtype=np.int64)
    all_human = bool(np.all(mode == HUMAN))
    nb = _block_length(problem)
    with np.errstate(all="ignore"):
        for n0 in range(0, n_steps + 1, nb):
            if not alive.any() and (not rec or n_last.max() < n0):
                break
            n1 = min(n0 + nb, n_steps + 1)
            ed, edd, uh, d = _exogenous(problem, n0, n1, dt)
            _run_block(n0, n1, n_steps, dt, every, h, settle_after, mode, restart, printed,
                       ed, edd, uh, d, per_ref, per_joy, pol, jgain, has_policy,
                       g, Cm, model.M, model.D, Pm, plant.D, plant.Minv, lim, problem.actuator_limits is not None,
                       S, T, norms, rows, float(problem.switch.b1), float(problem.switch.b2), printed_band,
                       eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, alive, status, t_stop,
                       engaged, kg, kagg, u_s,
                       min_margin, t_min, first_exit, max_err, funnel_viol, handovers, peak_tau, peak_u,
                       autonomy_time, max_ze, max_zv, last_switch, max_speed, min_dwell,
                       rec, rec_every, all_human, Rf, Rs, Rb, n_last)

    statuses, messages = [], []
    names = {OK: Status.OK, DIVERGED: Status.DIVERGED, BREACHED: Status.BARRIER_BREACHED,
             PRECONDITION: Status.PRECONDITION_FAILED, PLANT_DIVERGED: Status.DIVERGED}
    for i in range(B):
        s = names[int(status[i])]
        statuses.append(s)
        if status[i] == OK:
            messages.append("completed")
            continue
        t = float(t_stop[i])
        if status[i] == PLANT_DIVERGED:
            reason = "non-finite plant state"
        else:  # the reference engine's wording, from the controller's own output at the stop
            reason = _stop_reason(problem, i, t, eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, failure_reason)
        messages.append(f"{s.value} at t = {t:.4f} s: {reason}")

    summary = Summary(
        min_margin=min_margin, t_min_margin=t_min, max_abs_error_after_settling=max_err,
        funnel_violations=funnel_viol, handovers=handovers, peak_tau=peak_tau, peak_u_s=peak_u,
        autonomy_time=autonomy_time, first_exit_time=first_exit, max_abs_z_eta=max_ze, max_abs_z_V=max_zv,
        min_dwell=min_dwell, last_switch_time=last_switch, max_speed=max_speed, final_eta=eta, final_V=V,
    )
    series = None
    if rec:  # the numpy loop stops recording once every row has stopped
        n = int(n_last.max()) // rec_every + 1
        series = Series(
            t=np.arange(n) * rec_every * dt, eta=Rf[:n, :, R_ETA], V=Rf[:n, :, R_V], eta_d=Rf[:n, :, R_ED],
            tau=Rf[:n, :, R_TAU], u_h=Rf[:n, :, R_UH], u_s=Rf[:n, :, R_US], k=Rs[:n, :, 0],
            psi_eta=Rf[:n, :, R_PE], psi_V=Rf[:n, :, R_PV], e_eta=Rf[:n, :, R_EE], e_V=Rf[:n, :, R_EV],
            z_eta=Rf[:n, :, R_ZE], z_V=Rf[:n, :, R_ZV], margin=Rs[:n, :, 1], engaged=Rb[:n],
        )
    return SimResult(
        names=problem.names, modes=tuple(modes), clocks=tuple(row_clocks), blends=tuple(row_blends),
        options=options, status=tuple(statuses), t_stop=t_stop, messages=tuple(messages),
        settling_time=float(settle_after), summary=summary, series=series, engine="compiled",
    )


def _stop_reason(problem, i, t, eta, V, alpha_c, kappa, Mhat, t0, psi0e, psi0v, failure_reason) -> str:
    ctrl = problem.controller
    ri = i if problem.reference.batch > 1 else 0
    ed, edd = (a[ri:ri + 1] for a in problem.reference.evaluate(t))
    sl = slice(i, i + 1)
    state = ControllerState(alpha_c=alpha_c[sl], kappa_hat=kappa[sl], Mhat=Mhat[sl], t0=t0[sl],
                            psi0_eta=psi0e[sl], psi0_V=psi0v[sl])
    out = ctrl.output(t, eta[sl], V[sl], ed, edd, state)
    return failure_reason(out, ctrl.gains, 0)
