"""Each table of a scenario file to its library object: plant (eq. 2), envelopes (eq. 7), controller, set, ...

``[plant]`` and ``[controller.model]`` (:class:`~usv_verify.model.plant.VesselParams`),
``[envelope.eta]``/``[envelope.V]`` (eq. 7 or exponential), ``[controller]``
(gains, filter), ``[set]`` (``P_a``, eq. 18: ``S + T`` or a box), ``[switch]``
(eq. 20, 47-48), ``[reference]``, ``[initial]``, ``[human]`` (the joystick),
``[simulation]``, ``[disturbance]`` and ``[actuators]``; tables left out take
the paper's values (section IV). Each reads through a
:class:`~usv_verify.scenarios.toml_reader._Ctx` and builds with the library's
own validators (:func:`~usv_verify.scenarios.toml_reader._build`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from usv_verify import _validate as _limits
from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import FtppcDesign, FtppcGains, TermForm
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import DEFAULT_GAIN, Joystick, JoystickKind
from usv_verify.model.performance import PAPER_ENVELOPE, ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import VesselParams, earth_to_body
from usv_verify.model.reference import Reference
from usv_verify.model.shared import DangerousReading, SwitchParams
from usv_verify.sim.types import MAX_STEPS, SimOptions

from .toml_reader import _build, _Ctx, _Table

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

