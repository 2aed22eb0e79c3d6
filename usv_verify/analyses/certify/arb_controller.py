"""The FTPPC law (eq. 7 envelopes, eq. 21-37) of :class:`~usv_verify.model.controller.FtppcDesign` in arb balls.

:class:`_Ctrl` evaluates ``FtppcDesign.output`` in exact real arithmetic
enclosed by arb: the envelopes (:class:`_Env`), the funnel and barrier
decisions (``|e|/psi < 1``, ``|z| < k``: undecidable on a ball that straddles
them, :class:`~usv_verify.analyses.intervals.Undecided`), the virtual control
and the filter, ``tau`` and the adaptation law.
"""

from __future__ import annotations

from flint import arb

from usv_verify.analyses.intervals import (
    Undecided, absval, atan, atan_over, cos, le3, lt3, sin, tan, tan_over, tanh, value,
)
from usv_verify.errors import InvalidParameter
from usv_verify.model.controller import TermForm
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope

from .arb_plant import _Plant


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

