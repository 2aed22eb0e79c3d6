"""The nonlinear filter with adaptive gain of eq. 21-22 (dynamic surface control).

Per degree of freedom, with ``omega = alpha_c - alpha`` (boundary-layer error)::

    alpha_c_dot = -(1/tau_f + 1/2) omega - kappa_hat tanh(kappa_hat omega / m)   (eq. 21 / tau_f)
    kappa_hat_dot = b |omega| - b_bar kappa_hat                                  (eq. 22)

Eq. 21 is printed multiplied through by ``tau_f``; the form above is the same
equation divided by ``tau_f`` and is exactly the ``+alpha_c_dot`` that the
last line of eq. 36 and the extra terms of eq. 33 cancel (``lambda_hat`` there
is ``kappa_hat``). Proposition 1 (``kappa_hat >= 0``) holds because
``kappa_hat_dot >= -b_bar kappa_hat``, so ``kappa_hat(t) >= kappa_hat(0)
exp(-b_bar t)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usv_verify import _validate as v

__all__ = ["FilterParams", "PAPER_FILTER", "filter_derivatives", "TANH_BOUND"]

#: max over x of |x| - x tanh(x/m), divided by m (eq. 35/38 print 0.2785 m).
TANH_BOUND = 0.2785


@dataclass(frozen=True, kw_only=True)
class FilterParams:
    """Design parameters of eq. 21-22 (section IV: tau = 5, m = 3, b = 5, b_bar = 7).

    ``tau_f`` (s), ``m`` (units of omega, m/s), ``b`` and ``b_bar`` (1/s),
    ``kappa0`` the initial estimate ``kappa_hat(0) >= 0``.
    """

    tau_f: float = 5.0
    m: float = 3.0
    b: float = 5.0
    b_bar: float = 7.0
    kappa0: float = 0.0

    def __post_init__(self) -> None:
        for key in ("tau_f", "m", "b", "b_bar"):
            object.__setattr__(self, key, v.positive(key, getattr(self, key)))
        object.__setattr__(self, "kappa0", v.nonnegative("kappa0", self.kappa0))


PAPER_FILTER = FilterParams()


def filter_derivatives(omega, kappa_hat, params: FilterParams) -> tuple[np.ndarray, np.ndarray]:
    """``(alpha_c_dot, kappa_hat_dot)`` of eq. 21-22, elementwise."""
    alpha_c_dot = -(1.0 / params.tau_f + 0.5) * omega - kappa_hat * np.tanh(
        kappa_hat * omega / params.m
    )
    kappa_dot = params.b * np.abs(omega) - params.b_bar * kappa_hat
    return alpha_c_dot, kappa_dot
