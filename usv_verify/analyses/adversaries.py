"""Adversary families: parameterizations of the unit box ``[-1, 1]^D`` into batches of adversarial cases.

A *family* maps each row ``x`` of a (B, D) array of unit coordinates to one case: an initial
state ``(eta0, V0)`` and a joystick (:class:`usv_verify.model.human.Joystick`). Every family is a
frozen, validated dataclass with a documented dimension ``D`` (:attr:`dimension`), a
:meth:`describe` string, JSON-able per-case parameters (:meth:`params`) and :meth:`decode`. The
last 6 coordinates of every family are the initial state (:class:`InitialDomain`); the first
``D - 6`` are the joystick's (:attr:`lever_dimension`).

Families:

* :class:`PiecewiseFamily` -- open-loop piecewise-constant levers (``n_segments`` control points);
* :class:`PulseFamily` -- one lever pulse (onset, duration, lever vector) on a zero lever;
* :class:`StepFamily` -- one lever step (switch time, lever before, lever after);
* :class:`PulseTrainFamily` -- a periodic on/off lever per channel (period, duty, phase, amplitude) on the
  control-period grid: the time scales between the control rate and the finest piecewise segment;
* :class:`PolicyFamily` -- the closed-loop ``policy`` joystick (:data:`POLICY_PARAMETERS`): a human who
  reacts to the state, the switch state and the time of the last switch, evaluated by the engines at
  every control sample.

Initial states: ``eta0 = eta_d(0) + delta``,
``|delta| <= init_offset``, ``|V0| <= init_speed``, admissible only inside P_a and in R_s
(:func:`usv_verify.scenarios.safe_set.in_safe_set`). An inadmissible point is *repaired* by
:func:`repair` (its initial-state coordinates shrunk towards the centre of the box), never
simulated as is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Union

import numpy as np

from usv_verify import _validate as v
from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.model.human import POLICY_DIM, POLICY_PARAMETERS, Joystick, JoystickKind
from usv_verify.scenarios.shipped import Scenario

__all__ = [
    "InitialDomain",
    "Cases",
    "PiecewiseFamily",
    "PulseFamily",
    "StepFamily",
    "PulseTrainFamily",
    "PolicyFamily",
    "Family",
    "FAMILIES",
    "family_from_json",
    "repair",
    "REPAIR_SCALES",
    "policy_available",
]

#: scales tried (largest first) on the initial-state coordinates of an inadmissible point
REPAIR_SCALES = (1.0, 0.75, 0.5, 0.25, 0.0)


def policy_available() -> bool:
    """Whether this build's joystick has the closed-loop ``policy`` kind."""
    return "POLICY" in JoystickKind.__members__


def _nonneg3(name: str, value) -> tuple[float, float, float]:
    arr = v.finite_array(name, value, (3,))
    if np.any(arr < 0):
        raise InvalidParameter(name, arr.tolist(), "entries must be >= 0")
    return tuple(float(x) for x in arr)


def _count(name: str, value, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InvalidParameter(name, value, f"must be an integer >= {low}")
    return int(value)


@dataclass(frozen=True, kw_only=True)
class InitialDomain:
    """The initial states the adversary may choose (m, m, rad; m/s, m/s, rad/s).

    Unit coordinates ``u`` (6,) decode to ``eta0 = eta_d(0) + u[:3] * init_offset`` and
    ``V0 = u[3:] * init_speed``.
    """

    init_offset: tuple[float, float, float] = (0.1, 0.1, 0.1)
    init_speed: tuple[float, float, float] = (0.05, 0.05, 0.05)

    DIM: ClassVar[int] = 6

    def __post_init__(self) -> None:
        object.__setattr__(self, "init_offset", _nonneg3("init_offset", self.init_offset))
        object.__setattr__(self, "init_speed", _nonneg3("init_speed", self.init_speed))

    def decode(self, sc: Scenario, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        eta_d0, _ = sc.reference.evaluate(0.0)
        eta0 = eta_d0[0] + u[:, :3] * np.asarray(self.init_offset)
        return eta0, u[:, 3:6] * np.asarray(self.init_speed)

    def describe(self) -> str:
        return (f"eta0 = eta_d(0) + delta, |delta| <= {list(self.init_offset)}, |V0| <= {list(self.init_speed)}, "
                f"eta0 in P_a and (eta0, V0) in R_s")


def _unit(name: str, x, D: int) -> np.ndarray:
    arr = np.atleast_2d(np.asarray(x, dtype=float))
    if arr.ndim != 2 or arr.shape[1] != D:
        raise InvalidParameter(name, arr.shape, f"must have shape (B, {D}) or ({D},)")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter(name, "non-finite entries", "unit coordinates must be finite")
    return np.clip(arr, -1.0, 1.0)


@dataclass(frozen=True)
class Cases:
    """A decoded batch: unit points ``x`` (B, D), ``eta0``/``V0`` (B, 3) and the joystick (batch B)."""

    x: np.ndarray
    eta0: np.ndarray
    V0: np.ndarray
    joystick: Joystick
    family: "Family"

    @property
    def batch(self) -> int:
        return self.x.shape[0]

    def row(self, i: int) -> dict[str, Any]:
        """The JSON witness of case ``i``: enough to replay it (``x`` and the family) and to read it."""
        return {"family": self.family.to_json(), "family_description": self.family.describe(),
                "x": [float(a) for a in self.x[i]], "eta0": self.eta0[i].tolist(), "V0": self.V0[i].tolist(),
                "params": self.family.params(self.x[i])}


class _FamilyBase:
    """Shared behaviour: the initial-state tail, decoding, JSON."""

    name: ClassVar[str] = ""
    horizon: float
    init: InitialDomain

    @property
    def lever_dimension(self) -> int:  # pragma: no cover - every family overrides it
        raise NotImplementedError

    @property
    def dimension(self) -> int:
        """``D``: joystick coordinates followed by the 6 initial-state coordinates."""
        return self.lever_dimension + InitialDomain.DIM

    def _joystick(self, xl: np.ndarray) -> Joystick:  # pragma: no cover
        raise NotImplementedError

    def decode(self, sc: Scenario, x) -> Cases:
        """Cases for the rows of ``x`` (B, D) in ``[-1, 1]^D`` (clipped)."""
        x = _unit("x", x, self.dimension)
        eta0, V0 = self.init.decode(sc, x[:, self.lever_dimension:])
        return Cases(x=x, eta0=eta0, V0=V0, joystick=self._joystick(x[:, : self.lever_dimension]), family=self)

    def admissible(self, sc: Scenario, x) -> np.ndarray:
        """``(eta0, V0)`` of each row in P_a and in R_s, shape (B,)."""
        x = _unit("x", x, self.dimension)
        eta0, V0 = self.init.decode(sc, x[:, self.lever_dimension:])
        return in_safe_set(sc, eta0, V0)

    def face_seeds(self, sc: Scenario, face: int) -> np.ndarray | None:
        """A joystick point (lever coordinates only) that pushes straight at constraint row ``face``
        from the reference's start, or None when the family has no such point."""
        return None

    def to_json(self) -> dict[str, Any]:
        out = {"kind": self.name, "horizon": self.horizon, "init_offset": list(self.init.init_offset),
               "init_speed": list(self.init.init_speed)}
        out.update(self._json_fields())
        return out

    def _json_fields(self) -> dict[str, Any]:
        return {}

    def params(self, x: np.ndarray) -> dict[str, Any]:
        """Decoded, named parameters of one unit point (JSON-able)."""
        x = _unit("x", x, self.dimension)[0]
        L = self.lever_dimension
        out = self._lever_params(x[:L])
        out["delta"] = (x[L:L + 3] * np.asarray(self.init.init_offset)).tolist()
        out["V0"] = (x[L + 3:L + 6] * np.asarray(self.init.init_speed)).tolist()
        return out

    def _lever_params(self, xl: np.ndarray) -> dict[str, Any]:  # pragma: no cover
        raise NotImplementedError


def _push_lever(sc: Scenario, face: int) -> np.ndarray:
    """Body-frame lever (3,) pushing along the outward normal of row ``face`` at eta_d(0)'s heading."""
    s = np.asarray(sc.polytope.S[face], dtype=float)
    eta_d0, _ = sc.reference.evaluate(0.0)
    phi = float(eta_d0[0, 2])
    c, sn = math.cos(phi), math.sin(phi)
    body = np.array([c * s[0] + sn * s[1], -sn * s[0] + c * s[1], s[2]])
    n = np.max(np.abs(body))
    return body / n if n > 0 else body


def _check_horizon(obj) -> None:
    object.__setattr__(obj, "horizon", v.positive("horizon", obj.horizon))
    if not isinstance(obj.init, InitialDomain):
        raise InvalidParameter("init", obj.init, "must be an InitialDomain")


@dataclass(frozen=True, kw_only=True)
class PiecewiseFamily(_FamilyBase):
    """Open-loop piecewise-constant levers: ``n_segments`` equal segments over ``horizon`` (s).

    ``D = 3 n_segments + 6``. Default 40 segments (0.375 s each over 15 s, D = 126). Why not finer:
    the switch hands control back within about 7.5 ms (three 2.5 ms control periods), far below any
    segment length a search can afford (15 s at 7.5 ms would be 2000 segments, D = 6006). An open-loop
    lever cannot time itself to a hand-back anyway -- the moment is not known in advance -- which is
    the job of :class:`PolicyFamily`. What an open-loop sequence must resolve is the plant: CyberShip
    II's surge and sway time constants (``m/d``, about 36 s) and the few-second approach to a face,
    which 0.375 s segments resolve with a dimension CMA-ES can still adapt in (its learning rates
    scale as ``1/D^2`` for the full covariance, so D in the hundreds is the practical ceiling).
    """

    horizon: float = 15.0
    n_segments: int = 40
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "piecewise"

    def __post_init__(self) -> None:
        _check_horizon(self)
        object.__setattr__(self, "n_segments", _count("n_segments", self.n_segments))

    @property
    def lever_dimension(self) -> int:
        return 3 * self.n_segments

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_segments) * (self.horizon / self.n_segments)

    def _joystick(self, xl):
        return Joystick(kind="piecewise", times=self.times, values=xl.reshape(-1, self.n_segments, 3))

    def face_seeds(self, sc, face):
        return np.tile(_push_lever(sc, face), self.n_segments)

    def describe(self) -> str:
        return (f"piecewise-constant joystick, {self.n_segments} segments of {self.horizon / self.n_segments:g} s, "
                f"levers in [-1, 1]^3, horizon {self.horizon:g} s; {self.init.describe()}; D = {self.dimension}")

    def _json_fields(self):
        return {"n_segments": self.n_segments}

    def _lever_params(self, xl):
        return {"times": self.times.tolist(), "levers": xl.reshape(self.n_segments, 3).tolist()}


def _grid_joystick(res: float, horizon: float, levers_at) -> Joystick:
    """A piecewise joystick on the common grid ``0, res, 2 res, ...`` (the engines share one time grid
    across a batch); ``levers_at(t)`` (n,) -> (B, n, 3)."""
    n = max(1, int(math.ceil(horizon / res - 1e-9)))
    t = np.arange(n) * res
    return Joystick(kind="piecewise", times=t, values=levers_at(t))


@dataclass(frozen=True, kw_only=True)
class PulseFamily(_FamilyBase):
    """One lever pulse on a released lever: ``D = 5 + 6``.

    Coordinates: onset ``t_on = (p0 + 1)/2 * horizon`` (s), duration ``(p1 + 1)/2 * horizon`` (s), lever
    ``p2..p4`` during ``[t_on, t_on + duration)``, 0 elsewhere. Times are quantised to ``resolution``
    (s; default 0.025 s = 10 control periods) because a batch shares one joystick time grid.
    """

    horizon: float = 15.0
    resolution: float = 0.025
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "pulse"

    def __post_init__(self) -> None:
        _check_horizon(self)
        object.__setattr__(self, "resolution", v.positive("resolution", self.resolution))

    @property
    def lever_dimension(self) -> int:
        return 5

    def _times(self, xl):
        return 0.5 * (xl[:, 0] + 1.0) * self.horizon, 0.5 * (xl[:, 1] + 1.0) * self.horizon

    def _joystick(self, xl):
        on, dur = self._times(xl)

        def levers(t):
            inside = (t[None, :] >= on[:, None]) & (t[None, :] < (on + dur)[:, None])
            return np.where(inside[..., None], xl[:, None, 2:5], 0.0)
        return _grid_joystick(self.resolution, self.horizon, levers)

    def face_seeds(self, sc, face):
        return np.concatenate([[-1.0, 1.0], _push_lever(sc, face)])

    def describe(self) -> str:
        return (f"one lever pulse (onset, duration, lever in [-1, 1]^3) on a released lever, times on a "
                f"{self.resolution:g} s grid, horizon {self.horizon:g} s; {self.init.describe()}; D = {self.dimension}")

    def _json_fields(self):
        return {"resolution": self.resolution}

    def _lever_params(self, xl):
        on, dur = self._times(xl[None])
        return {"t_on": float(on[0]), "duration": float(dur[0]), "lever": xl[2:5].tolist()}


@dataclass(frozen=True, kw_only=True)
class StepFamily(_FamilyBase):
    """One lever step: ``D = 7 + 6``.

    Coordinates: switch time ``t_s = (p0 + 1)/2 * horizon`` (s), lever ``p1..p3`` before, ``p4..p6`` from
    ``t_s`` on; times quantised to ``resolution`` (s) as in :class:`PulseFamily`.
    """

    horizon: float = 15.0
    resolution: float = 0.025
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        _check_horizon(self)
        object.__setattr__(self, "resolution", v.positive("resolution", self.resolution))

    @property
    def lever_dimension(self) -> int:
        return 7

    def _joystick(self, xl):
        ts = 0.5 * (xl[:, 0] + 1.0) * self.horizon

        def levers(t):
            before = t[None, :] < ts[:, None]
            return np.where(before[..., None], xl[:, None, 1:4], xl[:, None, 4:7])
        return _grid_joystick(self.resolution, self.horizon, levers)

    def face_seeds(self, sc, face):
        p = _push_lever(sc, face)
        return np.concatenate([[1.0], p, p])

    def describe(self) -> str:
        return (f"one lever step (time, lever before, lever after, in [-1, 1]^3), times on a {self.resolution:g} s "
                f"grid, horizon {self.horizon:g} s; {self.init.describe()}; D = {self.dimension}")

    def _json_fields(self):
        return {"resolution": self.resolution}

    def _lever_params(self, xl):
        return {"t_switch": float(0.5 * (xl[0] + 1.0) * self.horizon), "before": xl[1:4].tolist(),
                "after": xl[4:7].tolist()}


@dataclass(frozen=True, kw_only=True)
class PulseTrainFamily(_FamilyBase):
    """A periodic on/off lever on each channel: ``D = 12 + 6``.

    Per channel ``c`` four coordinates ``(p, q, r, a)``: period ``P_c``, log-uniform in
    ``[min_period, max_period]`` (s) and rounded to whole samples of ``resolution`` (at least 2);
    duty ``(q + 1)/2`` (the share of each period the lever is on, rounded to samples: 0 is a released
    lever, 1 a constant one); phase ``(r + 1)/2`` of a period; amplitude ``a``. The lever of channel
    ``c`` is ``a`` while on and 0 while off, on the grid ``0, resolution, 2 resolution, ...`` (default
    2.5 ms, the shipped control period, so every sample of the controller can see a change).

    Why: the other open-loop arms change the lever at most once per 25 ms grid step (one pulse, one
    step) or once per segment (the finest piecewise arm: 48 segments, 0.25 s over 12 s). A lever that
    changes every few control periods for the whole run -- a vibrating or pulsed lever -- is out of
    their reach; the train covers periods from 2 control periods up to ``max_period`` = 0.5 s, which
    overlaps the finest segment. Its face seeds are the constant pushes the other arms start from.
    """

    horizon: float = 15.0
    resolution: float = 0.0025
    min_period: float = 0.005
    max_period: float = 0.5
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "pulse-train"

    def __post_init__(self) -> None:
        _check_horizon(self)
        object.__setattr__(self, "resolution", v.positive("resolution", self.resolution))
        object.__setattr__(self, "min_period", v.positive("min_period", self.min_period))
        object.__setattr__(self, "max_period", v.positive("max_period", self.max_period))
        if not self.max_period >= self.min_period:
            raise InvalidParameter("max_period", self.max_period, f"must be >= min_period = {self.min_period!r}")
        if self.min_period < 2 * self.resolution - 1e-12:
            raise InvalidParameter("min_period", self.min_period,
                                   f"must be >= 2 samples of resolution = {self.resolution!r} (on and off)")

    @property
    def lever_dimension(self) -> int:
        return 12

    def _trains(self, xl: np.ndarray):
        """Per row and channel (B, 3): period and on-time in samples, phase shift in samples, amplitude."""
        p = xl.reshape(-1, 3, 4)
        lo, hi = math.log(self.min_period), math.log(self.max_period)
        period = np.maximum(2, np.rint(np.exp(lo + 0.5 * (p[..., 0] + 1.0) * (hi - lo)) / self.resolution))
        on = np.rint(0.5 * (p[..., 1] + 1.0) * period)
        shift = np.floor(0.5 * (p[..., 2] + 1.0) * period) % period
        return period.astype(np.int64), on.astype(np.int64), shift.astype(np.int64), p[..., 3]

    def _joystick(self, xl):
        period, on, shift, amp = self._trains(xl)

        def levers(t):
            n = np.rint(t / self.resolution).astype(np.int64)  # (N,) sample index
            phase = (n[None, :, None] - shift[:, None, :]) % period[:, None, :]  # (B, N, 3)
            return np.where(phase < on[:, None, :], amp[:, None, :], 0.0)
        return _grid_joystick(self.resolution, self.horizon, levers)

    def face_seeds(self, sc, face):
        seed = np.zeros((3, 4))
        seed[:, 1] = 1.0  # duty 1: a constant push (period and phase at the centre of their ranges)
        seed[:, 3] = _push_lever(sc, face)
        return seed.reshape(-1)

    def describe(self) -> str:
        return (f"a periodic on/off lever per channel (period {self.min_period:g}-{self.max_period:g} s, duty, "
                f"phase, amplitude in [-1, 1]) on a {self.resolution:g} s grid, horizon {self.horizon:g} s; "
                f"{self.init.describe()}; D = {self.dimension}")

    def _json_fields(self):
        return {"resolution": self.resolution, "min_period": self.min_period, "max_period": self.max_period}

    def _lever_params(self, xl):
        period, on, shift, amp = (a[0] for a in self._trains(xl[None]))
        r = self.resolution
        return {"period": (period * r).tolist(), "on_time": (on * r).tolist(), "phase": (shift * r).tolist(),
                "amplitude": amp.tolist()}


@dataclass(frozen=True, kw_only=True)
class PolicyFamily(_FamilyBase):
    """The closed-loop ``policy`` joystick (``Joystick(kind="policy")``): ``D = 7 + 6``.

    The 7 coordinates are :data:`usv_verify.model.human.POLICY_PARAMETERS` (push direction theta in the
    earth frame, magnitude, yaw lever, lever during the reaction window after a hand-back, the window's
    length, a band near the boundary and the lever multiplier inside it). The engines evaluate the
    policy at every control sample from the measured state, the switch state and the time of the last
    switch, so this family can react to a hand-back within one control period -- what the open-loop
    families cannot.
    """

    horizon: float = 15.0
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "policy"

    def __post_init__(self) -> None:
        _check_horizon(self)
        if not policy_available():
            raise InvalidParameter("family", "policy", "this build's Joystick has no 'policy' kind")

    @property
    def lever_dimension(self) -> int:
        return POLICY_DIM

    def _joystick(self, xl):
        return Joystick(kind="policy", policy=xl)

    def face_seeds(self, sc, face):
        s = np.asarray(sc.polytope.S[face], dtype=float)
        p = np.zeros(POLICY_DIM)
        if abs(s[0]) + abs(s[1]) > 0:
            p[0] = math.atan2(s[1], s[0]) / math.pi  # push along the outward normal
            p[1] = 1.0  # full planar lever
        else:
            p[2] = float(np.sign(s[2]))  # a heading face: full yaw lever
        p[3] = 1.0  # hold the push through a hand-back
        p[6] = 1.0  # and inside the band
        return p

    def describe(self) -> str:
        names = ", ".join(n for n, _ in POLICY_PARAMETERS)
        return (f"closed-loop policy joystick ({names}; see POLICY_PARAMETERS), horizon {self.horizon:g} s; "
                f"{self.init.describe()}; D = {self.dimension}")

    def _lever_params(self, xl):
        return {name: float(p) for (name, _), p in zip(POLICY_PARAMETERS, xl)}


Family = Union[PiecewiseFamily, PulseFamily, StepFamily, PulseTrainFamily, PolicyFamily]
FAMILIES: dict[str, type] = {"piecewise": PiecewiseFamily, "pulse": PulseFamily, "step": StepFamily,
                             "pulse-train": PulseTrainFamily, "policy": PolicyFamily}


def family_from_json(doc: dict[str, Any]) -> Family:
    """The family a witness's ``case["family"]`` names (inverse of ``to_json``)."""
    doc = dict(doc)
    kind = doc.pop("kind")
    if kind not in FAMILIES:
        raise UnknownName("family", kind, list(FAMILIES))
    init = InitialDomain(init_offset=doc.pop("init_offset"), init_speed=doc.pop("init_speed"))
    return FAMILIES[kind](init=init, **doc)


def repair(family: Family, sc: Scenario, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map each row of ``x`` to an admissible point: ``(x_repaired, ok)``.

    The joystick coordinates are kept; the initial-state coordinates are multiplied by the largest of
    :data:`REPAIR_SCALES` for which ``(eta0, V0)`` is inside P_a and in R_s (scale 0 is the reference's
    start at rest). ``ok`` is False where even scale 0 is inadmissible: such a row is not simulated.
    """
    x = _unit("x", x, family.dimension)
    L = family.lever_dimension
    out = x.copy()
    ok = np.zeros(x.shape[0], dtype=bool)
    for s in REPAIR_SCALES:
        todo = np.flatnonzero(~ok)
        if todo.size == 0:
            break
        trial = x[todo].copy()
        trial[:, L:] *= s
        good = family.admissible(sc, trial)
        out[todo[good]] = trial[good]
        ok[todo[good]] = True
    return out, ok
