"""The ``[[requirement]]`` tables of a scenario file: the user's own properties, in STL.

::

    [[requirement]]
    id = "stay-in-set"              # required: 1-64 characters of A-Z a-z 0-9 _ . -, starting alphanumeric
    mode = "shared"                 # required: auto | human | shared (who drives the runs it is checked on)
    stl = "always (margin >= 0)"    # required: the formula (usv_verify.scenarios.stl_syntax)
    expected = "not-refuted"        # optional: not-refuted | falsified | inconclusive; makes it a gated claim
    description = "..."             # optional

The formula is parsed when the file is loaded, so a bad one fails ``validate`` and every command
that loads the file (exit 2), naming ``requirement[i].stl``, the column and what was expected there.
Beyond the syntax the loader checks what makes a requirement meaningful on this scenario: every
interval holds at least one controller sample (the monitor's sample period is the file's
controller period ``dt * control_every``), and signals that are never defined in the mode
(``psi_*``, ``z_*`` in human mode: the autonomy never runs) are refused. Each requirement becomes
a claim ``req.<id>/<scenario name>`` (:mod:`usv_verify.claims.requirement_claims`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Callable

from usv_verify.errors import InvalidParameter

from .stl_syntax import Formula, StlSyntaxError, intervals_of, parse, sample_bounds, signals_of

__all__ = ["Requirement", "REQUIREMENT_KEYS", "REQUIREMENT_MODES", "REQUIREMENT_EXPECTED", "read_requirements"]

REQUIREMENT_KEYS = ("id", "mode", "stl", "expected", "description")
REQUIREMENT_MODES = ("auto", "human", "shared")
#: what a simulation campaign can conclude (``proved`` needs a proof, not a search)
REQUIREMENT_EXPECTED = ("not-refuted", "falsified", "inconclusive")
_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
#: signals that no run in human mode defines (the autonomy's controller never runs)
_AUTONOMY_ONLY = ("psi_x", "psi_y", "psi_phi", "z_eta_x", "z_eta_y", "z_eta_phi", "z_V_u", "z_V_v", "z_V_r")


@dataclass(frozen=True, kw_only=True)
class Requirement:
    """One ``[[requirement]]``: ``formula`` is the parsed ``stl``; ``expected`` None when not gated."""

    id: str
    mode: str
    stl: str
    formula: Formula
    expected: str | None = None
    description: str = ""

    @property
    def gated(self) -> bool:
        return self.expected is not None


Fail = Callable[..., Any]  # fail(path, value, allowed) raises


def _string(fail: Fail, path: str, value: object) -> str:
    if not isinstance(value, str):
        fail(path, value, f"must be a string, got {type(value).__name__}")
    return value


def _choice(fail: Fail, path: str, value: object, choices: tuple[str, ...]) -> str:
    s = _string(fail, path, value)
    if s not in choices:
        fail(path, value, f"must be one of {', '.join(repr(c) for c in choices)}")
    return s


def _one(fail: Fail, i: int, item: object, period: float) -> Requirement:
    where = f"requirement[{i}]"
    if not isinstance(item, dict):
        fail(where, item, "must be a table ([[requirement]])")
    for key in item:
        if key not in REQUIREMENT_KEYS:
            fail(f"{where}.{key}", item[key], f"unknown key; valid keys at {where}: {', '.join(REQUIREMENT_KEYS)}")
    for key in ("id", "mode", "stl"):
        if key not in item:
            fail(f"{where}.{key}", None, "required key is missing", show_value=False)
    rid = _string(fail, f"{where}.id", item["id"])
    if not _ID_RE.fullmatch(rid):
        fail(f"{where}.id", rid, "must be 1-64 characters of A-Z a-z 0-9 _ . - starting with a letter or digit "
                                 "(it becomes the claim id req.<id>/<scenario>)")
    mode = _choice(fail, f"{where}.mode", item["mode"], REQUIREMENT_MODES)
    text = _string(fail, f"{where}.stl", item["stl"])
    try:
        formula = parse(text)
    except StlSyntaxError as err:
        fail(f"{where}.stl", text, str(err))
    for lo, hi in intervals_of(formula):
        try:
            sample_bounds(lo, hi, period)
        except InvalidParameter:
            fail(f"{where}.stl", text, f"the interval [{lo:g}, {hi:g}] s holds no controller sample (the monitor "
                                       f"samples every dt * control_every = {period:g} s); widen it")
    if mode == "human":
        bad = [s for s in signals_of(formula) if s in _AUTONOMY_ONLY]
        if bad:
            fail(f"{where}.stl", text, f"the signal {bad[0]!r} is never defined in human mode (the autonomy's "
                                       f"controller never runs); use mode 'auto' or 'shared'")
    expected = None
    if "expected" in item:
        expected = _choice(fail, f"{where}.expected", item["expected"], REQUIREMENT_EXPECTED)
    description = _string(fail, f"{where}.description", item["description"]) if "description" in item else ""
    return Requirement(id=rid, mode=mode, stl=text, formula=formula, expected=expected, description=description)


def read_requirements(raw: object, fail: Fail, period: float) -> tuple[Requirement, ...]:
    """The ``[[requirement]]`` array ``raw`` (None when absent) of a file whose controller period is
    ``period`` (s); ``fail(path, value, allowed, show_value=True)`` raises the loader's error."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        fail("requirement", raw, "must be an array of tables ([[requirement]])")
    if not (isinstance(period, (int, float)) and period > 0):
        raise InvalidParameter("period", period, "must be > 0 (s)")
    out: list[Requirement] = []
    for i, item in enumerate(raw):
        req = _one(fail, i, item, float(period))
        for j, prev in enumerate(out):
            if prev.id == req.id:
                fail(f"requirement[{i}].id", req.id, f"is already used by requirement[{j}]; ids are unique")
        out.append(req)
    return tuple(out)
