"""Performance envelopes (eq. 7) and the arctan error transformation (eq. 9-10, 15-16).

Two envelopes share one small interface, so the same controller runs inside
either funnel:

* :class:`FixedTimeEnvelope` -- the paper's fixed-time performance function
  ``psi(t) = (psi0**a - a*lam*t)**(1/a) + psi_inf`` for ``t <= T`` and
  ``psi_inf`` afterwards, with ``a = p/d`` and settling time
  ``T = psi0**a / (a*lam)`` (eq. 7, Definition 1).
* :class:`ExponentialEnvelope` -- the classic prescribed-performance funnel
  ``rho(t) = (rho0 - rho_inf) exp(-l t) + rho_inf`` of Bechlioulis and
  Rovithakis (IEEE TAC 2008), the stand-in for the paper's "PPC [18]".

Both accept an optional per-element ``psi0`` override so that a batch of
scenarios can restart its envelope at a handover with its own initial width
(see ``docs/interpretations.md``, "envelope clock at handover").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter

__all__ = [
    "FixedTimeEnvelope",
    "ExponentialEnvelope",
    "Envelope",
    "Psi",
    "dPsi",
    "e_from_eps",
    "eps_from_e",
    "eps_from_e_masked",
    "xi_of",
    "phi_of",
    "PAPER_ENVELOPE",
]


def _as_time(t) -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if np.any(np.isnan(arr)):
        raise InvalidParameter("t", t, "times must not be NaN")
    if np.any(arr < 0):
        raise InvalidParameter("t", t, "times must be >= 0 (the envelope starts at t = 0)")
    return arr


@dataclass(frozen=True, kw_only=True)
class FixedTimeEnvelope:
    """Fixed-time performance function of eq. 7.

    Parameters
    ----------
    psi0 : float
        ``psi_{i,0} > 0``; the initial width is ``psi0 + psi_inf`` (error units:
        m for position, rad for heading, m/s or rad/s for velocity errors).
    psi_inf : float
        Steady-state width ``psi_{T_i} > 0`` reached at the settling time.
    lam : float
        Rate ``lambda_i > 0`` (units of psi**a per second).
    p, d : int
        Exponent ``a = p/d`` with integers ``d >= p > 0`` and ``p`` odd. The
        paper's sentence ("odd numbers and integers, respectively") is read as
        "p odd, d integer", the only reading its own p = 5, d = 6 satisfies.
    """

    psi0: float
    psi_inf: float
    lam: float
    p: int
    d: int
    a: float = field(init=False, repr=False)
    settling_time: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "psi0", v.positive("psi0", self.psi0))
        object.__setattr__(self, "psi_inf", v.positive("psi_inf", self.psi_inf))
        object.__setattr__(self, "lam", v.positive("lam", self.lam))
        for name in ("p", "d"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
                raise InvalidParameter(name, val, "must be an integer")
        if not self.p > 0:
            raise InvalidParameter("p", self.p, "must be an integer > 0")
        if self.p % 2 != 1:
            raise InvalidParameter("p", self.p, "must be odd (eq. 7: a = p/d with p odd)")
        if not self.d >= self.p:
            raise InvalidParameter("d", self.d, f"must be an integer >= p = {self.p}")
        a = self.p / self.d
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "settling_time", self.psi0**a / (a * self.lam))

    @property
    def initial_value(self) -> float:
        """``psi(0) = psi0 + psi_inf``."""
        return self.psi0 + self.psi_inf

    def settling_time_for(self, psi0) -> np.ndarray:
        """Settling time ``psi0**a / (a lam)`` for (an array of) other ``psi0``."""
        return np.asarray(psi0, dtype=float) ** self.a / (self.a * self.lam)

    def _base(self, t: np.ndarray, psi0) -> tuple[np.ndarray, np.ndarray]:
        """``max(psi0^a - a lam t, 0)`` and ``t < T`` (the same as ``base > 0``)."""
        p0 = self.psi0 if psi0 is None else np.asarray(psi0, dtype=float)
        base = p0**self.a - self.a * self.lam * t
        before = base > 0.0
        return np.where(before, base, 0.0), before

    def value(self, t, psi0=None) -> np.ndarray:
        """``psi(t)``; ``psi0`` (optional) broadcasts against ``t``."""
        t = _as_time(t)
        base, before = self._base(t, psi0)
        return np.where(before, base ** (1.0 / self.a), 0.0) + self.psi_inf

    def rate(self, t, psi0=None) -> np.ndarray:
        """``d psi/dt = -lam (psi - psi_inf)**(1-a)`` before T, 0 from T on."""
        return self.value_rate(_as_time(t), psi0)[1]

    def value_rate(self, t: np.ndarray, psi0=None) -> tuple[np.ndarray, np.ndarray]:
        """``(psi(t), psi_dot(t))`` in one pass, for ``t >= 0`` (not re-validated)."""
        base, before = self._base(t, psi0)
        with np.errstate(divide="ignore", invalid="ignore"):
            # base^(1/a) = base * base^((1-a)/a): one power instead of two
            r = np.where(before, base ** ((1.0 - self.a) / self.a), 0.0)
        return base * r + self.psi_inf, -self.lam * r

    def initial_psi0_for(self, width) -> np.ndarray:
        """The ``psi0`` whose initial width ``psi0 + psi_inf`` equals ``width``."""
        return np.asarray(width, dtype=float) - self.psi_inf


@dataclass(frozen=True, kw_only=True)
class ExponentialEnvelope:
    """Classic exponential PPC funnel ``(rho0 - rho_inf) e^{-l t} + rho_inf``.

    ``psi0`` here is the decaying part ``rho0 - rho_inf`` so that the initial
    width is ``psi0 + psi_inf`` exactly as for :class:`FixedTimeEnvelope`.
    ``settling_time`` is the time the decaying part needs to fall below
    ``psi_inf`` (the funnel is within twice its final width).
    """

    psi0: float
    psi_inf: float
    rate_l: float
    settling_time: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "psi0", v.positive("psi0", self.psi0))
        object.__setattr__(self, "psi_inf", v.positive("psi_inf", self.psi_inf))
        object.__setattr__(self, "rate_l", v.positive("rate_l", self.rate_l))
        object.__setattr__(
            self, "settling_time", max(0.0, math.log(self.psi0 / self.psi_inf) / self.rate_l)
        )

    @property
    def initial_value(self) -> float:
        return self.psi0 + self.psi_inf

    def value(self, t, psi0=None) -> np.ndarray:
        t = _as_time(t)
        p0 = self.psi0 if psi0 is None else np.asarray(psi0, dtype=float)
        return p0 * np.exp(-self.rate_l * t) + self.psi_inf

    def rate(self, t, psi0=None) -> np.ndarray:
        return self.value_rate(_as_time(t), psi0)[1]

    def value_rate(self, t: np.ndarray, psi0=None) -> tuple[np.ndarray, np.ndarray]:
        """``(rho(t), rho_dot(t))`` in one pass, for ``t >= 0`` (not re-validated)."""
        p0 = self.psi0 if psi0 is None else np.asarray(psi0, dtype=float)
        decay = p0 * np.exp(-self.rate_l * t)
        return decay + self.psi_inf, -self.rate_l * decay

    def initial_psi0_for(self, width) -> np.ndarray:
        return np.asarray(width, dtype=float) - self.psi_inf


Envelope = FixedTimeEnvelope | ExponentialEnvelope

#: Section IV of the paper: psi0 = 5, psi_T = 0.02, lambda = 0.5, p = 5, d = 6.
PAPER_ENVELOPE = FixedTimeEnvelope(psi0=5.0, psi_inf=0.02, lam=0.5, p=5, d=6)


# --- error transformation, eq. 9-10 and 15-16 -------------------------------------


def Psi(eps):
    """ETF of eq. 9: ``Psi(eps) = (2/pi) arctan(eps)``, smooth, in (-1, 1)."""
    return (2.0 / np.pi) * np.arctan(eps)


def dPsi(eps):
    """``dPsi/deps = (2/pi) / (1 + eps**2)``."""
    eps = np.asarray(eps, dtype=float)
    return (2.0 / np.pi) / (1.0 + eps * eps)


def e_from_eps(eps, psi):
    """Eq. 10: ``e = psi Psi(eps)``."""
    return np.asarray(psi, dtype=float) * Psi(eps)


def eps_from_e_masked(e, psi) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of eq. 10, ``eps = tan(pi e / (2 psi))``, with its domain mask.

    Returns ``(eps, inside)``. Where ``|e| >= psi`` (outside the funnel) the
    transformation is undefined: ``inside`` is False there and ``eps`` is NaN,
    so a caller cannot use it by accident.
    """
    e = np.asarray(e, dtype=float)
    psi = np.asarray(psi, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = e / psi
        inside = np.abs(ratio) < 1.0
        eps = np.where(inside, np.tan(0.5 * np.pi * np.where(inside, ratio, 0.0)), np.nan)
    return eps, inside


def eps_from_e(e, psi) -> np.ndarray:
    """``eps = tan(pi e / (2 psi))`` (Remark 2); raises outside the funnel."""
    eps, inside = eps_from_e_masked(e, psi)
    if not np.all(inside):
        bad = np.broadcast_to(np.asarray(e, dtype=float), inside.shape)[~inside] if inside.ndim else e
        raise InvalidParameter("e", bad, "the transformation needs |e| < psi (inside the funnel)")
    return eps


def xi_of(eps, psi):
    """``xi = 1/(psi dPsi/deps) = pi (1 + eps**2) / (2 psi)`` (after eq. 15)."""
    eps = np.asarray(eps, dtype=float)
    return np.pi * (1.0 + eps * eps) / (2.0 * np.asarray(psi, dtype=float))


def phi_of(eps, psi, psi_dot):
    """``phi = -psi_dot Psi / (psi dPsi/deps) = -(psi_dot/psi)(1 + eps**2) arctan(eps)``."""
    eps = np.asarray(eps, dtype=float)
    return -(np.asarray(psi_dot, dtype=float) / np.asarray(psi, dtype=float)) * (
        1.0 + eps * eps
    ) * np.arctan(eps)
