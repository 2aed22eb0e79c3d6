"""Scenario files: TOML (schema ``usv-verify.scenario/1``) read strictly into a :class:`Scenario`.

A scenario file states everything one case needs -- plant, envelopes,
controller, admissible set, switch, reference, initial state, human input,
simulation horizon, disturbance, actuator limits -- plus which readings the
invariance analysis should check (``[variants]``) and which verdicts a run is
gated on (``[[gate]]``). Tables left out take the paper's values (section IV)
and CyberShip II; ``[set]``, ``[reference]`` and ``[human]`` are required.
The four shipped files ``usv_verify/scenarios/files/*.toml`` are the paper's
cases (:data:`usv_verify.scenarios.shipped.PAPER_SCENARIOS` is loaded from them).

Validation is strict and total: every problem raises :class:`ConfigError`
with a one-line message naming the file, the key path (``set.S[2][1]``,
``controller.filter.tau_f``, ``gate[0].expected``), the value and what is
allowed. Unknown keys are errors (the message lists the valid keys of that
table), booleans are not numbers, NaN is never a number and ``inf`` only
where it means "no bound" (``set.lower``/``set.upper``). Beyond the types,
the loader checks what makes a scenario meaningful:

* the limits of docs/limits.md before any parsing or work (a regular file of at most 1 MB,
  nesting at most 32 deep, at most 24 constraint rows, 1 to 1,000,000 steps, ...), and every
  number within its range of :data:`PARAMETER_RANGES`, the error naming the key as written;
* names and descriptions without control, format, bidirectional-override or line/paragraph
  separator characters (Unicode Cc, Cf, Zl, Zp; the code point is named);
* every parameter against the library's own validators (``p`` odd, ``d >= p``,
  ``b2 > b1 > 0``, ``dt > 0``, the simulator's step limit, ...);
* the set has at least one invertible constraint group (Remark 4) and is nonempty (a group's
  vertex inside the set proves it; otherwise a linear program, scipy's HiGHS, decides);
* the initial state lies in the set;
* Remark 6 at ``t = 0``: the controller engaged at the initial state has
  ``|z_eta(0)| < k_eta`` and ``|z_V(0)| < k_V``.

Schema summary (units as in the library: m, rad, s, N)::

    schema = "usv-verify.scenario/1"       # required
    name = "my-case"                       # required, 1-100 printable characters
    description = "..."; figure = "..."    # optional
    [plant]            m11 ... d33, name   (VesselParams; default CyberShip II)
    [envelope.eta]     kind = "fixed-time" (psi0, psi_inf, lam, p, d) | "exponential" (psi0, psi_inf, rate_l)
    [envelope.V]       same
    [controller]       k_eta, k_V, l_eta, l_V, delta, rho, sigma, form = "limit-stable" | "sigma-guard"
    [controller.filter] tau_f, m, b, b_bar, kappa0
    [controller.model] VesselParams of the controller's nominal model (default: the plant's)
    [set]              name; S (m x 3) + T (m) | lower + upper (3 each, inf/-inf omit a side)
    [switch]           b1, b2, dangerous_reading = "consistent" | "printed"
    [reference]        c0 (+ c1, A, w, phase) | line = { start = [x, y], heading = h, speed = s }
    [initial]          eta0 + V0 | offset (relative to eta_d(0), V0 = J(phi0)^T eta_d_dot(0))
    [human]            kind = constant | step | ramp | sinusoid | piecewise, its fields, gain
    [simulation]       t_final, dt, control_every
    [disturbance]      constant, amplitude, omega, phase
    [actuators]        limits (3 entries > 0)
    [variants]         clock = ["restart", "global"], blend = ["consistent", "printed-eq46"]
    [[gate]]           claim = "thm3.invariance" | ".global-clock" | ".printed-eq46" | ".human-only",
                       expected = "proved" | "falsified" | "not-refuted" | "inconclusive"
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import math
import os
import re
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from usv_verify.model.constraints import Polytope, constraint_groups
from usv_verify.model.controller import FilterInit, FtppcDesign, FtppcGains, TermForm
from usv_verify.model.disturbance import Disturbance
from usv_verify.errors import InvalidParameter
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import DEFAULT_GAIN, Joystick, JoystickKind
from usv_verify.model.performance import PAPER_ENVELOPE, ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import CYBERSHIP2, VesselParams, earth_to_body
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw, DangerousReading, SwitchParams
from usv_verify import _validate as _limits
from usv_verify.sim.types import MAX_STEPS, ClockMode, SimOptions
from usv_verify.verdicts import Verdict

from .requirements import Requirement, read_requirements
from .scenario import INITIAL_OFFSET, PAPER_SWITCH, Scenario

__all__ = [
    "SCHEMA",
    "GATE_CLAIMS",
    "ConfigError",
    "Variants",
    "Gate",
    "ScenarioConfig",
    "load_scenario",
]

SCHEMA = "usv-verify.scenario/1"

#: claim families a ``[[gate]]`` may name (``usv_verify.claims.invariance_claims``)
GATE_CLAIMS = (
    "thm3.invariance",
    "thm3.invariance.global-clock",
    "thm3.invariance.printed-eq46",
    "thm3.invariance.human-only",
)
_GATE_VERDICTS = tuple(v.value for v in Verdict if v is not Verdict.ERROR)

_MISSING = object()
_MAX_SHOW = 120


# --------------------------------------------------------------------------------------
# Errors and results
# --------------------------------------------------------------------------------------


def _show(value: object) -> str:
    """A one-line, bounded repr of a value from the file."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, dict)) and len(value) > 40:  # never the repr of a huge container
        value = value[:40] if isinstance(value, list) else dict(list(value.items())[:40])
    text = repr(value).replace("\n", "\\n").replace("\r", "\\r")
    return text if len(text) <= _MAX_SHOW else text[: _MAX_SHOW - 3] + "..."


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class ConfigError(InvalidParameter):
    """A scenario file that cannot be used; the message is one line.

    Attributes
    ----------
    source : str
        The file (or ``"<file>"`` for text).
    path : str
        Key path inside the file (``"set.S[2][1]"``; ``""`` for the file itself).
    value : object
        The offending value (``None`` for a missing key).
    allowed : str
        What would have been accepted.
    """

    def __init__(self, source: str, path: str, value: object, allowed: str, *, show_value: bool = True) -> None:
        self.source = source
        self.path = path
        self.name = path
        self.value = value
        self.allowed = _one_line(allowed)
        parts = [_limits.printable(source)]
        if path:
            where = _limits.printable(path, 200)  # a key of the file: bounded, control characters escaped
            parts.append(f"{where} = {_show(value)}" if show_value else where)
        elif show_value:
            parts.append(f"value {_show(value)}")
        parts.append(self.allowed)
        Exception.__init__(self, _one_line(": ".join(parts)))

    def __str__(self) -> str:
        return self.args[0]


@dataclass(frozen=True, kw_only=True)
class Variants:
    """Which readings the invariance analysis checks for this scenario (``[variants]``)."""

    clock: tuple[ClockMode, ...] = (ClockMode.RESTART, ClockMode.GLOBAL)
    blend: tuple[BlendLaw, ...] = (BlendLaw.CONSISTENT, BlendLaw.PRINTED_EQ46)


@dataclass(frozen=True, kw_only=True)
class Gate:
    """One ``[[gate]]``: the verdict the claim family ``claim`` must reach on this scenario."""

    claim: str
    expected: Verdict


DEFAULT_GATES = (
    Gate(claim="thm3.invariance", expected=Verdict.NOT_REFUTED),
    Gate(claim="thm3.invariance.human-only", expected=Verdict.FALSIFIED),
)


@dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """A validated scenario file.

    ``scenario`` the case itself; ``variants`` and ``gates`` what to check on
    it; ``source`` the file name; ``sha256`` the hex digest of the file's
    bytes (UTF-8 of the text when given text); ``text`` the file's text;
    ``requirements`` the ``[[requirement]]`` tables (:mod:`usv_verify.scenarios.requirements`).
    """

    scenario: "Scenario"
    variants: Variants
    gates: tuple[Gate, ...]
    source: str
    sha256: str
    text: str
    requirements: tuple[Requirement, ...] = ()


# --------------------------------------------------------------------------------------
# Typed reading of the TOML document
# --------------------------------------------------------------------------------------


def _toml_type(value: object) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"  # dates and times


#: the range of every number of a scenario file, by key (``[[lo, hi], lo_open, unit]``): finite, and wide
#: enough for any vessel from a 1:70 model to a large USV, narrow enough that the controller's output
#: and the plant's state stay finite in float64 (docs/limits.md). Keys: ``controller.model.*`` are the
#: ``plant.*`` ones, ``envelope.eta.*``/``envelope.V.*`` the ``envelope.*`` ones; array keys apply to
#: every entry. A key not listed is range-checked by the library's own validator only.
PARAMETER_RANGES: dict[str, tuple[float, float, bool, str]] = {
    **{f"plant.{k}": (0.0, 1e7, True, "kg, kg m^2") for k in ("m11", "m22", "m33")},
    **{f"plant.{k}": (-1e7, 1e7, False, "kg m") for k in ("m23", "m32")},
    **{f"plant.{k}": (0.0, 1e7, True, "kg/s, kg m^2/s") for k in ("d11", "d22", "d33")},
    **{f"plant.{k}": (-1e7, 1e7, False, "kg m/s") for k in ("d23", "d32")},
    "envelope.psi0": (0.0, 1e4, True, "m, rad (or m/s)"), "envelope.psi_inf": (0.0, 1e4, True, "m, rad"),
    "envelope.lam": (0.0, 1e3, True, "1/s"), "envelope.rate_l": (0.0, 1e3, True, "1/s"),
    "envelope.p": (1, 99, False, "integer"), "envelope.d": (1, 99, False, "integer"),
    "controller.k_eta": (1e-6, 100.0, False, "dimensionless"), "controller.k_V": (1e-6, 100.0, False, "dimensionless"),
    "controller.l_eta": (0.0, 1e4, True, "1/s"), "controller.l_V": (0.0, 1e4, True, "1/s"),
    "controller.delta": (0.0, 1e4, True, "1/s"), "controller.rho": (0.0, 1e4, True, "1/s"),
    "controller.sigma": (1e-12, 1.0, False, "dimensionless"),
    "controller.filter.tau_f": (1e-6, 1e4, False, "s"), "controller.filter.m": (1e-6, 1e4, False, "m/s"),
    "controller.filter.b": (0.0, 1e4, True, "1/s"), "controller.filter.b_bar": (0.0, 1e4, True, "1/s"),
    "controller.filter.kappa0": (0.0, 1e4, False, "m/s"),
    "set.S": (-1e6, 1e6, False, "1 (row scale)"), "set.T": (-1e6, 1e6, False, "m, rad"),
    "set.lower": (-1e6, 1e6, False, "m, rad (or -inf)"), "set.upper": (-1e6, 1e6, False, "m, rad (or inf)"),
    "switch.b1": (0.0, 1e6, True, "m, rad"), "switch.b2": (0.0, 1e6, True, "m, rad"),
    "reference.c0": (-1e6, 1e6, False, "m, rad"), "reference.c1": (-1e3, 1e3, False, "m/s, rad/s"),
    "reference.A": (-1e6, 1e6, False, "m, rad"), "reference.w": (-1e3, 1e3, False, "rad/s"),
    "reference.phase": (-1e3, 1e3, False, "rad"), "reference.line.start": (-1e6, 1e6, False, "m"),
    "reference.line.heading": (-1e3, 1e3, False, "rad"), "reference.line.speed": (-1e3, 1e3, False, "m/s"),
    "initial.eta0": (-1e6, 1e6, False, "m, rad"), "initial.V0": (-1e3, 1e3, False, "m/s, rad/s"),
    "initial.offset": (-1e6, 1e6, False, "m, rad"),
    "human.level": (-1.0, 1.0, False, "lever"), "human.level2": (-1.0, 1.0, False, "lever"),
    "human.amplitude": (-1e3, 1e3, False, "lever"), "human.omega": (-1e3, 1e3, False, "rad/s"),
    "human.phase": (-1e3, 1e3, False, "rad"), "human.t_start": (0.0, 1e5, False, "s"),
    "human.t_switch": (0.0, 1e5, False, "s"), "human.times": (0.0, 1e5, False, "s"),
    "human.values": (-1.0, 1.0, False, "lever"), "human.gain": (-1e6, 1e6, False, "N, N, N m per unit lever"),
    "simulation.t_final": (0.0, _limits.MAX_T_FINAL, True, "s"), "simulation.dt": (*_limits.DT_RANGE, False, "s"),
    "simulation.control_every": (1, _limits.MAX_RUN_STEPS, False, "plant steps"),
    "disturbance.constant": (-1e6, 1e6, False, "N, N, N m"), "disturbance.amplitude": (-1e6, 1e6, False, "N, N, N m"),
    "disturbance.omega": (-1e3, 1e3, False, "rad/s"), "disturbance.phase": (-1e3, 1e3, False, "rad"),
    "actuators.limits": (0.0, 1e7, True, "N, N, N m"),
}
_INDEX = re.compile(r"\[\d+\]")


def _range_key(path: str) -> str:
    key = _INDEX.sub("", path)
    if key.startswith("controller.model."):
        return "plant." + key.removeprefix("controller.model.")
    for level in ("envelope.eta.", "envelope.V."):
        if key.startswith(level):
            return "envelope." + key.removeprefix(level)
    return key


def _interval(lo: float, hi: float, lo_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"


class _Ctx:
    """The file being read: raises :class:`ConfigError` with its name."""

    def __init__(self, source: str) -> None:
        self.source = source

    def in_range(self, path: str, value: object, x: float) -> None:
        """``x`` (read from ``value`` at ``path``) within :data:`PARAMETER_RANGES` of its key."""
        rng = PARAMETER_RANGES.get(_range_key(path))
        if rng is None or math.isinf(x):  # inf only where it means "no bound" (allow_inf)
            return
        lo, hi, lo_open, unit = rng
        if not ((x > lo if lo_open else x >= lo) and x <= hi):
            self.fail(path, value, f"must lie in {_interval(lo, hi, lo_open)} ({unit}; docs/limits.md)")

    def fail(self, path: str, value: object, allowed: str, *, show_value: bool = True):
        raise ConfigError(self.source, path, value, allowed, show_value=show_value)

    def wrong_type(self, path: str, value: object, wanted: str):
        self.fail(path, value, f"must be {wanted}, got {_toml_type(value)}")

    def missing(self, path: str, hint: str = ""):
        self.fail(path, None, "required key is missing" + (f" ({hint})" if hint else ""), show_value=False)

    # -- scalars ------------------------------------------------------------------
    def number(self, path: str, value: object, *, allow_inf: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.wrong_type(path, value, "a number")
        try:
            x = float(value)
        except OverflowError:
            self.fail(path, value, "the integer is too large for a float")
        if math.isnan(x):
            self.fail(path, value, "must be a number (NaN is not allowed)")
        if math.isinf(x) and not allow_inf:
            self.fail(path, value, "must be finite")
        self.in_range(path, value, x)
        return x

    def nonnegative(self, path: str, value: object) -> float:
        x = self.number(path, value)
        if not x >= 0.0:
            self.fail(path, value, "must be >= 0")
        return x

    def integer(self, path: str, value: object) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.wrong_type(path, value, "an integer")
        self.in_range(path, value, float(value) if abs(value) < 2**1000 else math.copysign(1e300, value))
        return value

    def text(self, path: str, value: object, *, max_chars: int, required: bool = False) -> str:
        """A name or description: at most ``max_chars`` characters, none of Unicode categories Cc, Cf,
        Zl, Zp (control, format and bidirectional-override characters, line/paragraph separators)."""
        s = self.string(path, value)
        if required and not s:
            self.fail(path, value, "must not be empty")
        if len(s) > max_chars:
            self.fail(path, value, f"must have at most {max_chars} characters, got {len(s)}")
        bad = _limits.refused_character(s)
        if bad is not None:
            self.fail(path, value, f"contains {bad}; control, format, bidirectional-override and line/paragraph "
                                   "separator characters are not allowed")
        return s

    def string(self, path: str, value: object) -> str:
        if not isinstance(value, str):
            self.wrong_type(path, value, "a string")
        return value

    def choice(self, path: str, value: object, choices: tuple[str, ...]) -> str:
        s = self.string(path, value)
        if s not in choices:
            self.fail(path, value, f"must be one of {', '.join(repr(c) for c in choices)}"
                      + _did_you_mean(s, choices))
        return s

    # -- arrays -------------------------------------------------------------------
    def array(self, path: str, value: object) -> list:
        if not isinstance(value, list):
            self.wrong_type(path, value, "an array")
        return value

    def vector(self, path: str, value: object, n: int | None = 3, *, allow_inf: bool = False) -> np.ndarray:
        items = self.array(path, value)
        if n is not None and len(items) != n:
            self.fail(path, value, f"must have {n} entries, got {len(items)}")
        return np.array([self.number(f"{path}[{i}]", x, allow_inf=allow_inf) for i, x in enumerate(items)],
                        dtype=float)

    # -- tables -------------------------------------------------------------------
    def table(self, path: str, value: object, allowed) -> "_Table":
        if not isinstance(value, dict):
            self.wrong_type(path, value, "a table")
        return _Table(self, path, value, tuple(allowed))


def _did_you_mean(word: str, options) -> str:
    if len(word) > 100:  # no key is that long; difflib would index every character of it
        return ""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.7)
    return f"; did you mean {close[0]!r}?" if close else ""


class _Table:
    """One TOML table whose keys are checked against ``allowed`` on construction."""

    def __init__(self, ctx: _Ctx, path: str, data: dict, allowed: tuple[str, ...]) -> None:
        self.ctx, self.path, self.data, self.allowed = ctx, path, data, allowed
        for key in data:
            if key not in allowed:
                where = path or "the top level"
                ctx.fail(self.key(key), data[key],
                         f"unknown key; valid keys at {where}: {', '.join(allowed)}" + _did_you_mean(key, allowed))

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def __contains__(self, k: str) -> bool:
        return k in self.data

    def get(self, k: str, conv: Callable[[str, Any], Any], default: Any = _MISSING, hint: str = "") -> Any:
        """``conv(path, value)`` of key ``k``; ``default`` when absent (required if not given)."""
        if k not in self.data:
            if default is _MISSING:
                self.ctx.missing(self.key(k), hint)
            return default
        return conv(self.key(k), self.data[k])

    def sub(self, k: str, allowed) -> "_Table | None":
        """The sub-table ``k`` (None when absent)."""
        if k not in self.data:
            return None
        return self.ctx.table(self.key(k), self.data[k], allowed)


def _build(ctx: _Ctx, path: str, keys, ctor: Callable[..., Any], **kwargs) -> Any:
    """``ctor(**kwargs)``, with the library's :class:`InvalidParameter` mapped to the key path.

    ``keys`` are the parameter names that are keys of the table at ``path``: an
    error on one of them (or an entry ``name[i]`` of it) names ``path.name``,
    anything else names ``path``.
    """
    try:
        with np.errstate(all="ignore"):
            return ctor(**kwargs)
    except ConfigError:
        raise
    except InvalidParameter as err:
        name = str(getattr(err, "name", ""))
        base = name.split("[", 1)[0]
        where = f"{path}.{name}" if base in keys and path else (name if base in keys else path)
        ctx.fail(where, getattr(err, "value", None), getattr(err, "allowed", str(err)))
    except (ValueError, TypeError, ArithmeticError) as err:
        ctx.fail(path, {k: kwargs[k] for k in kwargs if k in keys} or None, f"rejected: {err}")


# --------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------

_TOP_KEYS = ("schema", "name", "description", "figure", "plant", "envelope", "controller", "set", "switch",
             "reference", "initial", "human", "simulation", "disturbance", "actuators", "variants", "gate",
             "requirement")

_VESSEL_FLOATS = tuple(f.name for f in dataclasses.fields(VesselParams) if f.init and f.name != "name")
_VESSEL_KEYS = _VESSEL_FLOATS + ("name",)
_GAIN_KEYS = ("k_eta", "k_V", "l_eta", "l_V", "delta", "rho", "sigma")
_FILTER_KEYS = tuple(f.name for f in dataclasses.fields(FilterParams) if f.init)
_FIXED_TIME_KEYS = ("psi0", "psi_inf", "lam", "p", "d")
_EXPONENTIAL_KEYS = ("psi0", "psi_inf", "rate_l")

#: per joystick kind: (required keys, optional keys); ``gain`` is allowed for every kind
_JOYSTICK_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    JoystickKind.CONSTANT.value: (("level",), ()),
    JoystickKind.STEP.value: (("level", "level2", "t_switch"), ()),
    JoystickKind.RAMP.value: (("level", "level2", "t_switch"), ("t_start",)),
    JoystickKind.SINUSOID.value: (("amplitude", "omega"), ("level", "phase")),
    JoystickKind.PIECEWISE.value: (("times", "values"), ()),
}


def _vessel(ctx: _Ctx, path: str, value: object, default: VesselParams) -> VesselParams:
    t = ctx.table(path, value, _VESSEL_KEYS)
    kwargs: dict[str, Any] = {k: t.get(k, ctx.number) for k in _VESSEL_FLOATS if k in t}
    named = "name" in t
    if named:
        kwargs["name"] = t.get("name", lambda p, x: ctx.text(p, x, max_chars=_limits.MAX_NAME_CHARS))
    if not kwargs:
        return default
    vessel = _build(ctx, path, _VESSEL_KEYS, lambda **kw: dataclasses.replace(default, **kw), **kwargs)
    if not named and vessel != default:  # a changed vessel must not carry the default's name
        vessel = dataclasses.replace(vessel, name=f"{default.name} (modified)")
    return vessel


def _envelope(ctx: _Ctx, path: str, value: object):
    if not isinstance(value, dict):
        ctx.wrong_type(path, value, "a table")
    kind = ctx.table(path, value, ("kind",) + _FIXED_TIME_KEYS + _EXPONENTIAL_KEYS).get(
        "kind", lambda p, x: ctx.choice(p, x, ("fixed-time", "exponential")))
    if kind == "fixed-time":
        t = ctx.table(path, value, ("kind",) + _FIXED_TIME_KEYS)
        d = PAPER_ENVELOPE
        kw = dict(psi0=t.get("psi0", ctx.number, d.psi0), psi_inf=t.get("psi_inf", ctx.number, d.psi_inf),
                  lam=t.get("lam", ctx.number, d.lam), p=t.get("p", ctx.integer, d.p),
                  d=t.get("d", ctx.integer, d.d))
        return _build(ctx, path, _FIXED_TIME_KEYS, FixedTimeEnvelope, **kw)
    t = ctx.table(path, value, ("kind",) + _EXPONENTIAL_KEYS)
    kw = {k: t.get(k, ctx.number) for k in _EXPONENTIAL_KEYS}
    return _build(ctx, path, _EXPONENTIAL_KEYS, ExponentialEnvelope, **kw)


def _controller(ctx: _Ctx, top: _Table, plant: VesselParams) -> FtppcDesign:
    env_eta = env_V = PAPER_ENVELOPE
    env = top.sub("envelope", ("eta", "V"))
    if env is not None:
        env_eta = env.get("eta", lambda p, x: _envelope(ctx, p, x), PAPER_ENVELOPE)
        env_V = env.get("V", lambda p, x: _envelope(ctx, p, x), PAPER_ENVELOPE)
    gains, filt, model = FtppcGains(), FilterParams(), plant
    c = top.sub("controller", _GAIN_KEYS + ("form", "filter", "model"))
    if c is not None:
        kw: dict[str, Any] = {k: c.get(k, ctx.number) for k in _GAIN_KEYS if k in c}
        if "form" in c:
            kw["form"] = TermForm(c.get("form", lambda p, x: ctx.choice(p, x, tuple(f.value for f in TermForm))))
        gains = _build(ctx, "controller", _GAIN_KEYS + ("form",), FtppcGains, **kw)
        f = c.sub("filter", _FILTER_KEYS)
        if f is not None:
            filt = _build(ctx, "controller.filter", _FILTER_KEYS, FilterParams,
                          **{k: f.get(k, ctx.number) for k in _FILTER_KEYS if k in f})
        if "model" in c:
            model = _vessel(ctx, "controller.model", c.data["model"], plant)
    return _build(ctx, "controller", (), FtppcDesign, gains=gains, env_eta=env_eta, env_V=env_V, filt=filt,
                  model=model)


def _polytope(ctx: _Ctx, top: _Table) -> Polytope:
    s = top.get("set", lambda p, x: ctx.table(p, x, ("name", "S", "T", "lower", "upper")))
    name = s.get("name", lambda p, x: ctx.text(p, x, max_chars=_limits.MAX_NAME_CHARS), "P_a")
    matrix_form = "S" in s or "T" in s
    box_form = "lower" in s or "upper" in s
    if matrix_form and box_form:
        ctx.fail("set", sorted(s.data), "give either S + T or lower + upper, not both")
    if box_form:
        lower = s.get("lower", lambda p, x: ctx.vector(p, x, allow_inf=True), hint="lower + upper go together")
        upper = s.get("upper", lambda p, x: ctx.vector(p, x, allow_inf=True), hint="lower + upper go together")
        for key, arr, wrong in (("lower", lower, math.inf), ("upper", upper, -math.inf)):
            for i in (i for i, x in enumerate(arr) if x == wrong):
                ctx.fail(f"set.{key}[{i}]", float(arr[i]), f"must be finite or {-wrong} (no {key} bound on that "
                                                            "coordinate)")
        return _build(ctx, "set", ("lower", "upper"), Polytope.box, lower=lower, upper=upper, name=name)
    if not matrix_form:
        ctx.missing("set.S", "give S + T (S eta + T <= 0) or lower + upper")
    rows = s.get("S", ctx.array, hint="S + T go together")
    if not rows:
        ctx.fail("set.S", rows, "must have at least one row")
    if len(rows) > _limits.MAX_CONSTRAINT_ROWS:
        ctx.fail("set.S", f"{len(rows)} rows", f"at most {_limits.MAX_CONSTRAINT_ROWS} constraint rows (the groups "
                 f"of Remark 4 are every 3-row subset, C({len(rows)}, 3) = {math.comb(len(rows), 3)}, evaluated at "
                 "every simulation step; docs/limits.md)")
    S = np.array([ctx.vector(f"set.S[{j}]", r) for j, r in enumerate(rows)])
    T = s.get("T", lambda p, x: ctx.vector(p, x, S.shape[0] if isinstance(x, list) and len(x) > S.shape[0] else None),
              hint="S + T go together")  # an over-long T is refused before its entries are read
    if T.size != S.shape[0]:
        ctx.fail("set.T", s.data["T"], f"must have one entry per row of S ({S.shape[0]}), got {T.size}")
    return _build(ctx, "set", ("S", "T"), Polytope, S=S, T=T, name=name)


def _feasible_vertex(P: Polytope, groups) -> bool:
    """Some group's vertex ``-S_inv T`` satisfies every row (so the set is nonempty); numpy only."""
    if groups.groups[0].S_inv is None:
        return False
    S_inv = np.stack([g.S_inv for g in groups.groups])
    with np.errstate(all="ignore"):
        x = -np.einsum("gij,gj->gi", S_inv, groups.T)
        vals = x @ P.S.T + P.T
        scale = np.abs(x) @ np.abs(P.S).T + np.abs(P.T) + 1.0
    return bool(np.any(np.all(np.isfinite(vals) & (vals <= 1e-9 * scale), axis=1)))


def _check_set(ctx: _Ctx, P: Polytope, form_key: str) -> int:
    """At most the row limit, at least one invertible constraint group (Remark 4), and nonempty.

    With a group the set is pointed (rank S = n), so it is nonempty exactly when some basic solution
    is feasible: a group's vertex that satisfies every row proves it without an LP. Otherwise (no
    feasible vertex among the well-conditioned groups, or fewer rows than coordinates) one linear
    program decides (scipy's HiGHS, imported only then). Returns the number of groups.
    """
    if P.m > _limits.MAX_CONSTRAINT_ROWS:
        ctx.fail(form_key, f"{P.m} rows", f"at most {_limits.MAX_CONSTRAINT_ROWS} constraint rows (the groups of "
                 f"Remark 4 are every {P.n}-row subset, C({P.m}, {P.n}) = {math.comb(P.m, P.n)}; docs/limits.md)")
    try:
        with np.errstate(all="ignore"):
            groups = constraint_groups(P)
    except InvalidParameter as err:
        ctx.fail(form_key, P.S.tolist(), err.allowed)
    except (ValueError, ArithmeticError) as err:  # numpy's LinAlgError is a ValueError
        ctx.fail(form_key, P.S.tolist(), f"the constraint groups cannot be formed ({err}); rescale S and T")
    if _feasible_vertex(P, groups):
        return groups.n_groups
    from scipy.optimize import linprog

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        res = linprog(np.zeros(P.n), A_ub=P.S, b_ub=-P.T, bounds=[(None, None)] * P.n, method="highs")
    if res.status == 2:
        ctx.fail("set", P.name, "the set {eta : S eta + T <= 0} is empty (the linear program is infeasible); "
                 "its constraints contradict each other", show_value=False)
    ok = False
    if res.status == 0 and res.x is not None and np.all(np.isfinite(res.x)):
        x = np.asarray(res.x)
        scale = np.abs(P.S) @ np.abs(x) + np.abs(P.T) + 1.0
        ok = bool(np.all(P.S @ x + P.T <= 1e-9 * scale))
    if not ok:
        ctx.fail("set", P.name, f"cannot decide whether the set is nonempty (linprog status {res.status}: "
                 f"{res.message}); rescale S and T", show_value=False)
    return groups.n_groups


def _switch(ctx: _Ctx, top: _Table, default: SwitchParams) -> SwitchParams:
    s = top.sub("switch", ("b1", "b2", "dangerous_reading"))
    if s is None:
        return default
    kw = dict(b1=s.get("b1", ctx.number, default.b1), b2=s.get("b2", ctx.number, default.b2),
              dangerous_reading=s.get("dangerous_reading",
                                      lambda p, x: ctx.choice(p, x, tuple(d.value for d in DangerousReading)),
                                      default.dangerous_reading))
    return _build(ctx, "switch", ("b1", "b2", "dangerous_reading"), SwitchParams, **kw)


def _reference(ctx: _Ctx, top: _Table) -> Reference:
    keys = ("c0", "c1", "A", "w", "phase")
    r = top.get("reference", lambda p, x: ctx.table(p, x, keys + ("line",)))
    if "line" in r:
        clash = [k for k in keys if k in r]
        if clash:
            ctx.fail("reference", sorted(r.data), "give either line or c0 (+ c1, A, w, phase), not both")
        line = r.sub("line", ("start", "heading", "speed"))
        kw = dict(start=tuple(line.get("start", lambda p, x: ctx.vector(p, x, 2))),
                  heading=line.get("heading", ctx.number), speed=line.get("speed", ctx.number))
        return _build(ctx, "reference.line", ("start", "heading", "speed"), Reference.line, **kw)
    kw = {"c0": r.get("c0", ctx.vector, hint="or give reference.line")}
    kw.update({k: r.get(k, ctx.vector) for k in keys[1:] if k in r})
    return _build(ctx, "reference", keys, Reference, **kw)


def _initial(ctx: _Ctx, top: _Table, reference: Reference, default_offset) -> tuple[np.ndarray, np.ndarray, str, Any]:
    """``(eta0, V0, key, value)``: ``key`` and ``value`` say where the state came from (for later errors)."""
    with np.errstate(all="ignore"):
        eta_d, eta_d_dot = (a[0] for a in reference.evaluate(0.0))
    if not (np.all(np.isfinite(eta_d)) and np.all(np.isfinite(eta_d_dot))):
        ctx.fail("reference", {"eta_d(0)": eta_d.tolist(), "eta_d_dot(0)": eta_d_dot.tolist()},
                 "the reference and its rate at t = 0 must be finite")
    i = top.sub("initial", ("eta0", "V0", "offset"))
    if i is not None and "offset" in i:
        if "eta0" in i or "V0" in i:
            ctx.fail("initial", sorted(i.data), "give either offset or eta0 + V0, not both")
        offset, key = i.get("offset", ctx.vector), "initial.offset"
    elif i is not None:
        eta0 = i.get("eta0", ctx.vector, hint="give eta0 + V0, or offset")
        V0 = i.get("V0", ctx.vector, hint="give eta0 + V0, or offset")
        return eta0, V0, "initial.eta0", eta0.tolist()
    else:
        offset, key = np.asarray(default_offset, dtype=float), "initial"
    with np.errstate(all="ignore"):
        eta0 = eta_d + offset
        V0 = earth_to_body(eta0[2], eta_d_dot)
    if not (np.all(np.isfinite(eta0)) and np.all(np.isfinite(V0))):
        ctx.fail(key, offset.tolist(), "eta_d(0) + offset and the matching velocity must be finite")
    return eta0, V0, key, offset.tolist()


def _joystick(ctx: _Ctx, top: _Table) -> tuple[Joystick, np.ndarray]:
    h_raw = top.get("human", lambda p, x: x)
    if not isinstance(h_raw, dict):
        ctx.wrong_type("human", h_raw, "a table")
    if "kind" not in h_raw:
        ctx.missing("human.kind", f"one of {', '.join(_JOYSTICK_KEYS)}")
    kind = ctx.choice("human.kind", h_raw["kind"], tuple(_JOYSTICK_KEYS))
    required, optional = _JOYSTICK_KEYS[kind]
    h = ctx.table("human", h_raw, ("kind",) + required + optional + ("gain",))
    kw: dict[str, Any] = {"kind": kind}
    for k in required + optional:
        if k not in h and k not in required:
            continue
        if k in ("level", "level2", "amplitude"):
            kw[k] = h.get(k, ctx.vector)
        elif k in ("t_start", "t_switch"):
            kw[k] = h.get(k, ctx.nonnegative)
        elif k in ("omega", "phase"):
            kw[k] = h.get(k, ctx.number)
        elif k == "times":
            n_times = len(h.get(k, ctx.array))
            if n_times > _limits.MAX_SEGMENTS:
                ctx.fail("human.times", f"{n_times} entries", f"at most {_limits.MAX_SEGMENTS:,} segments "
                         "(docs/limits.md)")
            kw[k] = h.get(k, lambda p, x: ctx.vector(p, x, None))
            if kw[k].size == 0:
                ctx.fail("human.times", [], "must have at least one entry (starting at 0)")
        elif k == "values":
            rows = h.get(k, ctx.array)
            n = kw["times"].size
            if len(rows) != n:
                ctx.fail("human.values", rows, f"must have one row per entry of human.times ({n}), got {len(rows)}")
            kw[k] = np.array([ctx.vector(f"human.values[{j}]", r) for j, r in enumerate(rows)])
        else:  # every key of _JOYSTICK_KEYS is handled above
            raise AssertionError(f"unhandled joystick key {k!r}")
    joystick = _build(ctx, "human", required + optional, Joystick, **kw)
    gain = h.get("gain", ctx.vector, DEFAULT_GAIN.copy())
    return joystick, gain


def _simulation(ctx: _Ctx, top: _Table) -> SimOptions:
    s = top.sub("simulation", ("t_final", "dt", "control_every"))
    d = SimOptions(t_final=30.0, keep_series=False)
    if s is None:
        return d
    kw = dict(t_final=s.get("t_final", ctx.number, d.t_final), dt=s.get("dt", ctx.number, d.dt),
              control_every=s.get("control_every", ctx.integer, d.control_every))
    steps = kw["t_final"] / kw["dt"]
    where = "simulation.t_final" if "t_final" in s else "simulation.dt"
    if steps > _limits.MAX_RUN_STEPS:
        ctx.fail(where, s.data.get("t_final", kw["t_final"]) if where.endswith("t_final") else s.data["dt"],
                 f"t_final/dt = {kw['t_final']:g}/{kw['dt']:g} = {steps:.3g} steps exceeds the limit "
                 f"{_limits.MAX_RUN_STEPS:,} steps of a run (docs/limits.md); raise dt or shorten the horizon")
    if steps < 1.0:
        ctx.fail(where, s.data.get("t_final", kw["t_final"]) if where.endswith("t_final") else s.data["dt"],
                 f"t_final/dt = {kw['t_final']:g}/{kw['dt']:g} gives no step; t_final must be >= dt")
    opts = _build(ctx, "simulation", tuple(kw), SimOptions, keep_series=False, **kw)
    if opts.control_every > max(1, min(opts.n_steps, MAX_STEPS)):
        ctx.fail("simulation.control_every", opts.control_every,
                 f"must be <= t_final/dt = {opts.n_steps} (a controller period within the horizon)")
    return opts


def _disturbance(ctx: _Ctx, top: _Table) -> Disturbance | None:
    keys = ("constant", "amplitude", "omega", "phase")
    d = top.sub("disturbance", keys)
    if d is None:
        return None
    kw = {k: d.get(k, ctx.vector if k in ("constant", "amplitude") else ctx.number) for k in keys if k in d}
    return _build(ctx, "disturbance", keys, Disturbance, **kw)


def _actuators(ctx: _Ctx, top: _Table) -> np.ndarray | None:
    a = top.sub("actuators", ("limits",))
    if a is None:
        return None
    lim = a.get("limits", ctx.vector)
    for j in np.flatnonzero(~(lim > 0)):
        ctx.fail(f"actuators.limits[{j}]", float(lim[j]), "every limit must be > 0 (N, N, N m)")
    return lim


def _variants(ctx: _Ctx, top: _Table) -> Variants:
    v = top.sub("variants", ("clock", "blend"))
    if v is None:
        return Variants()

    def members(path, value, enum_cls):
        items = ctx.array(path, value)
        if not items:
            ctx.fail(path, value, "must name at least one reading")
        out = []
        for i, x in enumerate(items):
            m = enum_cls(ctx.choice(f"{path}[{i}]", x, tuple(e.value for e in enum_cls)))
            if m in out:
                ctx.fail(f"{path}[{i}]", x, "is listed twice")
            out.append(m)
        return tuple(out)

    d = Variants()
    return Variants(clock=v.get("clock", lambda p, x: members(p, x, ClockMode), d.clock),
                    blend=v.get("blend", lambda p, x: members(p, x, BlendLaw), d.blend))


def _gates(ctx: _Ctx, top: _Table) -> tuple[Gate, ...]:
    if "gate" not in top:
        return DEFAULT_GATES
    items = top.data["gate"]
    if not isinstance(items, list):
        ctx.wrong_type("gate", items, "an array of tables ([[gate]])")
    gates: list[Gate] = []
    for i, item in enumerate(items):
        g = ctx.table(f"gate[{i}]", item, ("claim", "expected"))
        claim = g.get("claim", lambda p, x: ctx.choice(p, x, GATE_CLAIMS))
        expected = Verdict(g.get("expected", lambda p, x: ctx.choice(p, x, _GATE_VERDICTS)))
        for j, prev in enumerate(gates):
            if prev.claim == claim:
                ctx.fail(f"gate[{i}].claim", claim, f"is already gated by gate[{j}]; one gate per claim")
        gates.append(Gate(claim=claim, expected=expected))
    return tuple(gates)


#: the ``[variants]`` entries each gated invariance reading needs (usv_verify.claims.user_claims runs a
#: reading only when [variants] selects it)
_READING_NEEDS = {"thm3.invariance": (("clock", "restart"), ("blend", "consistent")),
                  "thm3.invariance.global-clock": (("clock", "global"),),
                  "thm3.invariance.printed-eq46": (("blend", "printed-eq46"),)}


def _check_gated_readings(ctx: _Ctx, variants: Variants, gates: tuple[Gate, ...]) -> None:
    """A ``[[gate]]`` may not name a reading that ``[variants]`` leaves out (claims, report and check
    would not run it)."""
    for i, g in enumerate(gates):
        for table, value in _READING_NEEDS.get(g.claim, ()):
            if value not in {m.value for m in getattr(variants, table)}:
                ctx.fail(f"gate[{i}].claim", g.claim, f"gates a reading that [variants] leaves out: variants.{table} "
                         f"must list {value!r} (claims, report and check run only the readings [variants] selects)")


def _check_initial(ctx: _Ctx, key: str, shown: Any, P: Polytope, design: FtppcDesign, reference: Reference,
                   eta0: np.ndarray, V0: np.ndarray) -> None:
    """The initial state lies in P_a, and Remark 6 holds at t = 0 (``|z| < k`` at both levels)."""
    with np.errstate(all="ignore"):
        values = P.values(eta0)
    scale = P.row_norms
    if not np.all(values <= 0.0):
        j = int(np.argmax(values / scale))
        ctx.fail(key, shown, f"the initial state eta0 = {_show(eta0.tolist())} lies outside the set {P.name}: "
                 f"row {j} gives S[{j}] . eta0 + T[{j}] = {values[j]:.6g} > 0")
    with np.errstate(all="ignore"):
        eta_d, eta_d_dot = reference.evaluate(0.0)
        e, v = eta0[None, :], V0[None, :]
        state = design.engage(design.initial_state(1), np.array([True]), 0.0, e, v, eta_d, eta_d_dot,
                              restart_clock=False, init=FilterInit.ALPHA)
        out = design.output(0.0, e, v, eta_d, eta_d_dot, state)
    g = design.gains
    dofs = {"eta": ("x", "y", "phi"), "V": ("u", "v", "r")}
    for level, z, k, err, psi in (("eta", out.z_eta[0], g.k_eta, out.e_eta[0], out.psi_eta[0]),
                                  ("V", out.z_V[0], g.k_V, out.e_V[0], out.psi_V[0])):
        bad = np.flatnonzero(~(np.abs(z) < k))
        if bad.size:
            j = int(bad[0])
            zj = "undefined (|e| >= psi, outside the funnel)" if not np.isfinite(z[j]) else f"{abs(z[j]):.6g}"
            if key == "initial.eta0" and level == "V":
                key, shown = "initial.V0", V0.tolist()
            ctx.fail(key, shown,
                     f"Remark 6 fails at t = 0: |z_{level}[{dofs[level][j]}]| = {zj} >= k_{level} = {k:g} "
                     f"(|e_{level}| = {abs(err[j]):.6g}, psi_{level}(0) = {psi[j]:.6g}); start closer to the "
                     f"reference or raise controller.k_{level}")
    if not bool(out.valid[0]):
        ctx.fail(key, shown, "the controller output at t = 0 is not finite")


def _scenario_config(ctx: _Ctx, data: dict, text: str, sha256: str) -> ScenarioConfig:

    if "schema" not in data:
        ctx.missing("schema", f"must be {SCHEMA!r}")
    schema = ctx.string("schema", data["schema"])
    if schema != SCHEMA:
        ctx.fail("schema", schema, f"must be {SCHEMA!r} (this version of usv-verify reads only that schema)")
    top = _Table(ctx, "", data, _TOP_KEYS)
    name = top.get("name", lambda p, x: ctx.text(p, x, max_chars=_limits.MAX_NAME_CHARS, required=True))
    description = top.get("description", lambda p, x: ctx.text(p, x, max_chars=_limits.MAX_DESCRIPTION_CHARS), "")
    figure = top.get("figure", lambda p, x: ctx.text(p, x, max_chars=_limits.MAX_NAME_CHARS), "")

    plant = top.get("plant", lambda p, x: _vessel(ctx, p, x, CYBERSHIP2), CYBERSHIP2)
    design = _controller(ctx, top, plant)
    P = _polytope(ctx, top)
    n_groups = _check_set(ctx, P, "set.S" if "S" in top.data["set"] else "set")
    need = _limits.run_memory_estimate(_limits.MEMORY_CHECK_BATCH, n_groups)
    if need > _limits.MAX_RUN_BYTES:
        ctx.fail("set", f"{n_groups} groups", f"a batch of {_limits.MEMORY_CHECK_BATCH} runs would need about "
                 f"{need / 2**20:.0f} MiB (limit {_limits.MAX_RUN_BYTES / 2**20:.0f} MiB; docs/limits.md)")
    switch = _switch(ctx, top, PAPER_SWITCH)
    reference = _reference(ctx, top)
    eta0, V0, init_key, init_value = _initial(ctx, top, reference, INITIAL_OFFSET)
    joystick, gain = _joystick(ctx, top)
    sim = _simulation(ctx, top)
    disturbance = _disturbance(ctx, top)
    limits = _actuators(ctx, top)
    variants = _variants(ctx, top)
    gates = _gates(ctx, top)
    _check_gated_readings(ctx, variants, gates)
    _check_initial(ctx, init_key, init_value, P, design, reference, eta0, V0)

    fields = dict(name=name, description=description, figure=figure, polytope=P, reference=reference,
                  joystick=joystick, eta0=eta0, V0=V0, t_final=sim.t_final, dt=sim.dt,
                  control_every=sim.control_every, switch=switch, controller=design, plant=plant,
                  joystick_gain=gain, actuator_limits=limits)
    if disturbance is not None:
        fields["disturbance"] = disturbance
    scenario = Scenario(**fields)
    _build(ctx, "", (), scenario.problem)  # the simulator's own consistency checks
    requirements = read_requirements(top.data.get("requirement"), ctx.fail, sim.dt * sim.control_every)
    return ScenarioConfig(scenario=scenario, variants=variants, gates=gates, source=ctx.source,
                          sha256=sha256, text=text, requirements=requirements)


# --------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------


def _is_path(x: object) -> bool:
    if isinstance(x, os.PathLike):
        return True
    # a scenario needs several key/value pairs, and TOML puts each on its own line: one line is a path
    return isinstance(x, str) and "\n" not in x


def _parse(src: str, raw: bytes, text: str) -> dict:
    """The TOML document, its nesting bounded before and after the parser (which recurses)."""
    depth = _limits.text_nesting(raw, "toml")
    if depth > _limits.MAX_NESTING:
        raise ConfigError(src, "", None, f"arrays or inline tables are nested {depth} deep; at most "
                          f"{_limits.MAX_NESTING} levels (docs/limits.md)", show_value=False)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(src, "", None, f"TOML syntax error: {err}", show_value=False) from None
    except RecursionError:
        raise ConfigError(src, "", None, f"nested too deep for the TOML parser; at most {_limits.MAX_NESTING} "
                          "levels (docs/limits.md)", show_value=False) from None
    deep = _limits.tree_too_deep(data, _limits.MAX_NESTING)
    if deep is not None:
        raise ConfigError(src, deep, None, f"nested more than {_limits.MAX_NESTING} levels deep (docs/limits.md)",
                          show_value=False)
    return data


def load_scenario(path_or_text: str | os.PathLike, *, source: str = "<file>") -> ScenarioConfig:
    """Read and validate one scenario file.

    Parameters
    ----------
    path_or_text : str or os.PathLike
        A path (any ``os.PathLike``, or a string without a newline) or the
        TOML text itself (a string with newlines; a valid scenario always has some).
    source : str
        Name used in error messages; for a path, the path itself unless given.

    Returns
    -------
    ScenarioConfig

    Raises
    ------
    ConfigError
        For every problem (unreadable file, TOML syntax, unknown or missing key,
        wrong type, value out of range, empty set, initial state outside the
        set, Remark 6 at t = 0), with a one-line message.
    """
    if _is_path(path_or_text):
        path = Path(path_or_text)
        src = str(path) if source == "<file>" else source
        try:
            raw = _limits.read_bounded(path, _limits.MAX_FILE_BYTES, "file")
        except _limits.FileRefused as err:
            raise ConfigError(src, "", None, err.reason, show_value=False) from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ConfigError(src, "", None, f"the file is not UTF-8 ({err.reason} at byte {err.start})",
                              show_value=False) from None
    elif isinstance(path_or_text, str):
        src, text = source, path_or_text
        raw = text.encode("utf-8", errors="surrogatepass")
        if len(raw) > _limits.MAX_FILE_BYTES:
            raise ConfigError(src, "", None, f"the scenario text has {len(raw)} bytes; at most "
                              f"{_limits.MAX_FILE_BYTES} are read (docs/limits.md)", show_value=False)
    else:
        raise ConfigError(source, "", path_or_text, "load_scenario needs a path or the TOML text (a str)")
    ctx = _Ctx(src)
    data = _parse(src, raw, text)
    return _scenario_config(ctx, data, text, hashlib.sha256(raw).hexdigest())
