"""The certified sampled-data loop: one closed-loop run of eq. 2, 20, 46-48 and the FTPPC law, enclosed.

:class:`_Loop` mirrors ``_NumpyLoop`` of :mod:`usv_verify.sim.simulator` phase
by phase -- the human's lever, the switch (eq. 20, 47-48) on the state
enclosure in three-valued logic, engagement, the controller
(:mod:`.arb_controller`), the blend (eq. 46), the plant steps (:mod:`.arb_plant`:
a Picard-Lindelof a-priori box and a Taylor series with its Lagrange remainder)
-- keeps the state as ``c + B s`` (Lohner's QR method, :meth:`_Loop.lohner`) and
bounds every face's margin over continuous time (:meth:`_Loop.note_step`). A
decision a ball cannot make raises :class:`~usv_verify.analyses.intervals.Undecided`;
a run that stops as the sampled one would raises :class:`_Stop`.
"""

from __future__ import annotations

import math

import numpy as np
from flint import arb, arb_mat

from usv_verify.analyses.intervals import Dual, Undecided, cos, le3, lt3, sin, value
from usv_verify.errors import coerce_enum
from usv_verify.model.human import JoystickKind
from usv_verify.model.shared import BlendLaw, DangerousReading
from usv_verify.sim.types import ClockMode, Mode, Status

from .arb_controller import _Ctrl, _wrap
from .arb_plant import _Dist, _horner, _ipow, _Plant, _taylor

N_FULL = 21  # eta 3, V 3, alpha_c 3, kappa_hat 3, Mhat' 9


def _lo(x) -> float:
    """A float <= every point of the ball ``x``."""
    v = float(x.lower())
    return math.nextafter(v, -math.inf) if arb(v) > x.lower() else v


def _hi(x) -> float:
    v = float(x.upper())
    return math.nextafter(v, math.inf) if arb(v) < x.upper() else v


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

    def run(self, trace_every: int, until_exit: bool = False) -> bool:
        """Propagate to the horizon; with ``until_exit``, stop at the first control sample whose whole
        margin interval is below 0 (the exit is proved there). True when it stopped so, early."""
        n, k = 0, 0
        while True:
            n_plant = min(self.ce, self.n_steps - n)
            self.sample(n, n_plant)
            if k % trace_every == 0:
                self.trace.append([n * self.dt, self.width_now])
            k += 1
            if until_exit and self.min_hi < 0 and n_plant > 0:
                return True
            if n_plant == 0:
                return False
            n += n_plant
            if n_plant < self.ce:  # the horizon ends inside a period: no control sample there
                self.note_sample(n * self.dt, self.hull())
                return False


class _Stop(Exception):
    """The certified run stopped as the sampled one would: a :class:`Status` (barrier or precondition)."""

    def __init__(self, status: Status, why: str) -> None:
        super().__init__(why)
        self.status, self.why = coerce_enum(Status, "status", status), why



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

