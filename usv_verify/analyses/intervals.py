"""Ball arithmetic helpers for validated numerics (python-flint ``arb``).

* :class:`Dual` -- a first-order slope/derivative enclosure: a value ball and its gradient (an
  ``arb_mat`` row, or ``None`` for a constant). Evaluated with the value set to a box, the gradient
  encloses the derivative of the computed function at every point of the box (for ``abs`` the
  slope ``[-1, 1]`` across 0), which is what the mean-value form needs.
* Elementary functions that take an ``arb`` or a :class:`Dual` (:func:`tan`, :func:`atan`, ...),
  among them the two removable singularities of the controller, ``tan(x)/x`` and ``arctan(z)/z``,
  with rigorous enclosures on balls that contain 0.
* Three-valued comparisons of balls (:func:`certainly_lt` etc.): ``True``/``False`` when the ball
  decides, ``None`` when it straddles the threshold.
"""

from __future__ import annotations

import math

from flint import arb, arb_mat

__all__ = ["Dual", "Undecided", "tan", "atan", "tanh", "sin", "cos", "absval", "tan_over", "atan_over",
           "le3", "lt3", "value", "ball", "hull", "widen"]


class Undecided(Exception):
    """A decision (comparison) that the enclosure cannot make: the ball straddles the threshold."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


class Dual:
    """``value`` (arb) and ``grad`` (arb_mat 1 x n, or None: zero) of one quantity."""

    __slots__ = ("v", "g")

    def __init__(self, v, g=None) -> None:
        self.v = v
        self.g = g

    @staticmethod
    def variable(v, i: int, n: int) -> "Dual":
        g = arb_mat(1, n)
        g[0, i] = 1
        return Dual(v, g)

    def __add__(self, o):
        if isinstance(o, Dual):
            sg, og = self.g, o.g
            return Dual(self.v + o.v, og if sg is None else (sg if og is None else sg + og))
        return Dual(self.v + o, self.g)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Dual):
            sg, og = self.g, o.g
            return Dual(self.v - o.v, (None if og is None else -og) if sg is None else (sg if og is None else sg - og))
        return Dual(self.v - o, self.g)

    def __rsub__(self, o):
        return Dual(o - self.v, None if self.g is None else -self.g)

    def __neg__(self):
        return Dual(-self.v, None if self.g is None else -self.g)

    def __mul__(self, o):
        if isinstance(o, Dual):
            a, b, sg, og = self.v, o.v, self.g, o.g
            if sg is None:
                g = None if og is None else og * a
            elif og is None:
                g = sg * b
            else:
                g = sg * b + og * a
            return Dual(a * b, g)
        return Dual(self.v * o, None if self.g is None else self.g * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            q = self.v / o.v
            if o.g is None:
                return Dual(q, None if self.g is None else self.g * (1 / o.v))
            num = -(o.g * q) if self.g is None else self.g - o.g * q
            return Dual(q, num * (1 / o.v))
        inv = 1 / o
        return Dual(self.v * inv, None if self.g is None else self.g * inv)

    def __rtruediv__(self, o):
        q = o / self.v
        return Dual(q, None if self.g is None else self.g * (-q / self.v))

    def __repr__(self) -> str:
        return f"Dual({self.v}, {self.g})"


def value(x):
    """The value ball of an arb or a Dual."""
    return x.v if isinstance(x, Dual) else x


def _unary(x, f, df):
    if isinstance(x, Dual):
        v = x.v
        return Dual(f(v), None if x.g is None else x.g * df(v))
    return f(x)


def _sec2(v):
    t = v.tan()
    return 1 + t * t


def _sech2(v):
    t = v.tanh()
    return 1 - t * t


def tan(x):
    return _unary(x, lambda v: v.tan(), _sec2)


def atan(x):
    return _unary(x, lambda v: v.atan(), lambda v: 1 / (1 + v * v))


def tanh(x):
    return _unary(x, lambda v: v.tanh(), _sech2)


def sin(x):
    return _unary(x, lambda v: v.sin(), lambda v: v.cos())


def cos(x):
    return _unary(x, lambda v: v.cos(), lambda v: -v.sin())


def _abs_slope(v):
    if v > 0:
        return arb(1)
    if v < 0:
        return arb(-1)
    return arb(0, 1)  # the slope of |.| between two points of a ball that contains 0


def absval(x):
    return _unary(x, lambda v: abs(v), _abs_slope)


def _tan_over_value(v):
    """``tan(v)/v`` (1 at 0): for ``|v| < 0.1`` the series ``sum a_k v^2k`` to ``_SERIES_TERMS``
    terms plus its tail (see :func:`_tan_over_deriv`), tight on wide balls near 0; elsewhere
    ``sinc(v)/cos(v)``."""
    global _TAN_A
    if abs(v) < arb(_SMALL):
        if _TAN_A is None:
            _TAN_A = [arb(a) for a in _tan_coeffs(_SERIES_TERMS + 1)]
        v2 = v * v
        acc, pw = arb(0), arb(1)
        for k in range(_SERIES_TERMS + 1):
            acc = acc + _TAN_A[k] * pw
            pw = pw * v2
        K = _SERIES_TERMS + 1
        tail = arb(3.3) * (2 / arb.pi()) ** (2 * K + 2) * abs(pw) * 2
        return acc + arb(0, 1) * tail
    return v.sinc() / v.cos()


_SERIES_TERMS = 12
_SMALL = 0.1  # below: series (tight on wide balls near 0); above: the direct formulas


def _tan_coeffs(K: int):
    """``a_k``, ``tan(x)/x = sum_k a_k x^2k`` (``a_k = 2^2n (2^2n - 1) |B_2n| / (2n)!``, ``n = k + 1``),
    as exact rationals: the derivative series below uses ``2k a_k``."""
    from flint import fmpq

    out = []
    for k in range(K + 1):
        n = k + 1
        out.append(fmpq(2 ** (2 * n) * (2 ** (2 * n) - 1)) * abs(fmpq.bernoulli(2 * n)) / math.factorial(2 * n))
    return out


_TAN_A = None


def _tan_over_deriv(v):
    """``d/dv tan(v)/v = v sum_{k>=1} 2k a_k v^(2k-2)``. For ``|v| < 0.1`` the series to
    ``_SERIES_TERMS`` terms plus its tail (``a_k <= 3.3 (2/pi)^(2k+2)`` since ``zeta(2n) <= zeta(2)``;
    the tail is below twice its first term); elsewhere ``(v sec^2 v - tan v)/v^2``."""
    global _TAN_A
    if abs(v) < arb(_SMALL):
        if _TAN_A is None:
            _TAN_A = [arb(a) for a in _tan_coeffs(_SERIES_TERMS + 1)]
        v2 = v * v
        acc, pw = arb(0), arb(1)
        for k in range(1, _SERIES_TERMS + 1):
            acc = acc + 2 * k * _TAN_A[k] * pw
            pw = pw * v2
        K = _SERIES_TERMS + 1
        tail = 2 * K * arb(3.3) * (2 / arb.pi()) ** (2 * K + 2) * abs(pw) * 2
        return v * (acc + arb(0, 1) * tail)
    t = v.tan()
    return (v * (1 + t * t) - t) / (v * v)


def tan_over(x):
    """``tan(x)/x``, the limit 1 at 0 (the limit-stable form of the controller's guarded terms)."""
    return _unary(x, _tan_over_value, _tan_over_deriv)


def _atan_over_value(v):
    """``arctan(z)/z`` (1 at 0): for ``|z| < 0.1`` the alternating series ``sum (-1)^k z^2k/(2k + 1)``
    to ``_SERIES_TERMS`` terms with the remainder between 0 and the next term; elsewhere direct."""
    if abs(v) < arb(_SMALL):
        z2 = v * v
        acc, pw = arb(0), arb(1)
        for k in range(_SERIES_TERMS):
            acc = acc + (pw if k % 2 == 0 else -pw) / (2 * k + 1)
            pw = pw * z2
        nxt = pw / (2 * _SERIES_TERMS + 1)
        sign = 1 if _SERIES_TERMS % 2 == 0 else -1
        return acc + sign * (arb(0, 1) + 1) * (nxt / 2)
    return v.atan() / v


def _atan_over_deriv(v):
    """``d/dz arctan(z)/z = z sum_{k>=1} (-1)^k 2k/(2k + 1) z^(2k-2)`` for ``|z| < 0.1`` (alternating,
    decreasing: the remainder lies between 0 and the next term); elsewhere
    ``(z/(1 + z^2) - arctan z)/z^2``."""
    if abs(v) < arb(_SMALL):
        z2 = v * v
        acc, pw = arb(0), arb(1)
        for k in range(1, _SERIES_TERMS + 1):
            term = arb(2 * k) / (2 * k + 1) * pw
            acc = acc + (term if k % 2 == 0 else -term)
            pw = pw * z2
        K = _SERIES_TERMS + 1
        nxt = arb(2 * K) / (2 * K + 1) * pw
        sign = 1 if K % 2 == 0 else -1
        return v * (acc + sign * (arb(0, 1) + 1) * (nxt / 2))
    return (v / (1 + v * v) - v.atan()) / (v * v)


def atan_over(x):
    return _unary(x, _atan_over_value, _atan_over_deriv)


def lt3(a, b):
    """``a < b``: True/False when the balls decide, None when they overlap the threshold."""
    a, b = value(a), value(b)
    if a < b:
        return True
    if a >= b:
        return False
    return None


def le3(a, b):
    """``a <= b``, three-valued like :func:`lt3`."""
    a, b = value(a), value(b)
    if a <= b:
        return True
    if a > b:
        return False
    return None


def ball(lo, hi):
    """The smallest ball containing ``[lo, hi]`` (arbs or floats)."""
    return arb(lo).union(arb(hi))


def hull(a, b):
    return a.union(b)


def widen(x, factor: float = 1.0, extra: float = 0.0):
    """``x`` with its radius times ``1 + factor`` plus ``extra`` (absolute)."""
    return arb(x.mid(), x.rad() * (1 + factor) + extra)
