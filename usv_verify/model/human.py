"""Human operator models: joystick signals ``u_h`` in [-1, 1]^3 and their force gain.

Section IV of the paper: ``u_h1 = +-1`` is the lever's rightmost/leftmost
position, ``u_h2 = +-1`` uppermost/lowermost, ``u_h3 = +-1`` the maximum
counter-clockwise/clockwise twist. The paper gives no gain from lever to
generalized force. We map the lever to body-frame (surge force, sway force,
yaw moment) with :data:`DEFAULT_GAIN` = (1.0 N, 1.0 N, 0.3 N m): well within
what CyberShip II's thrusters deliver (about 2 N surge, 1.5 N sway, 1.5 N m
yaw, see ``docs/interpretations.md``), and enough to push the 1:70 model out of
the paper's metre-scale sets within seconds.

Every model is batched: it evaluates to (B, 3) lever positions at a scalar
time, clipped to [-1, 1]. Models are frozen and data-only, so a joystick
sequence can be written to a JSON witness and replayed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter

__all__ = [
    "DEFAULT_GAIN",
    "JoystickKind",
    "Joystick",
    "joystick_force",
]

#: lever -> (surge N, sway N, yaw N m); the paper gives none (see module docstring)
DEFAULT_GAIN = np.array([1.0, 1.0, 0.3])


class JoystickKind(str, enum.Enum):
    CONSTANT = "constant"
    STEP = "step"
    RAMP = "ramp"
    SINUSOID = "sinusoid"
    PIECEWISE = "piecewise"


def _lever(name: str, value, batch_ok: bool = True) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[-1] != 3:
        raise InvalidParameter(name, value, "must have shape (3,) or (B, 3)")
    arr = v.finite_array(name, arr)
    if np.any(np.abs(arr) > 1.0):
        raise InvalidParameter(name, value, "joystick positions must lie in [-1, 1]")
    return arr


@dataclass(frozen=True, kw_only=True)
class Joystick:
    """One joystick signal model, batched over B scenarios.

    ``kind``:

    * ``constant``: ``level`` (B, 3) for all t.
    * ``step``: ``level`` before ``t_switch``, ``level2`` from ``t_switch`` on.
    * ``ramp``: linear from ``level`` at ``t_start`` to ``level2`` at ``t_switch``, held after.
    * ``sinusoid``: ``level + amplitude sin(omega t + phase)``, clipped to [-1, 1].
    * ``piecewise``: ``values`` (B, K, 3) held on ``[times[k], times[k+1])``,
      ``times`` (K,) increasing from 0 (s).
    """

    kind: JoystickKind
    level: np.ndarray = field(default_factory=lambda: np.zeros(3))
    level2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t_start: float = 0.0
    t_switch: float = 0.0
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: float = 0.0
    phase: float = 0.0
    times: np.ndarray = field(default_factory=lambda: np.zeros(1))
    values: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 3)))

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", JoystickKind(self.kind))
        except ValueError as err:
            raise InvalidParameter(
                "kind", self.kind, f"must be one of {[k.value for k in JoystickKind]}"
            ) from err
        object.__setattr__(self, "level", _lever("level", self.level))
        object.__setattr__(self, "level2", _lever("level2", self.level2))
        amp = v.finite_array("amplitude", np.atleast_2d(np.asarray(self.amplitude, dtype=float)))
        object.__setattr__(self, "amplitude", amp)
        for key in ("t_start", "t_switch", "omega", "phase"):
            object.__setattr__(self, key, v.finite(key, getattr(self, key)))
        if self.kind is JoystickKind.RAMP and not self.t_switch > self.t_start:
            raise InvalidParameter("t_switch", self.t_switch, f"must be > t_start = {self.t_start}")
        times = v.finite_array("times", np.atleast_1d(np.asarray(self.times, dtype=float)))
        values = np.asarray(self.values, dtype=float)
        if values.ndim == 2:
            values = values[None]
        if self.kind is JoystickKind.PIECEWISE:
            if times.ndim != 1 or times[0] != 0.0 or np.any(np.diff(times) <= 0):
                raise InvalidParameter("times", times.tolist(), "must start at 0 and increase strictly")
            if values.ndim != 3 or values.shape[1:] != (times.size, 3):
                raise InvalidParameter(
                    "values", values.shape, f"must have shape (B, {times.size}, 3) or ({times.size}, 3)"
                )
            if not np.all(np.isfinite(values)) or np.any(np.abs(values) > 1.0):
                raise InvalidParameter("values", values.tolist(), "must be finite and lie in [-1, 1]")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    @property
    def batch(self) -> int:
        if self.kind is JoystickKind.PIECEWISE:
            return self.values.shape[0]
        return max(self.level.shape[0], self.level2.shape[0], self.amplitude.shape[0])

    def evaluate(self, t: float) -> np.ndarray:
        """Lever positions at time ``t`` (s), shape (B, 3), in [-1, 1]."""
        return self.evaluate_at(np.array([t], dtype=float))[0]

    def evaluate_at(self, times) -> np.ndarray:
        """Lever positions at many times at once: ``times`` (N,) s, result (N, B, 3), in [-1, 1]."""
        ts = np.asarray(times, dtype=float).reshape(-1)
        tt = ts[:, None, None]
        k = self.kind
        if k is JoystickKind.CONSTANT:
            out = np.broadcast_to(self.level, (ts.size,) + self.level.shape)
        elif k is JoystickKind.STEP:
            out = np.where(tt < self.t_switch, self.level, self.level2)
        elif k is JoystickKind.RAMP:
            s = np.clip((tt - self.t_start) / (self.t_switch - self.t_start), 0.0, 1.0)
            out = (1.0 - s) * self.level + s * self.level2
        elif k is JoystickKind.SINUSOID:
            out = self.level + self.amplitude * np.sin(self.omega * tt + self.phase)
        elif k is JoystickKind.PIECEWISE:
            idx = np.searchsorted(self.times, ts, side="right") - 1
            out = self.values[:, idx, :].transpose(1, 0, 2)
        else:
            raise InvalidParameter("kind", k, f"must be one of {[j.value for j in JoystickKind]}")
        return np.clip(out, -1.0, 1.0)

    def take(self, rows) -> "Joystick":
        """The sub-batch ``rows``."""
        def pick(a):
            return a[rows] if a.shape[0] > 1 else a
        return Joystick(
            kind=self.kind, level=pick(self.level), level2=pick(self.level2),
            t_start=self.t_start, t_switch=self.t_switch, amplitude=pick(self.amplitude),
            omega=self.omega, phase=self.phase, times=self.times,
            values=self.values[rows] if self.kind is JoystickKind.PIECEWISE else self.values,
        )


def joystick_force(lever: np.ndarray, gain=DEFAULT_GAIN) -> np.ndarray:
    """Body-frame generalized force ``u_h`` (N, N, N m) from lever positions."""
    return np.asarray(lever, dtype=float) * np.asarray(gain, dtype=float)
