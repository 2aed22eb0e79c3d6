"""The strict, typed reading of a scenario file's TOML document: key paths, types, ranges, unknown keys.

:func:`_parse` bounds the nesting before and after ``tomllib``; a :class:`_Ctx`
reads scalars, arrays and tables (:class:`_Table`: unknown keys are errors,
with the valid keys and a "did you mean") and raises
:class:`~usv_verify.scenarios.config_errors.ConfigError` with the key path;
every number is checked against :data:`PARAMETER_RANGES` (docs/limits.md);
:func:`_build` maps the library's own :class:`~usv_verify.errors.InvalidParameter`
to the key it came from.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from typing import Any, Callable

import numpy as np

from usv_verify import _validate as _limits
from usv_verify.errors import InvalidParameter

from .config_errors import ConfigError

__all__ = ["PARAMETER_RANGES"]

_MISSING = object()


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


def _parse(src: str, raw: bytes, text: str) -> dict:
    """The TOML document, its nesting bounded before and after the parser (which recurses)."""
    depth = _limits.text_nesting(raw, "toml")
    if depth > _limits.MAX_NESTING:
        raise ConfigError(src, "", None, f"arrays or inline tables are nested {depth} deep; at most "
                          f"{_limits.MAX_NESTING} levels (docs/limits.md)", show_value=False)
    values = _limits.toml_value_count(raw)
    if values > _limits.MAX_TOML_VALUES:
        raise ConfigError(src, "", None, f"{values} values (array entries and keys); at most "
                          f"{_limits.MAX_TOML_VALUES} (docs/limits.md)", show_value=False)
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

