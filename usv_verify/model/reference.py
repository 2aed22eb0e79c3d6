"""Desired trajectories ``eta_d(t)`` (Assumption 2: bounded, with bounded derivative).

The paper gives no equations for its references ("a straight-line trajectory"
for Fig. 3, "a non-straight line trajectory" for Fig. 4). One analytic family
covers both, batched over scenarios, per component ``i`` of ``(x, y, phi)``::

    eta_d_i(t) = c0_i + c1_i t + A_i sin(w_i t + p_i)

A straight line has ``A = 0``; a curve has ``A != 0``. The heading reference is
a separate component, not forced to the path tangent: the vessel is fully
actuated (the paper itself calls it an "omnidirectional mobile robot" in
section IV), and the sets bound ``|phi| <= 1.57``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter

__all__ = ["Reference"]


@dataclass(frozen=True, kw_only=True)
class Reference:
    """``eta_d(t) = c0 + c1 t + A sin(w t + phase)``, each array shape (B, 3) or (3,).

    Units: ``c0`` (m, m, rad); ``c1`` (m/s, m/s, rad/s); ``A`` like ``c0``;
    ``w`` (rad/s); ``phase`` (rad).
    """

    c0: np.ndarray
    c1: np.ndarray = field(default_factory=lambda: np.zeros(3))
    A: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        arrays = {}
        for key in ("c0", "c1", "A", "w", "phase"):
            arr = np.asarray(getattr(self, key), dtype=float)
            if arr.ndim == 1:
                arr = arr[None, :]
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise InvalidParameter(key, getattr(self, key), "must have shape (3,) or (B, 3)")
            arrays[key] = arr
        try:
            shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
        except ValueError as err:
            raise InvalidParameter(
                "Reference", {k: a.shape for k, a in arrays.items()}, "batch sizes must agree"
            ) from err
        for key, arr in arrays.items():
            object.__setattr__(self, key, v.finite_array(key, np.broadcast_to(arr, shape)))

    @property
    def batch(self) -> int:
        return self.c0.shape[0]

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(eta_d(t), eta_d_dot(t))``, each (B, 3)."""
        arg = self.w * t + self.phase
        return (
            self.c0 + self.c1 * t + self.A * np.sin(arg),
            self.c1 + self.A * self.w * np.cos(arg),
        )

    def take(self, rows) -> "Reference":
        """The sub-batch ``rows`` (index array or slice)."""
        return Reference(**{k: getattr(self, k)[rows] for k in ("c0", "c1", "A", "w", "phase")})

    @staticmethod
    def line(start, heading: float, speed: float) -> "Reference":
        """Straight line from ``start = (x, y)`` along ``heading`` (rad) at ``speed`` (m/s),
        with the heading reference equal to the path direction."""
        x0, y0 = (v.finite("start", s) for s in start)
        h = v.finite("heading", heading)
        s = v.finite("speed", speed)
        return Reference(c0=[x0, y0, h], c1=[s * np.cos(h), s * np.sin(h), 0.0])
