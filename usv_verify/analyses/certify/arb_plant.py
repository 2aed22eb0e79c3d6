"""The plant of eq. 2 in validated numerics: its right-hand side, Taylor series and disturbance, in arb balls.

:class:`_Plant` holds CyberShip II's parameters as arb balls (the inverse of
``M`` exact); :func:`_taylor` gives the Taylor coefficients of eq. 2's solution
through a state with the input held (the ODE's recursion by automatic
differentiation, generic in the number type: arb or
:class:`~usv_verify.analyses.intervals.Dual`); :class:`_Dist` the disturbance
``d(t) = constant + amplitude sin(omega t + phase)`` and its Taylor coefficients.
"""

from __future__ import annotations

import numpy as np
from flint import arb

from usv_verify.analyses.intervals import cos, sin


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

