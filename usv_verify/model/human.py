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

The ``policy`` kind is a closed-loop adversary: a human who reacts to what the
vessel and the switch do. Its lever is a function of the measured state, the
switch state and the time of the last switch (:func:`policy_levers`), evaluated
by the simulator at every control sample, with seven parameters per scenario in
[-1, 1] (:data:`POLICY_PARAMETERS`). This is not in the paper (it models no
human); it is the adversary the search of Theorem 3 needs.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter, coerce_enum

__all__ = [
    "DEFAULT_GAIN",
    "JoystickKind",
    "Joystick",
    "joystick_force",
    "POLICY_DIM",
    "POLICY_PARAMETERS",
    "policy_levers",
]

#: lever -> (surge N, sway N, yaw N m); the paper gives none (see module docstring)
DEFAULT_GAIN = np.array([1.0, 1.0, 0.3])


class JoystickKind(str, enum.Enum):
    CONSTANT = "constant"
    STEP = "step"
    RAMP = "ramp"
    SINUSOID = "sinusoid"
    PIECEWISE = "piecewise"
    POLICY = "policy"


#: the parameters of the ``policy`` kind, in order, each a unit value p in [-1, 1] decoded as stated
POLICY_PARAMETERS = (
    ("theta", "pi p (rad): earth-frame direction of the planar push"),
    ("a", "(p + 1) / 2: planar lever magnitude outside the reaction window"),
    ("c_r", "p: yaw lever"),
    ("g_back", "p: lever multiplier in the reaction window after a hand-back (-1 reverse, 0 release, 1 hold)"),
    ("tau_r", "p + 1 (s): length of the reaction window after the switch hands control back"),
    ("m_b", "0.25 (p + 1) (m): band; inside it (signed margin to P_a < m_b) the lever is multiplied by g_band"),
    ("g_band", "p: lever multiplier inside the band"),
)
POLICY_DIM = len(POLICY_PARAMETERS)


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
    * ``policy``: ``policy`` (B, 7) in [-1, 1], a state-feedback lever (:func:`policy_levers`);
      it has no value without the state, so :meth:`evaluate_at` refuses it.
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
    policy: np.ndarray = field(default_factory=lambda: np.zeros((1, POLICY_DIM)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", coerce_enum(JoystickKind, "kind", self.kind))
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
        pol = np.asarray(self.policy, dtype=float)
        if pol.ndim == 1:
            pol = pol[None]
        if pol.ndim != 2 or pol.shape[1] != POLICY_DIM:
            raise InvalidParameter("policy", pol.shape, f"must have shape (B, {POLICY_DIM}) or ({POLICY_DIM},)")
        if not np.all(np.isfinite(pol)) or np.any(np.abs(pol) > 1.0):
            raise InvalidParameter("policy", pol.tolist(), "policy parameters must be finite and lie in [-1, 1]")
        object.__setattr__(self, "policy", pol)

    @property
    def is_feedback(self) -> bool:
        """Whether the lever depends on the state (the ``policy`` kind)."""
        return self.kind is JoystickKind.POLICY

    @property
    def batch(self) -> int:
        if self.kind is JoystickKind.PIECEWISE:
            return self.values.shape[0]
        if self.kind is JoystickKind.POLICY:
            return self.policy.shape[0]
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
        elif k is JoystickKind.POLICY:
            raise InvalidParameter("kind", k.value, "a policy joystick depends on the state: the simulator "
                                   "evaluates it with policy_levers (the numpy and compiled engines only)")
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
            policy=self.policy[rows] if self.policy.shape[0] > 1 else self.policy,
        )


def joystick_force(lever: np.ndarray, gain=DEFAULT_GAIN) -> np.ndarray:
    """Body-frame generalized force ``u_h`` (N, N, N m) from lever positions."""
    return np.asarray(lever, dtype=float) * np.asarray(gain, dtype=float)


def policy_levers(policy: np.ndarray, t: float, eta: np.ndarray, k_prev: np.ndarray, last_switch: np.ndarray,
                  margin: np.ndarray) -> np.ndarray:
    """Lever positions (B, 3) of the ``policy`` joystick at a control sample.

    ``policy`` (B or 1, 7) unit parameters (:data:`POLICY_PARAMETERS`); ``eta`` (B, 3) the measured
    pose; ``k_prev`` (B,) the switch's aggregated k in force before this sample's update (what the
    human sees: 1 human, 0 autonomy); ``last_switch`` (B,) time (s) of the last change of k, NaN if
    none; ``margin`` (B,) signed margin of ``eta`` to P_a (m, positive inside).

    In the reaction window (k = 1 and less than ``tau_r`` after the last switch, which was then a
    hand-back) the lever is ``g_back [cos(theta - phi), sin(theta - phi), c_r]``; outside it,
    ``[a cos(theta - phi), a sin(theta - phi), c_r]``, times ``g_band`` while ``margin < m_b``.
    Clipped to [-1, 1].
    """
    P = np.asarray(policy, dtype=float)
    theta = np.pi * P[:, 0]
    a = 0.5 * (P[:, 1] + 1.0)
    c_r = P[:, 2]
    g_back = P[:, 3]
    tau_r = P[:, 4] + 1.0
    m_b = 0.25 * (P[:, 5] + 1.0)
    g_band = P[:, 6]
    rel = theta - eta[:, 2]
    c, s = np.cos(rel), np.sin(rel)
    in_window = (k_prev == 1.0) & np.isfinite(last_switch) & (t - last_switch < tau_r)
    band = np.where(margin < m_b, g_band, 1.0)
    outside = np.stack([a * c * band, a * s * band, c_r * band], axis=-1)
    inside = g_back[:, None] * np.stack([c, s, np.broadcast_to(c_r, c.shape)], axis=-1)
    return np.clip(np.where(in_window[:, None], inside, outside), -1.0, 1.0)
