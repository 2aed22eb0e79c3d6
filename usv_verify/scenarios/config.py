"""Scenario files: TOML (schema ``usv-verify.scenario/1``) read strictly into a :class:`Scenario`.

A scenario file states everything one case needs -- plant, envelopes,
controller, admissible set, switch, reference, initial state, human input,
simulation horizon, disturbance, actuator limits -- plus which readings the
invariance analysis should check (``[variants]``) and which verdicts a run is
gated on (``[[gate]]``). Tables left out take the paper's values (section IV)
and CyberShip II; ``[set]``, ``[reference]`` and ``[human]`` are required.
The four shipped files ``usv_verify/scenarios/files/*.toml`` are the paper's
cases (:data:`usv_verify.scenarios.shipped.PAPER_SCENARIOS` is loaded from them).

Validation is strict and total: every problem raises :class:`~.config_errors.ConfigError`
with a one-line message naming the file, the key path (``set.S[2][1]``,
``controller.filter.tau_f``, ``gate[0].expected``), the value and what is
allowed. Unknown keys are errors (the message lists the valid keys of that
table), booleans are not numbers, NaN is never a number and ``inf`` only
where it means "no bound" (``set.lower``/``set.upper``). Beyond the types,
the loader checks what makes a scenario meaningful:

* the limits of docs/limits.md before any parsing or work (a regular file of at most 1 MB,
  nesting at most 32 deep, at most 24 constraint rows, 1 to 1,000,000 steps, ...), and every
  number within its range of :data:`~.toml_reader.PARAMETER_RANGES`, the error naming the key as written;
* names and descriptions without control, format, bidirectional-override or line/paragraph
  separator characters (Unicode Cc, Cf, Zl, Zp; the code point is named);
* every parameter against the library's own validators (``p`` odd, ``d >= p``,
  ``b2 > b1 > 0``, ``dt > 0``, the simulator's step limit, ...);
* the set has at least one invertible constraint group (Remark 4) and is nonempty (a group's
  vertex inside the set proves it; otherwise a linear program, scipy's HiGHS, decides);
* the initial state lies in the set;
* Remark 6 at ``t = 0``: the controller engaged at the initial state has
  ``|z_eta(0)| < k_eta`` and ``|z_V(0)| < k_V``.

This module holds the entry point (:func:`load_scenario`) and what it returns
(:class:`ScenarioConfig`); the rest is one concept a module:
:mod:`.config_errors` (:class:`~.config_errors.ConfigError`, the one-line message),
:mod:`.toml_reader` (the typed, strict reading of the TOML document and
:data:`~.toml_reader.PARAMETER_RANGES`), :mod:`.config_tables` (each table to its
library object), :mod:`.gates` (``[variants]`` and ``[[gate]]``) and
:mod:`.config_checks` (the set nonempty by a vertex or an LP, the initial state and
Remark 6).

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

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from usv_verify import _validate as _limits
from usv_verify.model.plant import CYBERSHIP2

from .config_checks import _check_initial, _check_set
from .config_errors import ConfigError
from .config_tables import (
    _actuators, _controller, _disturbance, _initial, _joystick, _polytope, _reference, _simulation, _switch, _vessel,
)
from .gates import Gate, Variants, _check_gated_readings, _gates, _variants
from .requirements import Requirement, read_requirements
from .scenario import INITIAL_OFFSET, PAPER_SWITCH, Scenario
from .toml_reader import _Ctx, _Table, _build, _parse

__all__ = ["SCHEMA", "ScenarioConfig", "load_scenario"]

SCHEMA = "usv-verify.scenario/1"

_TOP_KEYS = ("schema", "name", "description", "figure", "plant", "envelope", "controller", "set", "switch",
             "reference", "initial", "human", "simulation", "disturbance", "actuators", "variants", "gate",
             "requirement")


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
