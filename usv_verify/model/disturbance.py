"""Additive generalized disturbance ``d(t)`` on the plant (force, force, moment).

Eq. 2 of the paper has no disturbance term, although its abstract stresses
wind, waves and currents. The plant takes ``M V_dot + C V + D V = tau + d(t)``
with ``d`` in the body frame::

    d(t) = constant + amplitude * sin(omega t + phase)

(a steady current/wind load plus a first-order wave-like load); zero by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usv_verify import _validate as v

__all__ = ["Disturbance", "NO_DISTURBANCE"]


@dataclass(frozen=True, kw_only=True)
class Disturbance:
    """Units: ``constant``, ``amplitude`` (N, N, N m); ``omega`` (rad/s); ``phase`` (rad)."""

    constant: np.ndarray = field(default_factory=lambda: np.zeros(3))
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "constant", v.finite_array("constant", self.constant, (3,)))
        object.__setattr__(self, "amplitude", v.finite_array("amplitude", self.amplitude, (3,)))
        object.__setattr__(self, "omega", v.nonnegative("omega", self.omega))
        object.__setattr__(self, "phase", v.finite("phase", self.phase))

    @property
    def is_zero(self) -> bool:
        return not (np.any(self.constant) or np.any(self.amplitude))

    def evaluate(self, t: float) -> np.ndarray:
        """``d(t)``, shape (3,)."""
        return self.constant + self.amplitude * np.sin(self.omega * t + self.phase)


NO_DISTURBANCE = Disturbance()
