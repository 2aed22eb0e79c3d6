"""Delays in one channel of the FTPPC loop: the Pade approximation (continuous) and whole samples (sampled).

The closed loop of a cut channel with a delay in it is what the eigenvalue
cross-check (:mod:`usv_verify.analyses.margins.crosscheck`) confronts the delay
margin with.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg as sla

from usv_verify.errors import InvalidParameter

from .loops import ChannelLoop, _ct

__all__ = ["PADE_ORDER", "pade_delay"]

#: order of the Pade approximation of a delay (phase error < 1e-10 rad up to w tau = pi)
PADE_ORDER = 8


def pade_delay(tau: float, order: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space ``(A, B, C, D)`` of the ``[order/order]`` Pade approximation of ``exp(-s tau)``.

    Built for unit delay (``control.pade(1, order)``) and time-scaled
    (``A/tau``, ``B/tau``) so that the coefficients stay well conditioned.
    """
    if not tau > 0:
        raise InvalidParameter("tau", tau, "must be > 0 (s)")
    A, B, C, D = _unit_pade(int(order))
    return A / tau, B / tau, C.copy(), D.copy()


@functools.lru_cache(maxsize=None)
def _unit_pade(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The balanced realization of the unit-delay Pade approximation (read-only; computed once per order:
    the eigenvalue cross-checks ask for thousands of delays)."""
    num, den = _ct().pade(1.0, order)
    A, B, C, D = (np.asarray(m, dtype=float) for m in _ct().ssdata(_ct().tf2ss(num, den)))
    # diagonal similarity that balances the companion form (its entries span 1 .. 5e8 for order 8)
    _, (scale, perm) = sla.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * (1.0 / scale)[:, None] * scale[None, :], B / scale[:, None], C * scale[None, :]
    for m in (A, B, C, D):
        m.setflags(write=False)
    return A, B, C, D


def _with_delay_continuous(ch: ChannelLoop, tau: float, order: int = PADE_ORDER) -> np.ndarray:
    """Closed loop of channel ``ch`` with the delay ``tau`` (Pade) in the cut channel."""
    Ad, Bd, Cd, Dd = pade_delay(tau, order)
    b, c = ch.b[:, None], ch.c[None, :]
    return np.block([[ch.A - b @ (Dd @ c), -b @ Cd], [Bd @ c, Ad]])


def _with_delay_samples(ch: ChannelLoop, n: int) -> np.ndarray:
    """Closed loop of a sampled channel with an exact delay of ``n`` samples in the cut channel."""
    if n == 0:
        return ch.closed_loop()
    S = np.eye(n, k=-1)  # shift register: d[0] <- y, d[j] <- d[j-1]; the plant sees u = -d[n-1]
    top = np.hstack([ch.A, -np.outer(ch.b, np.eye(n)[-1])])
    bottom = np.hstack([np.outer(np.eye(n)[0], ch.c), S])
    return np.vstack([top, bottom])
