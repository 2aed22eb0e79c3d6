"""Certified trajectories: one closed-loop run of the sampled-data loop under validated numerics.

The loop is the one of :mod:`usv_verify.sim.simulator` (``_NumpyLoop``), one scenario, in exact
real arithmetic, enclosed with python-flint ``arb`` balls:

* per control sample (period ``h = control_every dt``): the human's lever, the switch (eq. 20,
  47-48) on the state enclosure, engagement (filter and envelope reset), the FTPPC law (eq. 25-37)
  with its validity (inside the funnel, ``|z| < k``), the controller states advanced by explicit
  Euler over ``h``, the blend (eq. 46), then ``control_every`` plant steps with ``u_s`` held;
* per plant step ``[t, t + dt]`` (eq. 2, the exact flow, not RK4): an a-priori box ``E`` by
  Picard-Lindelof (``x0 + [0, dt] f(E, u) <= E``, inflated until it holds), then a Taylor series
  of order ``p`` whose coefficients come from the ODE's recursion by automatic differentiation in
  arb, with the Lagrange remainder ``x_p(E) dt^p``;
* the wrapping effect: the state (21 coordinates: eta, V, alpha_c, kappa_hat, Mhat') is kept as
  ``c + B s`` (Lohner's QR method). One control period is a map ``G``; its derivative over the
  enclosure comes from :class:`~usv_verify.analyses.intervals.Dual` (value and gradient balls), the
  image of the centre ``c`` from plain arb, and the mean-value form ``G(x) in G(c) + DG(X)(x - c)``
  gives the next ``c + B s`` with ``B`` the Q of a QR factorisation of ``mid(DG B)``. Naive interval
  propagation multiplies the width by about ``1 + dt |dtau/dx|`` per step (the controller's gains
  reach tens per second near the barrier), so it explodes within seconds; the mean-value form
  follows the loop's own (contracting) sensitivity instead;
* continuous time: on each step the margin ``g`` to every face is bounded below by the larger of
  ``min(g(t), g(t + dt)) - dt^2/8 max(sup g'', 0)`` and ``min_s g(t) + g'(t) s + inf g''/2 s^2``,
  with ``g''`` from the second Taylor coefficient over ``E``; the smallest margin's upper bound is the smallest upper bound at the grid points (which
  are points of the true trajectory);
* a decision that a ball cannot make (a row of eq. 20 on its threshold, the funnel, a wrap of the
  heading, a clip) stops the run: it is ``undecided`` at that time (uncertified).

:func:`certify_case` is the entry point; :func:`certify_witness` replays an invariance witness;
:func:`float_containment` compares the floating-point simulator against the enclosure.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from flint import arb, arb_mat, ctx

from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.controller import FtppcDesign, TermForm
from usv_verify.model.human import Joystick, JoystickKind
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.shared import BlendLaw, DangerousReading
from usv_verify.sim.types import ClockMode, Mode, Status

from .intervals import Dual, Undecided, absval, atan, atan_over, cos, le3, lt3, sin, tan, tan_over, tanh, value

__all__ = ["CertifyResult", "certify_case", "certify_witness", "float_containment"]

N_FULL = 21  # eta 3, V 3, alpha_c 3, kappa_hat 3, Mhat' 9


@dataclass
class CertifyResult:
    """What one certified run established (units: m for margins and widths, s for times).

    ``min_margin_lower``/``min_margin_upper``: a rigorous interval for the smallest signed margin
    to P_a over continuous time on ``[0, t_reached]``; ``certified``: the enclosure decides the
    question (exit: upper < 0; no exit: lower > 0 over the whole horizon; a barrier breach of the
    engaged autonomy: the loop certainly stops) with every decision along the way decided.
    ``barrier_max_upper`` bounds ``max_i |z_i|/k_i`` over the control samples with the autonomy
    engaged; ``barrier_holds`` (Theorem 1's question, autonomy mode): True when that bound is
    below 1 over the whole horizon, False when the loop certainly breaks the barrier, None when
    undecided or never engaged.
    """

    scenario: str
    mode: str
    clock: str
    blend: str
    dt: float
    control_every: int
    horizon: float
    t_reached: float
    status: CertStatus
    certified: bool
    min_margin_lower: float
    min_margin_upper: float
    t_min_margin_upper: float
    barrier_max_upper: float | None
    barrier_holds: bool | None
    enclosure_width_max: float
    enclosure_width_final: float
    undecided_switch_decisions: dict[str, Any]
    handovers: list[float]
    width_at_handovers: list[list[float]]
    method: str
    prec: int
    order: int
    seconds: float
    message: str = ""
    width_trace: list[list[float]] = field(default_factory=list)
    samples: list = field(default_factory=list, repr=False)  # (t, [6 arb]) per control sample

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "samples"}


# -- exact constants ----------------------------------------------------------------------------

def _lo(x) -> float:
    """A float <= every point of the ball ``x``."""
    v = float(x.lower())
    return math.nextafter(v, -math.inf) if arb(v) > x.lower() else v


def _hi(x) -> float:
    v = float(x.upper())
    return math.nextafter(v, math.inf) if arb(v) < x.upper() else v


class _Plant:
    """Eq. 2 in arb: parameters, the exact inverse of M."""

    def __init__(self, p) -> None:
        A = arb
        self.m11, self.m22, self.m23, self.m33 = A(p.m11), A(p.m22), A(p.m23), A(p.m33)
        self.d11, self.d22, self.d23, self.d32, self.d33 = A(p.d11), A(p.d22), A(p.d23), A(p.d32), A(p.d33)
        det = self.m22 * self.m33 - self.m23 * A(p.m32)
        self.i11 = 1 / self.m11
        self.i22, self.i23 = self.m33 / det, -self.m23 / det
        self.i32, self.i33 = -A(p.m32) / det, self.m22 / det
        self.M = [[A(x) for x in row] for row in np.asarray(p.M)]

    def force_terms(self, V):
        """``C(V) V + D V`` (the model's ``w`` of eq. 36), generic in the number type."""
        u, v, r = V
        a = self.m22 * v + self.m23 * r
        b = self.m11 * u
        return [self.d11 * u - a * r, b * r + self.d22 * v + self.d23 * r, a * u - b * v + self.d32 * v + self.d33 * r]

    def minv(self, f):
        return [self.i11 * f[0], self.i22 * f[1] + self.i23 * f[2], self.i32 * f[1] + self.i33 * f[2]]

    def rhs(self, x, u, d):
        """``f(x, u)`` of eq. 2 on arbs (the a-priori enclosure)."""
        c, s = x[2].cos(), x[2].sin()
        w = self.force_terms(x[3:6])
        acc = self.minv([u[i] + d[i] - w[i] for i in range(3)])
        return [c * x[3] - s * x[4], s * x[3] + c * x[4], x[5]] + acc


def _cp(A, B, k):
    acc = A[0] * B[k]
    for j in range(1, k + 1):
        acc = acc + A[j] * B[k - j]
    return acc


def _taylor(P: _Plant, x0, u, dser, p: int):
    """Taylor coefficients ``X[i][0..p]`` of eq. 2's solution through ``x0`` with the input ``u``
    held and the disturbance series ``dser[k]`` (3 arbs per order, or None), generic in the type."""
    X = [[xi] for xi in x0]
    C, S = [cos(x0[2])], [sin(x0[2])]
    a, b = [], []
    for k in range(p):
        U, Vv, R = X[3], X[4], X[5]
        a.append(P.m22 * Vv[k] + P.m23 * R[k])
        b.append(P.m11 * U[k])
        cu, sv, su, cv = _cp(C, U, k), _cp(S, Vv, k), _cp(S, U, k), _cp(C, Vv, k)
        ar, br, au, bv = _cp(a, R, k), _cp(b, R, k), _cp(a, U, k), _cp(b, Vv, k)
        f0 = ar - P.d11 * U[k]
        f1 = -br - P.d22 * Vv[k] - P.d23 * R[k]
        f2 = bv - au - P.d32 * Vv[k] - P.d33 * R[k]
        if k == 0:
            f0, f1, f2 = f0 + u[0], f1 + u[1], f2 + u[2]
        if dser is not None:
            f0, f1, f2 = f0 + dser[k][0], f1 + dser[k][1], f2 + dser[k][2]
        acc = P.minv([f0, f1, f2])
        inv = arb(1) / (k + 1)
        X[0].append((cu - sv) * inv)
        X[1].append((su + cv) * inv)
        X[2].append(R[k] * inv)
        for i in range(3):
            X[3 + i].append(acc[i] * inv)
        m = k + 1
        if m < p:
            phi = X[2]
            sm, cm = phi[1] * C[m - 1], phi[1] * S[m - 1]
            for j in range(2, m + 1):
                sm = sm + j * phi[j] * C[m - j]
                cm = cm + j * phi[j] * S[m - j]
            S.append(sm * (arb(1) / m))
            C.append(-cm * (arb(1) / m))
    return X


def _ipow(x, k: int):
    acc = arb(1)
    for _ in range(k):
        acc = acc * x
    return acc


def _horner(coeffs, h):
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = acc * h + c
    return acc


class _Dist:
    """``d(t) = constant + amplitude sin(omega t + phase)`` and its Taylor coefficients at a time ball."""

    def __init__(self, dist) -> None:
        self.zero = dist.is_zero
        self.const = [arb(x) for x in dist.constant]
        self.amp = [arb(x) for x in dist.amplitude]
        self.omega, self.phase = arb(dist.omega), arb(dist.phase)

    def at(self, t):
        if self.zero:
            return [arb(0)] * 3
        s = (self.omega * t + self.phase).sin()
        return [self.const[i] + self.amp[i] * s for i in range(3)]

    def series(self, t, p: int):
        if self.zero:
            return None
        out = []
        arg = self.omega * t + self.phase
        for k in range(p + 1):
            sk = (arg + k * arb.pi() / 2).sin() * _ipow(self.omega, k) / arb.fac_ui(k)
            out.append([(self.const[i] if k == 0 else 0) + self.amp[i] * sk for i in range(3)])
        return out


# -- the controller in arb (eq. 21-37, FtppcDesign.output) ----------------------------------------

class _Env:
    """One envelope (eq. 7 or exponential): ``(psi, psi_dot)`` at an exact local time."""

    def __init__(self, env) -> None:
        self.env = env
        self.psi_inf = arb(env.psi_inf)
        if isinstance(env, FixedTimeEnvelope):
            self.a = arb(env.p) / env.d
            self.expo = arb(env.d - env.p) / env.p  # (1 - a)/a
            self.lam = arb(env.lam)
        elif isinstance(env, ExponentialEnvelope):
            self.l = arb(env.rate_l)
        else:
            raise InvalidParameter("envelope", type(env).__name__, "certify supports fixed-time and exponential")

    def value_rate(self, tloc, psi0):
        if isinstance(self.env, ExponentialEnvelope):
            dec = psi0 * (-self.l * tloc).exp()
            return dec + self.psi_inf, -self.l * dec
        base = psi0 ** self.a - self.a * self.lam * tloc
        if base <= 0:
            return self.psi_inf, arb(0)
        if base > 0:
            r = base ** self.expo
        else:  # r = max(base, 0)^expo is continuous: the union of both branches
            r = (base.nonnegative_part() ** self.expo).union(arb(0))
        return base * r + self.psi_inf, -self.lam * r


def _wrap(e):
    """``wrap_angle`` on a ball: decided only when no branch cut lies in the ball."""
    pi = arb.pi()
    q = (value(e) + pi) / (2 * pi)
    f = q.floor()
    if not f.is_exact():
        raise Undecided("heading error wrap (a branch cut of wrap_angle)")
    return e if f == 0 else e - 2 * pi * f


class _Ctrl:
    """The FTPPC law of :class:`FtppcDesign` in exact arithmetic."""

    def __init__(self, design) -> None:
        g = design.gains
        self.design, self.g = design, g
        self.k = [arb(g.k_eta)] * 3 + [arb(g.k_V)] * 3
        self.l = [arb(g.l_eta)] * 3 + [arb(g.l_V)] * 3
        self.form, self.sigma = g.form, arb(g.sigma)
        self.rho, self.delta = arb(g.rho), arb(g.delta)
        f = design.filt
        self.f_lin = 1 / arb(f.tau_f) + arb(0.5)
        self.f_m, self.f_b, self.f_bb = arb(f.m), arb(f.b), arb(f.b_bar)
        self.env_eta, self.env_V = _Env(design.env_eta), _Env(design.env_V)
        self.model = _Plant(design.model)
        self.two_over_pi = 2 / arb.pi()

    def envelopes(self, t, st):
        tloc = t - st["t0"]
        if tloc < 0:
            tloc = arb(0)
        pe = [self.env_eta.value_rate(tloc, st["psi0_eta"][i]) for i in range(3)]
        pv = [self.env_V.value_rate(tloc, st["psi0_V"][i]) for i in range(3)]
        return [x[0] for x in pe + pv], [x[1] for x in pe + pv]

    def barrier(self, z, psi, psi_dot, k, l):
        pi = arb.pi()
        k2 = k * k
        c = pi / (2 * k2)
        z2 = z * z
        theta = c * z2
        tn = tan(theta)
        sec2 = 1 + tn * tn
        q = (pi / 2) * (1 + z2)
        v = sec2 - (k2 / q) * tn
        a3 = (k2 / 2) * psi_dot / (v * q * q)
        if self.form is TermForm.LIMIT_STABLE:
            toz = c * z * tan_over(theta)
        else:
            big = le3(self.sigma, abs(value(z)))
            if big is None:
                raise Undecided("sigma guard |z| >= sigma")
            toz = tn / z if big else arb(0)
        T1 = (l * psi) * toz / (q * sec2)
        T2 = T1 * (k2 * tn) / (v * q)
        common = psi_dot * self.two_over_pi * atan(z) - T1 - T2 - a3 * toz - a3 * z * tn
        return v, common

    def levels(self, t, eta, V, eta_d, st, check: bool, upto: int = 6):
        """``z``, ``v``, ``common`` per column (0-2 position, 3-5 velocity) and validity."""
        psi, psi_dot = self.envelopes(t, st)
        e = [eta[0] - eta_d[0], eta[1] - eta_d[1], _wrap(eta[2] - eta_d[2])]
        e += [V[i] - st["ac"][i] for i in range(3)]
        zs, vs, cs, ok = [], [], [], True
        for i in range(upto):
            ratio = e[i] / psi[i]
            inside = lt3(abs(value(ratio)), 1)
            if inside is None:
                raise Undecided(f"funnel |e|/psi < 1, column {i}")
            if not inside:
                return None, None, None, False, psi
            z = tan((arb.pi() / 2) * ratio)
            if check:
                below = lt3(abs(value(z)), self.k[i])
                if below is None:
                    raise Undecided(f"barrier |z| < k, column {i}")
                ok = ok and below
            v, common = self.barrier(z, psi[i], psi_dot[i], self.k[i], self.l[i])
            zs.append(z)
            vs.append(v)
            cs.append(common)
        return zs, vs, cs, ok, psi

    @staticmethod
    def alpha(eta, eta_d_dot, zs, vs, cs):
        W = [eta_d_dot[i] + cs[i] - vs[i] * zs[i] for i in range(3)]
        c, s = cos(eta[2]), sin(eta[2])
        return [c * W[0] + s * W[1], -s * W[0] + c * W[1], W[2]]

    def output(self, t, eta, V, eta_d, eta_d_dot, st):
        """``(tau, d alpha_c, d kappa, d Mhat, z6, valid)`` of eq. 21, 22, 36, 37."""
        zs, vs, cs, ok, psi = self.levels(t, eta, V, eta_d, st, check=True)
        if zs is None or not ok:
            return None
        al = self.alpha(eta, eta_d_dot, zs, vs, cs)
        ac, kap, Mh = st["ac"], st["kap"], st["Mh"]
        om = [ac[i] - al[i] for i in range(3)]
        ac_dot = [-self.f_lin * om[i] - kap[i] * tanh(kap[i] * om[i] / self.f_m) for i in range(3)]
        kap_dot = [self.f_b * absval(om[i]) - self.f_bb * kap[i] for i in range(3)]
        w = self.model.force_terms(V)
        inner = []
        for i in range(3):
            zv, vv, pv = zs[3 + i], vs[3 + i], psi[3 + i]
            pw = pv * self.two_over_pi
            T4 = pw * pw * zv * atan_over(zv) * atan_over(zv) / (2 * vv)
            Mw = Mh[3 * i] * w[0] + Mh[3 * i + 1] * w[1] + Mh[3 * i + 2] * w[2]
            inner.append(cs[3 + i] - T4 + Mw + ac_dot[i])
        M = self.model.M
        tau = [M[i][0] * inner[0] + M[i][1] * inner[1] + M[i][2] * inner[2] for i in range(3)]
        Mh_dot = []
        for i in range(3):
            vz = vs[3 + i] * zs[3 + i]
            for j in range(3):
                Mh_dot.append(-self.rho * Mh[3 * i + j] - self.delta * vz * w[j])
        return tau, ac_dot, kap_dot, Mh_dot, zs


# -- the loop ------------------------------------------------------------------------------------

class _Loop:
    """One certified run; the phases mirror ``_NumpyLoop`` of :mod:`usv_verify.sim.simulator`."""

    def __init__(self, sc, mode, clock, blend, dt, control_every, horizon, eta0, V0, joystick, order, naive=False):
        self.naive = naive
        self.sc, self.mode, self.clock, self.blend = sc, mode, clock, blend
        self.dt, self.ce, self.order = dt, control_every, order
        self.adt = arb(dt)
        self.n_steps = int(math.ceil(horizon / dt - 1e-9))
        self.js = joystick
        self.gain = [arb(x) for x in np.asarray(sc.joystick_gain)]
        self.P = _Plant(sc.plant)
        self.dist = _Dist(sc.disturbance)
        self.ctrl = _Ctrl(sc.controller) if mode is not Mode.HUMAN else None
        self.n = 6 if mode is Mode.HUMAN else N_FULL
        self.lim = None if sc.actuator_limits is None else [arb(x) for x in sc.actuator_limits]
        poly = sc.polytope
        self.S = [[arb(x) for x in row] for row in poly.S]
        self.T = [arb(x) for x in poly.T]
        self.norms = [sum((x * x for x in row), arb(0)).sqrt() for row in self.S]
        self.rows = [list(r) for r in _groups(poly).rows]
        self.b1, self.b2 = arb(sc.switch.b1), arb(sc.switch.b2)
        self.reading = sc.switch.dangerous_reading
        ref = sc.reference
        self.ref = [[arb(float(getattr(ref, k)[0, i])) for i in range(3)] for k in ("c0", "c1", "A", "w", "phase")]
        x0 = [arb(float(x)) for x in eta0] + [arb(float(x)) for x in V0]
        if self.n == N_FULL:
            d = sc.controller
            x0 += [arb(0)] * 3 + [arb(d.filt.kappa0)] * 3 + [arb(float(x)) for x in np.asarray(d.Mhat0_matrix).ravel()]
        self.c = arb_mat(self.n, 1, x0)
        self.B = arb_mat([[1 if i == j else 0 for j in range(self.n)] for i in range(self.n)])
        self.s = arb_mat(self.n, 1)
        self.k_groups = [1.0] * len(self.rows)
        self.k_agg, self.engaged, self.last_switch_n = 1.0, False, None
        self.st = {"t0": arb(0), "psi0_eta": [arb(sc.controller.env_eta.psi0)] * 3,
                   "psi0_V": [arb(sc.controller.env_V.psi0)] * 3} if self.ctrl else {}
        self.handovers, self.width_at_handovers, self.trace, self.samples = [], [], [], []
        self.min_lo = self.min_hi = None
        self.t_min_hi = 0.0
        self.barrier_max = None
        self.width_max = 0.0
        self.width_now = 0.0

    # -- helpers
    def hull(self):
        X = self.c + self.B * self.s
        return [X[i, 0] for i in range(self.n)]

    def reference(self, t):
        c0, c1, A, w, ph = self.ref
        arg = [w[i] * t + ph[i] for i in range(3)]
        return ([c0[i] + c1[i] * t + A[i] * arg[i].sin() for i in range(3)],
                [c1[i] + A[i] * w[i] * arg[i].cos() for i in range(3)])

    def face_margins(self, eta):
        return [-(self.S[j][0] * eta[0] + self.S[j][1] * eta[1] + self.S[j][2] * eta[2] + self.T[j]) / self.norms[j]
                for j in range(len(self.S))]

    def note_sample(self, t_f, X):
        ms = self.face_margins(X[:3])
        hi = min(_hi(m) for m in ms)
        if self.min_hi is None or hi < self.min_hi:
            self.min_hi, self.t_min_hi = hi, t_f
        if self.min_lo is None:
            self.min_lo = min(_lo(m) for m in ms)
        w = max(_hi(2 * X[i].rad()) for i in range(2))
        self.width_now = w
        self.width_max = max(self.width_max, w)
        self.samples.append((t_f, X[:6]))

    def note_step(self, x0, x1, E2):
        """Continuous-time lower bound of every face's margin ``g`` over one plant step ``[t, t + dt]``
        from the state boxes ``x0`` (at t), ``x1`` (at t + dt) and ``E2``, the second Taylor
        coefficient of eta over the a-priori box (``g''/2`` in ``-(s . E2)/|s|``); the larger of

        * the chord bound ``min(g(t), g(t + dt)) - dt^2/8 max(sup g'', 0)`` (``g`` minus its chord
          has second derivative ``<= sup g''`` and vanishes at both ends), and
        * the Taylor bound ``min over [0, dt] of g(t) + g'(t) s + (inf g''/2) s^2``."""
        h = self.adt
        c, sn = x0[2].cos(), x0[2].sin()
        ed = [c * x0[3] - sn * x0[4], sn * x0[3] + c * x0[4], x0[5]]
        ms0, ms1 = self.face_margins(x0[:3]), self.face_margins(x1[:3])
        lo = None
        for j, row in enumerate(self.S):
            half_g2 = -(row[0] * E2[0] + row[1] * E2[1] + row[2] * E2[2]) / self.norms[j]
            g0, gh = ms0[j].lower(), ms1[j].lower()
            sup2 = (2 * half_g2).upper()
            chord = g0.min(gh) - (h * h / 8) * (sup2 if sup2 > 0 else arb(0))
            g1 = -(row[0] * ed[0] + row[1] * ed[1] + row[2] * ed[2]) / self.norms[j]
            a = half_g2.lower()
            taylor = g0.min(g0 + g1 * h + a * h * h)
            if a > 0:
                tstar = -g1 / (2 * a)
                if not (tstar < 0) and not (tstar > h):  # the vertex may lie in [0, dt]
                    taylor = taylor.min(g0 - g1 * g1 / (4 * a))
            b = max(_lo(chord), _lo(taylor.lower()))
            lo = b if lo is None else min(lo, b)
        self.min_lo = lo if self.min_lo is None else min(self.min_lo, lo)

    # -- the human
    def levers(self, t_f, X):
        """The lever of an exogenous joystick (the simulator's float evaluation at the float sample
        time); for the ``policy`` kind the discrete choices (reaction window, band), decided on the
        enclosure before this sample's switch update, and None (the lever is part of the map)."""
        js = self.js
        if js.kind is not JoystickKind.POLICY:
            return [arb(float(x)) for x in js.evaluate(t_f)[0]]
        P = [arb(float(x)) for x in np.asarray(js.policy, dtype=float).reshape(-1)]
        n = int(round(t_f / self.dt))
        window = (self.k_agg == 1.0 and self.last_switch_n is not None
                  and arb(n - self.last_switch_n) * self.adt < P[4] + 1)
        ms = self.face_margins(X[:3])
        lo, hi = min(m.lower() for m in ms), min(m.upper() for m in ms)
        m_b = (P[5] + 1) / 4
        if hi < m_b:
            band = P[6]
        elif lo >= m_b:
            band = arb(1)
        else:
            raise Undecided(f"policy band: signed margin vs m_b at t = {t_f:.4f} s")
        self.policy_choice = (P, window, band)
        return None

    def policy_force(self, phi):
        """``policy_levers`` on the pose ``phi`` (a Dual or an arb) with the decided choices, times the gain."""
        P, window, band = self.policy_choice
        rel = arb.pi() * P[0] - phi
        c, s = cos(rel), sin(rel)
        if window:
            lev = [P[3] * c, P[3] * s, P[3] * P[2]]
        else:
            a = (P[1] + 1) / 2
            lev = [a * c * band, a * s * band, P[2] * band]
        out = []
        for x in lev:
            xv = value(x)
            if abs(xv) < 1:
                out.append(x)
            elif xv >= 1:
                out.append(arb(1))
            elif xv <= -1:
                out.append(arb(-1))
            else:
                raise Undecided("policy lever clip to [-1, 1]")
        return [out[i] * self.gain[i] for i in range(3)]

    # -- eq. 20, 47-48 on the enclosure
    def row_safe_dangerous(self, x, xd):
        b1, b2 = self.b1, self.b2
        below2 = lt3(x, -b2)
        if below2:
            safe = True
        elif below2 is False:
            safe = le3(xd, 1 / (x + b2) - 1 / b2)
        else:
            xu = x.upper()
            safe = True if xd.upper() <= 1 / (xu + b2) - 1 / b2 else None
        if x > -b1:
            cond = le3(1 / (x + b1) - 1 / b1, xd)
        elif x < -b1:
            cond = False
        else:
            xu = x.upper()
            cond = False if xd.upper() < 1 / (xu + b1) - 1 / b1 else None  # possible on (-b1, xu]
        band = le3(-b1, x)
        if self.reading is DangerousReading.PRINTED:
            band = _and3(band, lt3(x, 0))
        return safe, _and3(band, cond)

    def switch(self, t_f, X):
        eta, V = X[:3], X[3:6]
        c, s = eta[2].cos(), eta[2].sin()
        ed = [c * V[0] - s * V[1], s * V[0] + c * V[1], V[2]]
        conds = []
        for j, row in enumerate(self.S):
            x = row[0] * eta[0] + row[1] * eta[1] + row[2] * eta[2] + self.T[j]
            xd = row[0] * ed[0] + row[1] * ed[1] + row[2] * ed[2]
            conds.append(self.row_safe_dangerous(x, xd))
        new = []
        for gi, rows in enumerate(self.rows):
            dang = _or3([conds[r][1] for r in rows])
            safe = _all3([conds[r][0] for r in rows])
            poss = set()
            if dang is not False:
                poss.add(0.0)
            if dang is not True:
                if safe is not False:
                    poss.add(1.0)
                if safe is not True:
                    poss.add(self.k_groups[gi])
            if len(poss) != 1:
                raise Undecided(f"switch group {gi} (rows {rows}) at t = {t_f:.4f} s")
            new.append(poss.pop())
        return new


    # -- one control sample
    def switch_phase(self, t_f, X) -> bool:
        """Eq. 47-48 (shared) or k = 0 (autonomy); returns whether the autonomy engages now."""
        if self.mode is Mode.HUMAN:
            return False
        if self.mode is Mode.AUTO:
            just = not self.engaged
            self.engaged, self.k_agg = True, 0.0
            return just
        new = self.switch(t_f, X)
        agg = min(new)
        if agg != self.k_agg:
            self.handovers.append(t_f)
            self.width_at_handovers.append([t_f, self.width_now])
            self.last_switch_n = int(round(t_f / self.dt))
        self.k_groups, self.k_agg = new, agg
        just = agg == 0.0 and not self.engaged
        self.engaged = agg == 0.0
        return just

    def engage_params(self, t, X):
        """Envelope clock and initial widths at a handover (``FtppcDesign.engage``)."""
        ctrl = self.ctrl
        if self.mode is Mode.AUTO or self.clock is ClockMode.GLOBAL:
            self.st["t0"] = arb(0)
            return
        env = ctrl.design.env_eta
        eta_d, _ = self.reference(t)
        e = [X[0] - eta_d[0], X[1] - eta_d[1], _wrap(X[2] - eta_d[2])]
        div = 2 * (arb(0.5) * arb(ctrl.g.k_eta)).atan()
        init = arb(env.initial_value)
        self.st["t0"] = t
        self.st["psi0_eta"] = [init.max(arb.pi() * abs(ei) / div) - arb(env.psi_inf) for ei in e]
        self.st["psi0_V"] = [arb(ctrl.design.env_V.psi0)] * 3

    def controller_phase(self, vals, t, just, first):
        """Engagement reset, the control law, the advance; returns ``(tau, new controller states)``."""
        ctrl = self.ctrl
        eta, V = vals[0:3], vals[3:6]
        st = dict(self.st, ac=list(vals[6:9]), kap=list(vals[9:12]), Mh=list(vals[12:21]))
        eta_d, eta_d_dot = self.reference(t)
        if just and self.mode is Mode.SHARED:
            st["ac"] = list(V)
        elif just:  # autonomy from t = 0: alpha_c = alpha (eq. 21)
            zs, vs, cs, ok, _ = ctrl.levels(t, eta, eta, eta_d, st, check=False, upto=3)
            if zs is None:
                raise _Stop(Status.PRECONDITION_FAILED, "outside the position funnel at engagement")
            st["ac"] = ctrl.alpha(eta, eta_d_dot, zs, vs, cs)
        if not self.engaged:
            return None, st["ac"] + st["kap"] + st["Mh"]
        out = ctrl.output(t, eta, V, eta_d, eta_d_dot, st)
        if out is None:
            raise _Stop(Status.PRECONDITION_FAILED if just else Status.BARRIER_BREACHED, "|z| >= k or outside the funnel")
        tau, ac_dot, kap_dot, Mh_dot, zs = out
        if first:
            zmax = max(_hi(abs(value(zs[i])) / ctrl.k[i]) for i in range(6))
            self.barrier_max = zmax if self.barrier_max is None else max(self.barrier_max, zmax)
        h = self.adt * self.ce
        ac = [st["ac"][i] + h * ac_dot[i] for i in range(3)]
        kap = [st["kap"][i] + h * kap_dot[i] for i in range(3)]
        Mh = [st["Mh"][i] + h * Mh_dot[i] for i in range(9)]
        return tau, ac + kap + Mh

    def blend_phase(self, tau, u_h):
        if self.mode is Mode.HUMAN or not self.engaged:
            u = list(u_h)
        elif self.mode is Mode.AUTO or self.blend is BlendLaw.CONSISTENT:
            u = list(tau)
        else:  # printed eq. 46: u_h k + sum_i (1 - k^i) tau, with k = 0 here
            n0 = sum(1 for k in self.k_groups if k == 0.0)
            u = [n0 * x for x in tau]
        if self.lim is None:
            return u
        out = []
        for x, lim in zip(u, self.lim):
            xv = value(x)
            if abs(xv) < lim:
                out.append(x)
            elif xv >= lim:
                out.append(lim)
            elif xv <= -lim:
                out.append(-lim)
            else:
                raise Undecided("thruster saturation clip")
        return out

    def apriori(self, x, u, t):
        """Picard-Lindelof: a box ``E`` with ``x + [0, dt] f(E, u) <= E``."""
        hb = arb(self.dt / 2, self.dt / 2)
        d = self.dist.at(t + hb)
        f = self.P.rhs(x, u, d)
        E = [x[i] + hb * f[i] for i in range(6)]
        for it in range(40):
            Ew = [arb(e.mid(), e.rad() * (1.5 + it) + abs(e.mid()) * 1e-15 + 1e-300) for e in E]
            f = self.P.rhs(Ew, u, d)
            En = [x[i] + hb * f[i] for i in range(6)]
            if all(Ew[i].contains(En[i]) for i in range(6)):
                return En
            E = [Ew[i].union(En[i]) for i in range(6)]
        raise Undecided("no a-priori enclosure of a plant step")

    def plant_steps(self, x, u, t, n_plant, info, first):
        p, h = self.order, self.adt
        for j in range(n_plant):
            tj = t + j * h
            if first:
                xv = [value(xi) for xi in x]
                uv = [value(ui) for ui in u]
                E = self.apriori(xv, uv, tj)
                XE = _taylor(self.P, E, uv, self.dist.series(tj + arb(self.dt / 2, self.dt / 2), p), p)
                hp = _ipow(h, p)
                info.setdefault("R", []).append([XE[i][p] * hp for i in range(6)])
                info.setdefault("E2", []).append([XE[i][2] for i in range(3)])
            Xc = _taylor(self.P, x, u, self.dist.series(tj, p - 1), p - 1)
            R = info["R"][j]
            xn = [_horner(Xc[i], h) + R[i] for i in range(6)]
            if first:
                self.note_step(xv, [value(v) for v in xn], info["E2"][j])
            x = xn
        return x

    def period(self, vals, t, u_h, just, n_plant, info, first):
        """The map of one control sample and period on ``vals`` (Duals over the hull, or the centre)."""
        if u_h is None:
            u_h = self.policy_force(vals[2])
        if self.ctrl is not None:
            tau, cstates = self.controller_phase(vals, t, just, first)
        else:
            tau, cstates = None, []
        u = self.blend_phase(tau, u_h)
        x = self.plant_steps(list(vals[:6]), u, t, n_plant, info, first)
        return x + cstates

    def lohner(self, out_d, out_c):
        """``c + B s`` of the next sample from the mean-value form (QR method)."""
        n = self.n
        zero = [arb(0)] * n
        J = arb_mat([o.g.entries() if isinstance(o, Dual) and o.g is not None else zero for o in out_d])
        A = J * self.B
        Gc = [value(o) for o in out_c]
        cn = [g.mid() for g in Gc]
        Am = np.array([[float(x) for x in row] for row in A.mid().tolist()])
        rs = np.array([float(self.s[i, 0].rad()) for i in range(n)])
        wts = rs / rs.max() if rs.max() > 0 else np.ones(n)
        W = Am * np.maximum(wts, 1e-12)[None, :]
        order = np.argsort(-np.linalg.norm(W, axis=0), kind="stable")
        if not np.all(np.isfinite(W)):
            raise Undecided("the derivative enclosure is not finite (the enclosure is lost)")
        Q, _ = np.linalg.qr(W[:, order])
        Qa = arb_mat(Q.tolist())
        try:
            Qinv = Qa.inv()
        except ZeroDivisionError as err:  # not reachable for an orthogonal Q; kept as a guard
            raise Undecided("the QR basis could not be inverted rigorously") from err
        delta = arb_mat(n, 1, [Gc[i] - cn[i] for i in range(n)])
        self.s = (Qinv * A) * self.s + Qinv * delta
        self.B = Qa
        self.c = arb_mat(n, 1, cn)

    def sample(self, n: int, n_plant: int) -> None:
        t_f = n * self.dt
        t = arb(n) * self.adt
        X = self.hull()
        self.note_sample(t_f, X)
        lever = self.levers(t_f, X)
        u_h = None if lever is None else [lever[i] * self.gain[i] for i in range(3)]
        just = self.switch_phase(t_f, X)
        if just:
            self.engage_params(t, X)
        info: dict = {}
        duals = [Dual.variable(X[i], i, self.n) for i in range(self.n)]
        out_d = self.period(duals, t, u_h, just, n_plant, info, True)
        if n_plant == 0:
            return
        if self.naive:  # plain interval propagation of the hull (for comparison only: it wraps)
            vals = [value(o) for o in out_d]
            self.c = arb_mat(self.n, 1, [v.mid() for v in vals])
            self.B = arb_mat([[1 if i == j else 0 for j in range(self.n)] for i in range(self.n)])
            self.s = arb_mat(self.n, 1, [v - v.mid() for v in vals])
            return
        out_c = self.period([self.c[i, 0] for i in range(self.n)], t, u_h, just, n_plant, info, False)
        self.lohner(out_d, out_c)

    def run(self, trace_every: int):
        n, k = 0, 0
        while True:
            n_plant = min(self.ce, self.n_steps - n)
            self.sample(n, n_plant)
            if k % trace_every == 0:
                self.trace.append([n * self.dt, self.width_now])
            k += 1
            if n_plant == 0:
                return
            n += n_plant
            if n_plant < self.ce:  # the horizon ends inside a period: no control sample there
                self.note_sample(n * self.dt, self.hull())
                return


class _Stop(Exception):
    """The certified run stopped as the sampled one would: a :class:`Status` (barrier or precondition)."""

    def __init__(self, status: Status, why: str) -> None:
        super().__init__(why)
        self.status, self.why = coerce_enum(Status, "status", status), why


class CertStatus(enum.StrEnum):
    """What a certification established (the ``status`` of :class:`CertifyResult`): not a run's
    :class:`usv_verify.sim.types.Status`, which says how a run ended, but what the enclosure proves."""

    EXIT = "exit certified"  # the whole margin interval went below 0: the exit is proved
    BARRIER = "barrier"  # the enclosure certifies |z| >= k (barrier breached or Remark 6 failed)
    INSIDE = "inside certified"  # the margin interval stayed above 0 over the horizon
    UNDECIDED = "undecided"  # a switch decision or the sign of the margin could not be decided


def _and3(a, b):
    if a is False or b is False:
        return False
    if a is True and b is True:
        return True
    return None


def _or3(vals):
    if any(v is True for v in vals):
        return True
    if all(v is False for v in vals):
        return False
    return None


def _all3(vals):
    if any(v is False for v in vals):
        return False
    if all(v is True for v in vals):
        return True
    return None


def _groups(poly):
    from usv_verify.model.constraints import constraint_groups
    return constraint_groups(poly)


# -- entry points --------------------------------------------------------------------------------

METHOD = ("per plant step: Picard-Lindelof a-priori box, Taylor series of order {p} by automatic "
          "differentiation in arb with the Lagrange remainder over the box; per control period: "
          "mean-value form with the derivative enclosed by forward-mode duals over the enclosure, "
          "state kept as c + B s (Lohner's QR method); continuous-time margin per step: "
          "the larger of the chord bound (end points - dt^2/8 max(sup g'', 0)) and the second-order "
          "Taylor bound (inf g'' over the a-priori box); prec {prec} bits")


def certify_case(scenario, *, mode="shared", clock="restart", blend="consistent", dt=None, control_every=None,
                 horizon=None, eta0=None, V0=None, joystick: Joystick | None = None, prec: int = 53,
                 order: int = 6, trace_every: int = 40, name: str | None = None,
                 naive: bool = False) -> CertifyResult:
    """Certify one closed-loop run of ``scenario`` (defaults: its own step, period, horizon, initial
    state and joystick). ``prec`` arb precision (bits); ``order`` of the Taylor series; the width of
    the position enclosure is recorded every ``trace_every`` control samples (``width_trace``).
    ``naive`` propagates the interval hull instead of ``c + B s`` (a measurement of the wrapping
    effect, not a method to use)."""
    mode = coerce_enum(Mode, "mode", mode)
    clock, blend = coerce_enum(ClockMode, "clock", clock), coerce_enum(BlendLaw, "blend", blend)
    dt = float(scenario.dt if dt is None else dt)
    ce = int(scenario.control_every if control_every is None else control_every)
    horizon = float(scenario.t_final if horizon is None else horizon)
    eta0 = np.asarray(scenario.eta0 if eta0 is None else eta0, dtype=float).reshape(3)
    V0 = np.asarray(scenario.V0 if V0 is None else V0, dtype=float).reshape(3)
    js = scenario.joystick if joystick is None else joystick
    if mode is not Mode.HUMAN and not isinstance(scenario.controller, FtppcDesign):
        raise InvalidParameter("controller", getattr(scenario.controller, "name", "?"),
                               "certify supports the FTPPC design (usv_verify.model.controller.FtppcDesign)")
    saved = ctx.prec
    ctx.prec = prec
    t0 = time.perf_counter()
    loop = _Loop(scenario, mode, clock, blend, dt, ce, horizon, eta0, V0, js, order, naive)
    stop_status, message, undecided = None, "", {"count": 0, "first_time": None, "what": None}
    try:
        loop.run(trace_every)
    except Undecided as u:
        stop_status, message = CertStatus.UNDECIDED, f"undecided decision: {u.what}"
        undecided = {"count": 1, "first_time": loop.samples[-1][0] if loop.samples else 0.0, "what": u.what}
    except _Stop as s:
        stop_status, message = s.status, f"{s.status} at t = {loop.samples[-1][0]:.4f} s: {s.why}"
    finally:
        ctx.prec = saved
    seconds = time.perf_counter() - t0
    t_reached = loop.samples[-1][0] if loop.samples else 0.0
    lo, hi = loop.min_lo, loop.min_hi
    if hi < 0:
        status, certified = CertStatus.EXIT, True
    elif stop_status in (Status.BARRIER_BREACHED, Status.PRECONDITION_FAILED):
        status, certified = CertStatus.BARRIER, True
    elif stop_status == CertStatus.UNDECIDED:
        status, certified = CertStatus.UNDECIDED, False
    elif lo > 0:
        status, certified = CertStatus.INSIDE, True
    else:
        status, certified = CertStatus.UNDECIDED, False
        message = message or f"the margin interval [{lo:.3g}, {hi:.3g}] contains 0"
    return CertifyResult(
        scenario=name or scenario.name, mode=mode.value, clock=clock.value, blend=blend.value, dt=dt,
        control_every=ce, horizon=horizon, t_reached=t_reached, status=status, certified=certified,
        min_margin_lower=lo, min_margin_upper=hi, t_min_margin_upper=loop.t_min_hi,
        barrier_max_upper=loop.barrier_max,
        barrier_holds=(None if loop.barrier_max is None or stop_status == CertStatus.UNDECIDED
                       else stop_status is None and loop.barrier_max < 1),
        enclosure_width_max=loop.width_max,
        enclosure_width_final=loop.width_now, undecided_switch_decisions=undecided,
        handovers=loop.handovers, width_at_handovers=loop.width_at_handovers,
        method=("NAIVE interval hull propagation; " if naive else "") + METHOD.format(p=order, prec=prec), prec=prec, order=order, seconds=round(seconds, 3),
        message=message or ("stopped: " + stop_status if stop_status else "completed"),
        width_trace=loop.trace, samples=loop.samples)


def certify_witness(witness: dict, *, scenario=None, **kwargs) -> CertifyResult:
    """Certify an invariance witness (layout of :mod:`usv_verify.claims.invariance_claims`): its
    variant (mode, clock, blend, dt, control_every, with ``refine``), domain and case."""
    from usv_verify.analyses.adversaries import family_from_json
    from usv_verify.scenarios import PAPER_SCENARIOS

    sc = scenario if scenario is not None else PAPER_SCENARIOS[witness["scenario"]]
    var = witness.get("variant", {})
    refine = int(witness.get("refine", 1))
    case = witness["case"]
    family = family_from_json(case["family"])  # an adversary family and a unit point of its box
    cases = family.decode(sc, np.asarray(case["x"], dtype=float)[None])
    js, eta0, V0, horizon = cases.joystick, cases.eta0[0], cases.V0[0], family.horizon
    return certify_case(
        sc, mode=var.get("mode", "shared"), clock=var.get("clock", "restart"), blend=var.get("blend", "consistent"),
        dt=float(var.get("dt", 0.0025)) / refine, control_every=int(var.get("control_every", 1)) * refine,
        horizon=horizon, eta0=eta0, V0=V0, joystick=js,
        name=f"{sc.name} / {witness.get('claim_id', 'witness')}", **kwargs)


def float_containment(result: CertifyResult, scenario, *, joystick: Joystick | None = None, eta0=None, V0=None,
                      refine: int = 1, samples=None, slack: float = 0.0) -> dict[str, Any]:
    """Run the floating-point simulator (numpy engine) on the same case and check that its state at
    every control sample lies in the enclosure. ``refine`` divides the plant step (the controller
    period kept), so that RK4's own truncation error (the float run integrates with RK4, the
    enclosure holds the exact flow) shrinks by ``refine^4``. Returns the number of samples checked,
    the violations (time, component, distance outside the ball) and the largest distance of a float
    state from the ball's centre in units of its radius, and bounds on the float run's own error
    (``float_error_lower <= max |x_float - x_exact| <= float_error_upper`` over the samples and
    the six plant states, mixed units m, rad, m/s, rad/s). ``slack`` (absolute) widens every ball
    for the check: the float run carries its own rounding errors (about 1e-16 relative per
    operation), which at the start, where the enclosure is a point, exceed its radius."""
    from usv_verify.sim.simulator import SimOptions, simulate

    prob = scenario.problem(
        eta0=np.asarray(scenario.eta0 if eta0 is None else eta0, dtype=float),
        V0=np.asarray(scenario.V0 if V0 is None else V0, dtype=float),
        joystick=scenario.joystick if joystick is None else joystick)
    opts = SimOptions(t_final=result.horizon, dt=result.dt / refine, control_every=result.control_every * refine,
                      clock=result.clock, blend=result.blend, engine="numpy")
    res = simulate(prob, result.mode, opts)
    se = res.series
    samples = result.samples if samples is None else samples
    tmap = {round(float(t), 9): i for i, t in enumerate(se.t)}
    bad, checked, worst, err_hi, err_lo = [], 0, 0.0, 0.0, 0.0
    for t, X in samples:
        i = tmap.get(round(t, 9))
        if i is None:
            continue
        fl = list(se.eta[i, 0]) + list(se.V[i, 0])
        checked += 1
        for j in range(6):
            b = X[j]
            y = arb(float(fl[j]))
            r = float(b.rad())
            dist = abs(y - b.mid())
            if r > 0:
                worst = max(worst, float(dist.upper()) / r)
            err_hi = max(err_hi, _hi(dist + b.rad()))
            err_lo = max(err_lo, _lo(dist - b.rad()))
            if not arb(b.mid(), b.rad() + slack).contains(y):
                bad.append((t, j, float(dist.upper()) - r))
    return {"checked": checked, "violations": bad, "worst_in_radii": worst,
            "float_error_upper": err_hi, "float_error_lower": max(err_lo, 0.0)}
