"""The continuous-time closed loop's right-hand side, compiled: the 21 states of :mod:`.closed_loop` in numba.

:func:`usv_verify.sim.closed_loop.closed_loop_rhs` (numpy, batched) is the single definition of the loop;
this module evaluates the same right-hand side for one state in machine code, from the scalar pieces
of the compiled discrete-time engine (:mod:`usv_verify.sim.compiled`: the barrier levels, eq. 31, the
regressor, eq. 2), so that an integrator compiled with it (:mod:`usv_verify.sim.compiled_holds`) never
calls back into Python. What it adds to those pieces: the filter and adaptive derivatives as ODE
states (eq. 21, 22, 37, no hold), the controller's output masked outside the barrier (``tau = 0``),
the reading ``saturated-antiwindup`` (:class:`~usv_verify.model.handover_readings.SaturatedDesign`),
the problem's actuator clip, the reference and the disturbance evaluated at the RHS time, and the
event functions (the barrier margin, the signed margin to P_a).

:func:`loop_params` packs a problem and its controller's clock into :class:`LoopParams` (a namedtuple
of arrays, one row per hold); :func:`unsupported_reason` says when it cannot (an object the kernel does
not know by its exact type): the caller then integrates with ``solve_ivp``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.model.controller import FtppcDesign, FtppcGains
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.filter import FilterParams
from usv_verify.model.handover_readings import (
    CappedEnvelopeDesign,
    NearestShrunkenTarget,
    SaturatedDesign,
)
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import DangerousReading, SwitchParams

from . import compiled_jit as _j
from . import compiled_scalar as _s

__all__ = ["LoopParams", "loop_params", "unsupported_reason", "base_design", "rhs_row", "barrier_row",
           "output_row", "N_STATE"]

N_STATE = 21


class LoopParams(NamedTuple):
    """What the compiled right-hand side reads. Shared: the controller scalars ``g`` (as
    :func:`usv_verify.sim.compiled._controller_scalars`), its model (``Cm``, ``CM``, ``CD``), the plant
    (``Pm``, ``PD``, ``PMinv``), the actuator clip (``lim``, ``has_lim``), the saturated reading
    (``sat``, ``sat_lim``), the disturbance (``dist`` (4, 3): constant, amplitude, omega, phase), the
    set (``S``, ``T``, ``norms``, ``groups``), the switch (``b1``, ``b2``, ``printed_band``), the
    steady widths and ``barrier_tol``. Per hold (one row each): the reference ``ref`` (B, 5, 3) (c0, c1,
    A, w, phase), the clock origin ``t0`` (B,) and the envelope starts ``p0e``, ``p0v`` (B, 3)."""

    g: np.ndarray
    Cm: np.ndarray
    CM: np.ndarray
    CD: np.ndarray
    Pm: np.ndarray
    PD: np.ndarray
    PMinv: np.ndarray
    lim: np.ndarray
    has_lim: bool
    sat: bool
    sat_lim: np.ndarray
    has_dist: bool
    dist: np.ndarray
    same_env: bool
    S: np.ndarray
    T: np.ndarray
    norms: np.ndarray
    groups: np.ndarray
    b1: float
    b2: float
    printed_band: bool
    psi_inf_e: float
    psi_inf_v: float
    barrier_tol: float
    ref: np.ndarray
    t0: np.ndarray
    p0e: np.ndarray
    p0v: np.ndarray


def base_design(design):
    """``(FtppcDesign or None, saturation limits or None)`` under the readings' wrappers."""
    sat = None
    d = design
    while type(d) in (CappedEnvelopeDesign, SaturatedDesign):
        if type(d) is SaturatedDesign:
            if sat is not None:
                return None, None
            sat = np.asarray(d.limits, dtype=float)
        d = d.design
    return (d if type(d) is FtppcDesign else None), sat


def unsupported_reason(problem) -> str | None:
    """Why the compiled loop cannot integrate ``problem``'s continuous loop (None: it can)."""
    if not _j.available():
        return "numba is not installed"
    ctrl, _ = base_design(problem.controller)
    if ctrl is None:
        return f"controller {type(problem.controller).__name__} is not an FtppcDesign (or a reading's wrapper of one)"
    known = [("gains", ctrl.gains, FtppcGains), ("filter", ctrl.filt, FilterParams),
             ("controller model", ctrl.model, VesselParams), ("plant", problem.plant, VesselParams),
             ("disturbance", problem.disturbance, Disturbance), ("constraint set", problem.polytope, Polytope),
             ("switch", problem.switch, SwitchParams)]
    for what, obj, typ in known:
        if type(obj) is not typ:
            return f"{what} {type(obj).__name__} is not one the kernel knows"
    for env in (ctrl.env_eta, ctrl.env_V):
        if type(env) not in (FixedTimeEnvelope, ExponentialEnvelope):
            return f"envelope {type(env).__name__} is not one the kernel knows"
    if type(problem.reference) not in (Reference, NearestShrunkenTarget):
        return f"reference {type(problem.reference).__name__} is not one the kernel knows"
    return None


def _reference_rows(ref, B: int) -> np.ndarray:
    """(B, 5, 3): c0, c1, A, w, phase per row (a constant target: c0 = the point, the rest 0)."""
    if type(ref) is NearestShrunkenTarget:
        out = np.zeros((B, 5, 3))
        out[:, 0] = np.broadcast_to(ref.points, (B, 3))
        return out
    return np.ascontiguousarray(np.stack([np.broadcast_to(getattr(ref, k), (B, 3)) for k in
                                          ("c0", "c1", "A", "w", "phase")], axis=1), dtype=float)


def loop_params(problem, clock, barrier_tol: float = 1e-4) -> LoopParams:
    """The :class:`LoopParams` of ``problem`` (its controller possibly a reading's wrapper) with the envelope
    clock of ``clock`` (a :class:`~usv_verify.model.controller.ControllerState` of B rows: ``t0``,
    ``psi0_eta``, ``psi0_V``); the reference has 1 or B rows."""
    ctrl, sat = base_design(problem.controller)
    B = int(np.shape(clock.t0)[0])
    g = _s._controller_scalars(ctrl)
    p0e = np.empty((B, 3))
    p0v = np.empty((B, 3))
    pe, pv = np.asarray(clock.psi0_eta, dtype=float), np.asarray(clock.psi0_V, dtype=float)
    for i in range(B):
        _s._row_setup(i, g, np.ascontiguousarray(pe), np.ascontiguousarray(pv), p0e[i], p0v[i])
    same_env = bool(g[_s.EE_KIND] == g[_s.EV_KIND] and g[_s.EE_INF] == g[_s.EV_INF]
                    and g[_s.EE_RATE] == g[_s.EV_RATE] and g[_s.EE_A] == g[_s.EV_A])
    model, plant, poly, dist = ctrl.model, problem.plant, problem.polytope, problem.disturbance
    lim = problem.actuator_limits
    f = _s._f64
    return LoopParams(
        g=g, Cm=np.array([model.m11, model.m22, model.m23]), CM=f(model.M), CD=f(model.D),
        Pm=np.array([plant.m11, plant.m22, plant.m23]), PD=f(plant.D), PMinv=f(plant.Minv),
        lim=np.zeros(3) if lim is None else f(np.broadcast_to(lim, (3,))), has_lim=lim is not None,
        sat=sat is not None, sat_lim=np.zeros(3) if sat is None else f(sat),
        has_dist=not dist.is_zero,
        dist=f(np.stack([np.broadcast_to(np.asarray(getattr(dist, k), dtype=float), (3,))
                         for k in ("constant", "amplitude", "omega", "phase")])),
        same_env=same_env, S=f(poly.S), T=f(poly.T), norms=f(poly.row_norms),
        groups=np.ascontiguousarray(constraint_groups(poly).rows, dtype=np.int64),
        b1=float(problem.switch.b1), b2=float(problem.switch.b2),
        printed_band=problem.switch.dangerous_reading is DangerousReading.PRINTED,
        psi_inf_e=float(ctrl.env_eta.psi_inf), psi_inf_v=float(ctrl.env_V.psi_inf), barrier_tol=float(barrier_tol),
        ref=_reference_rows(problem.reference, B), t0=f(np.broadcast_to(clock.t0, (B,))), p0e=p0e, p0v=p0v)


# -- the kernel (compiled on first call; cached on disk with the engine's, see compiled._enable_disk_cache) --
_njit = _j.njit


@_njit
def reference_row(H, i, t, ed, edd):
    """``eta_d(t)``, ``eta_d_dot(t)`` of row ``i`` (:meth:`Reference.evaluate`) into ``ed``, ``edd``."""
    r = H.ref[i]
    for p in range(3):
        arg = r[3, p] * t + r[4, p]
        ed[p] = r[0, p] + r[1, p] * t + r[2, p] * math.sin(arg)
        edd[p] = r[1, p] + r[2, p] * r[3, p] * math.cos(arg)


@_njit
def output_row(H, i, t, y, W, ed, edd):
    """The controller's output at ``(t, y)`` for row ``i`` (:meth:`FtppcDesign.output`, then the saturated
    reading's anti-windup): ``W.tau`` (0 where invalid), ``W.acd``, ``W.kd``, ``W.w``, the levels in
    ``W.ze``/``W.zv``; returns ``(valid, any DOF saturated)``."""
    g = H.g
    reference_row(H, i, t, ed, edd)
    tloc = max(t - H.t0[i], 0.0)
    eta, V, ac = y[0:3], y[3:6], y[6:9]
    p0e, p0v = H.p0e[i], H.p0v[i]
    ok, pe, pe_dot = _s._position_level(g, tloc, p0e, eta, ed, W.ee, W.pse, W.ze, W.ve, W.ce)
    ok = _s._velocity_level(g, tloc, p0e, p0v, pe, pe_dot, H.same_env, V, ac, W) and ok
    _s._alpha(eta, edd, W.ze, W.ve, W.ce, W.tmp)
    for p in range(3):
        om = ac[p] - W.tmp[p]
        kp = y[9 + p]
        W.acd[p] = -(1.0 / g[_s.F_TAU] + 0.5) * om - kp * math.tanh(kp * om / g[_s.F_M])
        W.kd[p] = g[_s.F_B] * abs(om) - g[_s.F_BBAR] * kp
    _s._regressor(V, H.Cm, H.CD, W.w)
    w = W.w
    for p in range(3):
        mw = y[12 + 3 * p] * w[0] + y[13 + 3 * p] * w[1] + y[14 + 3 * p] * w[2]
        T4 = _s._ev2_over_2vz(W.zv[p], W.psv[p], W.vv[p], g[_s.G_FORM], g[_s.G_SIGMA])
        W.tmp[p] = W.cv[p] - T4 + mw + W.acd[p]
    finite = True
    CM, tmp = H.CM, W.tmp
    for p in range(3):
        W.tau[p] = tmp[0] * CM[p, 0] + tmp[1] * CM[p, 1] + tmp[2] * CM[p, 2]
        finite = finite and math.isfinite(W.tau[p])
    valid = ok and finite
    if not valid:
        for p in range(3):
            W.tau[p] = 0.0
    any_sat = saturate_tau(W, H.sat_lim) if H.sat else False
    return valid, any_sat


@_njit
def saturate_tau(W, sat_lim):
    """:class:`SaturatedDesign`: clip ``W.tau``, stop the filter's windup; returns whether any DOF saturated
    (then ``Mhat'`` is frozen)."""
    any_sat = False
    for p in range(3):
        lim = sat_lim[p]
        if abs(W.tau[p]) > lim:
            any_sat = True
            sgn = 1.0 if W.tau[p] > 0.0 else -1.0
            if W.acd[p] * sgn > 0.0:
                W.acd[p] = 0.0
            W.kd[p] = min(W.kd[p], 0.0)
            W.tau[p] = min(max(W.tau[p], -lim), lim)
    return any_sat


@_njit
def rhs_row(H, i, t, y, W, ed, edd, d, dy):
    """``dy = f(t, y)`` of row ``i`` (:func:`usv_verify.sim.closed_loop.closed_loop_rhs`); returns ``valid``."""
    valid, any_sat = output_row(H, i, t, y, W, ed, edd)
    g = H.g
    u = W.u
    for p in range(3):
        u[p] = min(max(W.tau[p], -H.lim[p]), H.lim[p]) if H.has_lim else W.tau[p]
        if H.has_dist:
            d[p] = H.dist[0, p] + H.dist[1, p] * math.sin(H.dist[2, p] * t + H.dist[3, p])
        else:
            d[p] = 0.0
    _s._derivs(y[0:3], y[3:6], u, d, H.Pm, H.PD, H.PMinv, W.k1e, W.k1v)
    for p in range(3):
        dy[p] = W.k1e[p]
        dy[3 + p] = W.k1v[p]
        dy[6 + p] = W.acd[p]
        dy[9 + p] = W.kd[p]
        vz = W.vv[p] * W.zv[p]
        for q in range(3):
            dy[12 + 3 * p + q] = 0.0 if any_sat else -g[_s.G_RHO] * y[12 + 3 * p + q] - g[_s.G_DELTA] * vz * W.w[q]
    return valid


@_njit
def barrier_row(H, i, t, y, W, ed, edd):
    """The terminal event: ``min(k_eta (1 - tol) - max |z_eta|, k_V (1 - tol) - max |z_V|)``, -1 where the
    output is invalid or the margin not finite."""
    valid, _ = output_row(H, i, t, y, W, ed, edd)
    if not valid:
        return -1.0
    g, tol = H.g, H.barrier_tol
    me = max(abs(W.ze[0]), abs(W.ze[1]), abs(W.ze[2]))
    mv = max(abs(W.zv[0]), abs(W.zv[1]), abs(W.zv[2]))
    m = min(g[_s.G_KETA] * (1.0 - tol) - me, g[_s.G_KV] * (1.0 - tol) - mv)
    return m if math.isfinite(m) else -1.0
