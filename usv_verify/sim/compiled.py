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
module function asks for ``engine="numpy"`` itself. Inside :func:`preferred_engine` (entered by the
run context from ``USV_VERIFY_ENGINE``, read once at the edge) one engine is forced everywhere.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
from typing import NamedTuple

import numpy as np

from usv_verify.errors import InvalidParameter
from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.model.controller import ControllerState, FtppcDesign, FtppcGains, TermForm
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import Joystick, JoystickKind, joystick_force
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw, DangerousReading, SwitchParams

from .types import (ENGINES, STOP_CODES, ClockMode, Mode, Series, StopCode, failure_reason, initial_accumulators,
                    make_result, stop_message)

__all__ = ["ENGINES", "available", "requested_engine", "preferred_engine", "current_preference", "check_engine", "choose_engine", "unsupported_reason", "run_compiled"]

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


#: the engine a run prefers over its options' (None: each simulation's own ``options.engine``); set only
#: inside :func:`preferred_engine`, which the run context enters around each check and each worker task
#: (a context variable, scoped like ``numpy.errstate``, so that no analysis can forget to pass it on)
_PREFERRED: contextvars.ContextVar[str | None] = contextvars.ContextVar("usv_verify_preferred_engine",
                                                                         default=None)


def check_engine(name: str, value) -> str:
    """``value`` if it names an engine (``auto``, ``numpy``, ``compiled``); raises :class:`InvalidParameter`
    naming ``name`` otherwise (the edge checks ``USV_VERIFY_ENGINE`` with this)."""
    if value not in ENGINES:
        raise InvalidParameter(name, value, f"must be one of {list(ENGINES)}")
    return value


@contextlib.contextmanager
def preferred_engine(engine: str | None):
    """Inside the block, every simulation runs on ``engine`` whatever its options ask; ``auto``: the
    options decide again; None: the enclosing block's preference stays. The edge (the CLI, the pytest
    configuration) reads ``USV_VERIFY_ENGINE`` once and passes it in a
    :class:`usv_verify.claims.context.RunContext`, which enters this block around each check."""
    if engine is None:
        yield
        return
    check_engine("engine", engine)
    token = _PREFERRED.set(None if engine == "auto" else engine)
    try:
        yield
    finally:
        _PREFERRED.reset(token)


def current_preference() -> str | None:
    """The engine the enclosing :func:`preferred_engine` forces (None: none), to hand to a worker process,
    which does not inherit the block."""
    return _PREFERRED.get()


def requested_engine(default: str = "auto") -> str:
    """The engine asked for: the :func:`preferred_engine` of the enclosing block when one is set, else
    ``default`` (the simulation's ``options.engine``)."""
    return check_engine("engine", _PREFERRED.get() or default)


def choose_engine(problem, options) -> tuple[str, str]:
    """``(engine, why)`` for this run: ``options.engine``, overridden inside :func:`preferred_engine`."""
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
# Functions at module level so that numba's on-disk cache can keep them between processes; they
# compile on first call, not at import.
#
# Without numba's reference counting (``_nrt=False``): the kernel allocates nothing (the work arrays
# are made by the driver, :func:`_work`) and only reads and writes arrays whose owners the driver
# holds for the whole call, so there is nothing to count -- an allocation in a kernel function would
# fail to compile, not leak. With counting on, every phase that takes the namedtuples counted each
# of their ~80 arrays in and out per row and step: 19x slower on benchmarks/bench_sweep.py (3.2 s
# against 0.17 s for 200 x 5 s, human mode), where the unsplit kernel with 68 array arguments had
# its counts pruned by the compiler.
#
# The on-disk cache is switched on at the first run (:func:`_enable_disk_cache`), not at decoration:
# ``njit(cache=True)`` calls ``Dispatcher.enable_caching()`` at import, which probes the cache folder by
# creating temporary files in it (some 40 per import); deferred, importing this module does no file I/O.
#: every dispatcher of the kernel, in definition order (their caches are enabled together, once)
_KERNELS: list = []


def _dispatcher(**flags):
    jit = _numba.njit(cache=False, nogil=True, error_model="numpy", _nrt=False, **flags)

    def register(f):
        d = jit(f)
        _KERNELS.append(d)
        return d
    return register


@functools.cache
def _enable_disk_cache() -> int:
    """numba's on-disk cache for every kernel dispatcher (what ``cache=True`` does at decoration), once per
    process, before the first compilation; returns how many."""
    for d in _KERNELS:
        d.enable_caching()
    return len(_KERNELS)


if _numba is not None:
    _njit = _dispatcher()
    #: the per-step phases of the loop body: inlined into the row loop at numba's IR level
    _phase = _dispatcher(inline="always")
else:  # pragma: no cover
    def _njit(f):
        return f
    _phase = _njit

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


# -- what the kernel is given: namedtuples of arrays (numba passes them as one struct) -------------
class Params(NamedTuple):
    """What a run reads and never writes: the options, the per-row readings (``mode``, ``restart``,
    ``printed``), the joystick, the controller scalars ``g`` and matrices (``Cm``: m11, m22, m23 of
    the controller's model, ``CM``, ``CD`` its M and D), the plant (``Pm``, ``PD``, ``PMinv``), the
    thruster limits, the set (``S``, ``T``, ``norms``, ``groups``) and the switch (``b1``, ``b2``)."""

    n_steps: int
    dt: float
    ce: int
    h: float
    settle_after: float
    mode: np.ndarray
    restart: np.ndarray
    printed: np.ndarray
    per_ref: bool
    per_joy: bool
    has_policy: bool
    pol: np.ndarray
    jgain: np.ndarray
    g: np.ndarray
    Cm: np.ndarray
    CM: np.ndarray
    CD: np.ndarray
    Pm: np.ndarray
    PD: np.ndarray
    PMinv: np.ndarray
    lim: np.ndarray
    has_lim: bool
    S: np.ndarray
    T: np.ndarray
    norms: np.ndarray
    groups: np.ndarray
    b1: float
    b2: float
    printed_band: bool
    rec: bool
    rec_every: int
    all_human: bool


class State(NamedTuple):
    """What the loop advances, per row: plant, controller state, switch, status (a :class:`StopCode`),
    the held input ``u_s`` and ``n_last``, the step at which the numpy loop would stop for the row."""

    eta: np.ndarray
    V: np.ndarray
    alpha_c: np.ndarray
    kappa: np.ndarray
    Mhat: np.ndarray
    t0: np.ndarray
    psi0e: np.ndarray
    psi0v: np.ndarray
    alive: np.ndarray
    status: np.ndarray
    t_stop: np.ndarray
    engaged: np.ndarray
    kg: np.ndarray
    kagg: np.ndarray
    u_s: np.ndarray
    n_last: np.ndarray


class Record(NamedTuple):
    """The series: ``Rf`` (samples, B, N_REC3, 3) the 3-vectors, ``Rs`` (samples, B, 2) ``k`` and the
    margin, ``Rb`` (samples, B) ``engaged``."""

    Rf: np.ndarray
    Rs: np.ndarray
    Rb: np.ndarray


class Exogenous(NamedTuple):
    """One block of the signals evaluated by their own classes: reference ``ed``, ``edd`` and joystick
    force ``uh`` per step, disturbance ``d`` at ``t``, ``t + dt/2``, ``t + dt``."""

    ed: np.ndarray
    edd: np.ndarray
    uh: np.ndarray
    d: np.ndarray


class Work(NamedTuple):
    """Per-row work arrays (separate allocations, so that the compiler sees that they do not alias):
    the control law's levels and rates, the regressor, tau, u, e_V, the policy's force, the RK4
    stages, the envelope starts (see :func:`_envelope`), NaNs, and the switch's per-row conditions."""

    ee: np.ndarray
    pse: np.ndarray
    ze: np.ndarray
    ve: np.ndarray
    ce: np.ndarray
    tmp: np.ndarray
    psv: np.ndarray
    zv: np.ndarray
    vv: np.ndarray
    cv: np.ndarray
    acd: np.ndarray
    kd: np.ndarray
    w: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    ev: np.ndarray
    uhp: np.ndarray
    k1e: np.ndarray
    k1v: np.ndarray
    k2e: np.ndarray
    k2v: np.ndarray
    k3e: np.ndarray
    k3v: np.ndarray
    k4e: np.ndarray
    k4v: np.ndarray
    se: np.ndarray
    sv: np.ndarray
    p0e: np.ndarray
    p0v: np.ndarray
    rsafe: np.ndarray
    rdang: np.ndarray


def _work(m: int) -> Work:
    n3 = len(Work._fields) - 2
    return Work(*(np.empty(3) for _ in range(n3)), np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.bool_))


# -- the phases (the numpy loop's, :class:`usv_verify.sim.simulator._NumpyLoop`, row by row) -------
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
def _run_row(i, n0, n1, P, St, A, R, X, W):
    """Row ``i`` of :func:`_run_block`: the control samples and plant steps ``n0 <= n < n1``.

    The phases are inlined here, one level deep (an inlined phase taking the namedtuples inside
    another one measured 15x slower: the tuples' reference counts are then not pruned)."""
    same_env = _row_setup(i, P.g, St.psi0e, St.psi0v, W.p0e, W.p0v)
    for n in range(n0, n1):
        j = n - n0
        t = n * P.dt
        if not St.alive[i]:  # stopped: only its series go on
            if P.rec and n % P.ce == 0 and n % P.rec_every == 0:
                _record_stopped(i, n, j, t, P, St, A, R, X, W)
            continue
        if n % P.ce == 0:  # one control sample: the phases of _NumpyLoop.control_sample
            ri = i if P.per_ref else 0
            ed, edd = X.ed[j, ri], X.edd[j, ri]
            uh = _human_input(i, j, t, P, St, A, X, W)
            just, eng = _switch_phase(i, n, t, P, St, A, W)
            if just:
                _engage_row(i, t, ed, edd, P, St, W)
            recording = P.rec and n % P.rec_every == 0
            if not _control_law_phase(i, n, t, just, ed, edd, same_env, P, St, A, W):
                if recording:
                    _record(i, n // P.rec_every, t, False, False, ed, uh, np.nan, P, St, R, W)
                if not P.rec:
                    break
                continue
            _blend_phase(i, uh, P, St, W)
            _accumulate_phase(i, n, t, ed, P, St, A, W)
            if recording:
                _record(i, n // P.rec_every, t, True, eng, ed, uh, St.kagg[i], P, St, R, W)
        if n == P.n_steps:
            break
        if not _rk4_row(i, j, P, St, X, W):  # one plant step: _NumpyLoop.plant_step
            _plant_diverged(i, n, t, P, St)
            if not P.rec:
                break
            continue
        _track_margin(i, t + P.dt, P, St, A, W)


@_njit
def _run_block(n0, n1, P, St, A, R, X, W):
    """Steps ``n0 <= n < n1`` of :func:`usv_verify.sim.simulator.simulate` for every row, in place.

    The exogenous signals of step ``n`` are ``X.*[n - n0]``. Row by row (:func:`_run_row`), step by
    step, this is the numpy loop's body in its phases: the switch (eq. 47-48, :func:`_switch_phase`),
    engagement (:func:`_engage_row`), the control law with its barrier checks
    (:func:`_control_law_phase`), the blend (eq. 46) and saturation (:func:`_blend_phase`), the
    summaries (:func:`_accumulate_phase`), the series (:func:`_record`) and one RK4 step of the plant
    with the input held (:func:`_rk4_row`, :func:`_track_margin`). The per-step phases are inlined
    into the row loop at numba's IR level (``inline="always"``), the phases that run only while the
    autonomy is engaged, or once per row, are calls. With ``P.rec``, every ``P.rec_every``-th step is
    written to the series, stopped rows included, and ``St.n_last`` gets the step at which the numpy
    loop would have stopped for the row.
    """
    for i in range(St.eta.shape[0]):
        if St.alive[i] or P.rec:
            _run_row(i, n0, n1, P, St, A, R, X, W)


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


def _exogenous(problem, n0: int, n1: int, dt: float) -> Exogenous:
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
    return Exogenous(np.ascontiguousarray(np.broadcast_to(ed, shape)),
                     np.ascontiguousarray(np.broadcast_to(edd, shape)), np.ascontiguousarray(uh), d)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _params(problem, modes, options, row_clocks, row_blends, settle_after: float) -> Params:
    ctrl, plant = problem.controller, problem.plant
    model, poly, js = ctrl.model, problem.polytope, problem.joystick
    code = {Mode.AUTO: AUTO, Mode.HUMAN: HUMAN, Mode.SHARED: SHARED}
    mode = np.array([code[m] for m in modes], dtype=np.int64)
    lim = problem.actuator_limits
    return Params(
        n_steps=int(options.n_steps), dt=float(options.dt), ce=int(options.control_every),
        h=float(options.control_period), settle_after=float(settle_after), mode=mode,
        restart=np.array([c is ClockMode.RESTART for c in row_clocks], dtype=np.bool_),
        printed=np.array([b is BlendLaw.PRINTED_EQ46 for b in row_blends], dtype=np.bool_),
        per_ref=problem.reference.batch > 1, per_joy=js.batch > 1, has_policy=bool(js.is_feedback),
        pol=_f64(js.policy), jgain=_f64(problem.joystick_gain), g=_controller_scalars(ctrl),
        Cm=np.array([model.m11, model.m22, model.m23]), CM=_f64(model.M), CD=_f64(model.D),
        Pm=np.array([plant.m11, plant.m22, plant.m23]), PD=_f64(plant.D), PMinv=_f64(plant.Minv),
        lim=np.zeros(3) if lim is None else _f64(lim), has_lim=lim is not None,
        S=_f64(poly.S), T=_f64(poly.T), norms=_f64(poly.row_norms),
        groups=np.ascontiguousarray(constraint_groups(poly).rows, dtype=np.int64),
        b1=float(problem.switch.b1), b2=float(problem.switch.b2),
        printed_band=problem.switch.dangerous_reading is DangerousReading.PRINTED,
        rec=bool(options.keep_series), rec_every=int(options.control_every * options.record_every),
        all_human=bool(np.all(mode == HUMAN)),
    )


def _initial_state(problem, P: Params) -> State:
    B = problem.batch
    st = problem.controller.initial_state(B)
    return State(
        eta=problem.eta0.copy(), V=problem.V0.copy(), alpha_c=st.alpha_c.copy(), kappa=st.kappa_hat.copy(),
        Mhat=np.ascontiguousarray(st.Mhat), t0=st.t0.copy(), psi0e=st.psi0_eta.copy(), psi0v=st.psi0_V.copy(),
        alive=np.ones(B, dtype=np.bool_), status=np.full(B, int(StopCode.OK), dtype=np.int64),
        t_stop=np.full(B, np.nan), engaged=np.zeros(B, dtype=np.bool_), kg=np.ones((B, P.groups.shape[0])),
        kagg=np.ones(B), u_s=np.zeros((B, 3)), n_last=np.full(B, P.n_steps, dtype=np.int64),
    )


def _series(P: Params, St: State, R: Record) -> Series | None:
    """The recorded series, up to where the numpy loop stops recording (once every row has stopped)."""
    if not P.rec:
        return None
    n = int(St.n_last.max()) // P.rec_every + 1
    Rf, Rs = R.Rf[:n], R.Rs[:n]
    return Series(
        t=np.arange(n) * P.rec_every * P.dt, eta=Rf[:, :, R_ETA], V=Rf[:, :, R_V], eta_d=Rf[:, :, R_ED],
        tau=Rf[:, :, R_TAU], u_h=Rf[:, :, R_UH], u_s=Rf[:, :, R_US], k=Rs[:, :, 0], psi_eta=Rf[:, :, R_PE],
        psi_V=Rf[:, :, R_PV], e_eta=Rf[:, :, R_EE], e_V=Rf[:, :, R_EV], z_eta=Rf[:, :, R_ZE],
        z_V=Rf[:, :, R_ZV], margin=Rs[:, :, 1], engaged=R.Rb[:n],
    )


def _statuses(problem, St: State) -> tuple[list, list]:
    """Each row's :class:`Status` and message, from its stop code (:data:`STOP_CODES`)."""
    statuses, messages = [], []
    for i in range(problem.batch):
        code = StopCode(int(St.status[i]))
        status, message = STOP_CODES[code]
        statuses.append(status)
        if code is not StopCode.OK:  # the reference engine's wording, from the controller's own output
            t = float(St.t_stop[i])
            message = stop_message(status, t, message or _stop_reason(problem, St, i, t))
        messages.append(message)
    return statuses, messages


def run_compiled(problem, modes, options, row_clocks, row_blends):
    """The compiled counterpart of :func:`usv_verify.sim.simulator.simulate`.

    Arguments as there, already one per row; returns the same :class:`SimResult`, with
    ``engine="compiled"``.
    """
    _enable_disk_cache()
    ctrl = problem.controller
    settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
    P = _params(problem, modes, options, row_clocks, row_blends, settle_after)
    St = _initial_state(problem, P)
    A = initial_accumulators(problem.polytope, St.eta, St.V)
    n_rec = P.n_steps // P.rec_every + 1 if P.rec else 0
    B = problem.batch
    R = Record(np.zeros((n_rec, B, N_REC3, 3)), np.zeros((n_rec, B, 2)), np.zeros((n_rec, B), dtype=np.bool_))
    W = _work(P.S.shape[0])
    nb = _block_length(problem)
    with np.errstate(all="ignore"):
        for n0 in range(0, P.n_steps + 1, nb):
            if not St.alive.any() and (not P.rec or St.n_last.max() < n0):
                break
            n1 = min(n0 + nb, P.n_steps + 1)
            _run_block(n0, n1, P, St, A, R, _exogenous(problem, n0, n1, P.dt), W)
    statuses, messages = _statuses(problem, St)
    return make_result(problem, (modes, row_clocks, row_blends), options, status=statuses, t_stop=St.t_stop,
                       messages=messages, settle_after=settle_after, acc=A, eta=St.eta, V=St.V,
                       series=_series(P, St, R), engine="compiled")


def _stop_reason(problem, St: State, i: int, t: float) -> str:
    """Why row ``i`` stopped at ``t``: :func:`failure_reason` of the controller's own output there."""
    ctrl = problem.controller
    ri = i if problem.reference.batch > 1 else 0
    ed, edd = (a[ri:ri + 1] for a in problem.reference.evaluate(t))
    sl = slice(i, i + 1)
    state = ControllerState(alpha_c=St.alpha_c[sl], kappa_hat=St.kappa[sl], Mhat=St.Mhat[sl], t0=St.t0[sl],
                            psi0_eta=St.psi0e[sl], psi0_V=St.psi0v[sl])
    out = ctrl.output(t, St.eta[sl], St.V[sl], ed, edd, state)
    return failure_reason(out, ctrl.gains, 0)
