"""Witness validation: before a replay, check that a witness is one of its claim's.

A witness file (written by ``usv-verify claims --witness-dir``) is
``{"claim_id": ..., "witness": {...}}``. :func:`validate_witness` checks, in
this order, and raises :class:`~usv_verify.errors.WitnessError` ``(field, rule)``
for the first rule broken (``usv-verify replay`` prints it on one line and
exits 2):

1. the file has exactly the keys ``claim_id`` and ``witness``, the claim id is a
   registered one, ``witness`` is an object whose own ``claim_id`` (if any) is
   the same;
2. the witness has the fields of its claim's :class:`WitnessShape` (none
   missing, none unknown) with the generic types: ``scenario`` a known
   scenario name, ``variant`` an object with a string ``name``, ``seed`` an
   integer or null, ``refine`` an integer >= 1;
3. every number under the replay inputs (``input``, ``case``, ``domain``) is
   finite (no NaN, no infinity, no ``"nan"`` strings);
4. the witness's ``scenario`` and ``variant`` are the claim's (from
   :func:`claim_context`);
5. the claim's own hook ``Claim.validate(witness)``, if any: its premise and
   domain (e.g. Theorem 1: the initial state satisfies Remark 6).

Writing a hook
--------------
A hook is ``validate(witness: dict) -> None`` passed as ``claim(..., validate=hook)``;
it raises ``WitnessError(field, rule)`` and returns nothing. The helpers below
keep hooks short::

    def _validate_inv(w):
        case = require(w, "case", dict, where="witness")
        x0 = vector(case, "eta0", 3, where="witness.case")
        for i, u in enumerate(vector(case, "levers", None, where="witness.case")):
            in_range(u, -1.0, 1.0, f"witness.case.levers[{i}]")

A claim that wants its witnesses' ``scenario``/``variant`` pinned passes
``context={"scenario": NAME, "variant": VARIANT_NAME}`` to :func:`claim`
(:func:`claim_context` derives it from the tags of the invariance claims until
they do), and a :class:`WitnessShape` with ``witness_shape=``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

from usv_verify import _validate as _limits
from usv_verify.errors import UnknownName, WitnessError

__all__ = [
    "WitnessShape", "PROPERTY_SHAPE", "DEFAULT_SHAPE", "validate_witness", "claim_context",
    "require", "number", "vector", "in_range", "WitnessError", "read_witness_file",
]


@dataclass(frozen=True)
class WitnessShape:
    """The fields a witness of a claim has: ``required`` ones and ``optional`` ones; no others."""

    required: frozenset[str]
    optional: frozenset[str] = frozenset()

    @classmethod
    def of(cls, required, optional=()) -> "WitnessShape":
        return cls(frozenset(required), frozenset(optional))

    def extend(self, optional=()) -> "WitnessShape":
        return WitnessShape(self.required, self.optional | frozenset(optional))


#: what :func:`usv_verify.claims.runner.property_check` writes
PROPERTY_SHAPE = WitnessShape.of({"claim_id", "input"}, {"message", "profile", "seed", "replay"})
#: claims without a shape of their own: the fields any witness of the suite uses (the symbolic and
#: certificate claims write theirs without ``claim_id``)
DEFAULT_SHAPE = WitnessShape.of(set(), {
    "claim_id", "input", "message", "profile", "seed", "replay", "scenario", "variant", "domain", "case", "refine",
    "bound", "measured", "batch_draw", "batch_index", "status", "breach", "max_abs_z_eta", "max_abs_z_V",
    "integrator", "continuous_status", "sampled_t_stop", "max_abs_error_after_T_limit_stable",
    "max_abs_error_after_T_guard", "guard_run_status", "ratio", "criterion",
    # feasibility / symbolic witnesses are evidence, not replays; listed so their files still validate
    "y", "rows", "S_T_y", "T_T_y", "excluded_radius", "meaning", "direction", "point", "S_d", "eta",
    "violated_rows", "row_values", "n_violated", "n", "active_rows", "near_rows", "b2", "groups_containing",
    "rank_S", "rank_ST", "common_point", "row_values_at_point", "in_P", "uncovered_rows", "n_groups", "C(m,n)",
    "reason", "m", "residual", "residual_value", "lhs_value", "rhs_value", "limit", "limit_value",
})

_REPLAY_INPUTS = ("input", "case", "domain", "integrator")


def read_witness_file(path: str | os.PathLike) -> Any:
    """The JSON content of a witness file, read with the limits of docs/limits.md
    (:func:`usv_verify._validate.read_json`: a regular file of at most 1 MB, UTF-8, nesting bounded
    before the parser, no NaN or infinity). Raises :class:`WitnessError` with field ``(file)``."""
    try:
        return _limits.read_json(path, "witness file")
    except _limits.FileRefused as err:
        _fail("(file)", str(err))


def _fail(field: str, rule: str):
    raise WitnessError(field, rule)


def require(doc: dict, key: str, kind: type | tuple[type, ...] | None = None, *, where: str = "witness") -> Any:
    """``doc[key]``, which must exist (and be of ``kind``); else ``WitnessError(where.key, ...)``."""
    field = f"{where}.{key}"
    if not isinstance(doc, dict) or key not in doc:
        _fail(field, "is missing")
    val = doc[key]
    if kind is not None and (not isinstance(val, kind) or (isinstance(val, bool) and bool not in _kinds(kind))):
        names = " or ".join(k.__name__ for k in _kinds(kind))
        _fail(field, f"must be of type {names}, got {type(val).__name__}")
    return val


def _kinds(kind) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def number(doc: dict, key: str, *, where: str = "witness") -> float:
    """``doc[key]`` as a finite float (ints allowed, booleans not)."""
    val = require(doc, key, (int, float), where=where)
    if not math.isfinite(val):
        _fail(f"{where}.{key}", "must be a finite number")
    return float(val)


def vector(doc: dict, key: str, length: int | None, *, where: str = "witness") -> list[float]:
    """``doc[key]`` as a list of finite numbers (of ``length`` if given)."""
    val = require(doc, key, list, where=where)
    field = f"{where}.{key}"
    if length is not None and len(val) != length:
        _fail(field, f"must have {length} entries, got {len(val)}")
    for i, x in enumerate(val):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            _fail(f"{field}[{i}]", f"must be a finite number, got {x!r}")
    return [float(x) for x in val]


def in_range(x: float, lo: float, hi: float, field: str, *, lo_open: bool = False, hi_open: bool = False) -> float:
    """``x`` in the interval from ``lo`` to ``hi`` (closed unless ``*_open``)."""
    ok_lo = x > lo if lo_open else x >= lo
    ok_hi = x < hi if hi_open else x <= hi
    if not (ok_lo and ok_hi):
        _fail(field, f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}, got {x!r}")
    return x


def _finite_tree(x: Any, field: str) -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            _finite_tree(v, f"{field}.{k}")
    elif isinstance(x, list):
        if len(x) > _limits.MAX_WITNESS_ARRAY:
            _fail(field, f"has {len(x)} entries; at most {_limits.MAX_WITNESS_ARRAY:,} (docs/limits.md)")
        for i, v in enumerate(x):
            _finite_tree(v, f"{field}[{i}]")
    elif isinstance(x, float) and not math.isfinite(x):
        _fail(field, "must be a finite number")
    elif isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) > _limits.MAX_WITNESS_MAGNITUDE:
        _fail(field, f"must have magnitude at most {_limits.MAX_WITNESS_MAGNITUDE:g} (no input of a claim's domain is "
                     f"larger; docs/limits.md), got {x:.6g}" if isinstance(x, float) or abs(x) < 10**300 else
              f"must have magnitude at most {_limits.MAX_WITNESS_MAGNITUDE:g} (docs/limits.md)")
    elif isinstance(x, str) and x.strip().lower() in ("nan", "inf", "-inf", "+inf", "infinity", "-infinity"):
        _fail(field, f"must be a finite number, got the string {x!r}")


def _steps_tree(x: Any, field: str) -> None:
    """Every object under the replay inputs with a numeric ``t_final`` and ``dt`` (a run's horizon and
    step) asks for at least one and at most ``MAX_RUN_STEPS`` steps (docs/limits.md)."""
    stack = [(x, field)]
    while stack:
        node, where = stack.pop()
        if isinstance(node, dict):
            t, dt = node.get("t_final"), node.get("dt")
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (t, dt)) and dt > 0 and t > 0:
                steps = t / dt
                if not 1.0 <= steps <= _limits.MAX_RUN_STEPS:
                    _fail(f"{where}.dt", f"t_final/dt = {t:g}/{dt:g} = {steps:.3g} steps; a replay runs at least 1 and "
                                         f"at most {_limits.MAX_RUN_STEPS:,} (docs/limits.md)")
            stack.extend((v, f"{where}.{k}") for k, v in node.items() if isinstance(v, (dict, list)))
        elif isinstance(node, list):
            stack.extend((v, f"{where}[{i}]") for i, v in enumerate(node) if isinstance(v, (dict, list)))


def claim_context(c) -> dict[str, str]:
    """The scenario and variant a claim's witnesses must carry: ``c.context``, else derived from the
    ``set:`` and ``reading:`` tags of an invariance claim (``study:invariance``)."""
    ctx = dict(getattr(c, "context", None) or {})
    if ctx:
        return ctx
    if "study:invariance" in c.tags and c.tag("set") and c.tag("reading"):
        from usv_verify.scenarios.shipped import PAPER_SCENARIOS
        names = [n for n, sc in PAPER_SCENARIOS.items() if sc.polytope.name == c.tag("set")]
        if len(names) == 1:
            ctx["scenario"] = names[0]
        ctx["variant"] = c.tag("reading")
    return ctx


def claim_shape(c) -> WitnessShape:
    shape = getattr(c, "witness_shape", None)
    if shape is not None:
        return shape
    if getattr(c.method, "value", None) == "property-based":
        return PROPERTY_SHAPE
    return DEFAULT_SHAPE


def validate_witness(doc: Any, claim=None):
    """Validate a witness file's content ``doc``; returns ``(claim, witness)``.

    ``claim`` (optional) is the claim the witness must belong to; by default the
    registered claim named by ``doc["claim_id"]``. Raises :class:`WitnessError`, its
    message one bounded line (at most about 700 characters, control characters escaped).
    """
    try:
        return _validate_witness(doc, claim)
    except WitnessError as err:
        field, rule = str(err.field), str(err.rule)
        if len(field) > 200 or len(rule) > 500 or _limits.refused_character(field + rule) is not None:
            raise WitnessError(_limits.printable(field, 200), _limits.printable(rule, 500)) from None
        raise


def _validate_witness(doc: Any, claim=None):
    from .registry import get_claim
    deep = _limits.tree_too_deep(doc, _limits.MAX_NESTING)
    if deep is not None:
        _fail(deep, f"is nested more than {_limits.MAX_NESTING} levels deep (docs/limits.md)")
    if not isinstance(doc, dict):
        _fail("(file)", f"must be a JSON object with keys 'claim_id' and 'witness', got {type(doc).__name__}")
    for key in ("claim_id", "witness"):
        if key not in doc:
            _fail(key, "is missing")
    extra = sorted(set(doc) - {"claim_id", "witness"})
    if extra:
        _fail(extra[0], "is not a field of a witness file (allowed: claim_id, witness)")
    cid = doc["claim_id"]
    if not isinstance(cid, str):
        _fail("claim_id", f"must be a string, got {type(cid).__name__}")
    if claim is None:
        try:
            claim = get_claim(cid)
        except UnknownName:
            _fail("claim_id", f"must be a registered claim id, got {cid!r} (see `usv-verify claims --list`)")
    elif cid != claim.id:
        _fail("claim_id", f"must be {claim.id!r}, got {cid!r}")
    w = doc["witness"]
    if not isinstance(w, dict):
        _fail("witness", f"must be an object, got {type(w).__name__}")
    if "claim_id" in w and w["claim_id"] != cid:
        _fail("witness.claim_id", f"must equal the file's claim_id {cid!r}, got {w['claim_id']!r}")
    shape = claim_shape(claim)
    if claim.replay is None and getattr(claim, "witness_shape", None) is None:
        # evidence only (certificates, symbolic counterexamples): any fields; replay refuses it by name
        shape = WitnessShape.of(set(), set(w))
    for key in sorted(shape.required):
        if key not in w:
            _fail(f"witness.{key}", f"is missing (a {claim.id} witness has {', '.join(sorted(shape.required))})")
    unknown = sorted(set(w) - shape.required - shape.optional)
    if unknown:
        _fail(f"witness.{unknown[0]}", f"is not a field of a {claim.id} witness")
    _generic_types(w)
    for key in _REPLAY_INPUTS:
        if key in w:
            _finite_tree(w[key], f"witness.{key}")
            _steps_tree(w[key], f"witness.{key}")
    ctx = claim_context(claim)
    if "scenario" in ctx and "scenario" in w and w["scenario"] != ctx["scenario"]:
        _fail("witness.scenario", f"must be the claim's scenario {ctx['scenario']!r}, got {w['scenario']!r}")
    if "variant" in ctx and "variant" in w:
        name = w["variant"]["name"] if isinstance(w["variant"], dict) else w["variant"]
        if name != ctx["variant"]:
            _fail("witness.variant.name", f"must be the claim's variant {ctx['variant']!r}, got {name!r}")
    if claim.validate is not None:
        claim.validate(w)
    for tag, rule in INPUT_RULES.items():
        if tag in claim.tags:
            rule(w)
    return claim, w


def _margins_input(w: dict) -> None:
    """``margins.settled``: the channel whose loop gain is scaled (surge / sway / yaw force) and the
    factor, in (0, 1000]; the design is the paper's (the replay recomputes it)."""
    inp = require(w, "input", dict)
    unknown = sorted(set(inp) - {"channel", "gain_factor", "design", "phase_margin_deg"})
    if unknown:
        _fail(f"witness.input.{unknown[0]}", "is not a field of a margins.settled witness input")
    from usv_verify.analyses.margins.loops import CHANNELS
    ch = require(inp, "channel", str, where="witness.input")
    if ch not in CHANNELS:
        _fail("witness.input.channel", f"must be one of {', '.join(CHANNELS)}, got {ch!r}")
    if "phase_margin_deg" not in inp:
        in_range(number(inp, "gain_factor", where="witness.input"), 0.0, 1e3, "witness.input.gain_factor",
                 lo_open=True)
    if "design" in inp and require(inp, "design", str, where="witness.input") != "FTPPC":
        _fail("witness.input.design", f"must be 'FTPPC' (the paper design the claim linearizes), got {inp['design']!r}")


_SYMBOL = __import__("re").compile(r"[A-Za-z_][A-Za-z0-9_]{0,31}")


def _symbolic_point(w: dict) -> None:
    """``sym.*``: the point where the residual is evaluated is an object of at most 16 symbols (names
    of at most 32 characters), each a finite number."""
    if "point" not in w:
        return
    point = require(w, "point", dict)
    if len(point) > 16:
        _fail("witness.point", f"has {len(point)} entries; a residual of this suite has at most 16 symbols")
    for k in point:
        if not _SYMBOL.fullmatch(k):
            _fail("witness.point", f"key {k[:40]!r} is not a symbol name (letters, digits, _; at most 32)")
        number(point, k, where="witness.point")


def _ray(w: dict) -> None:
    """``assumption.compact/*``: an unboundedness ray is a point and a direction, 3 finite numbers each."""
    if "direction" in w:
        vector(w, "direction", 3)
        vector(w, "point", 3)


#: witness-input rules for claims whose module gives no ``validate`` hook, by a tag of the claim (its
#: family, on every scenario; ``study:derivation`` for the symbolic derivations); run after the generic
#: rules and the claim's own hook
INPUT_RULES: dict[str, Any] = {"family:margins.settled": _margins_input, "study:derivation": _symbolic_point,
                               "family:assumption.compact": _ray}


def _generic_types(w: dict) -> None:
    if "scenario" in w:
        from usv_verify.scenarios.shipped import PAPER_SCENARIOS
        sc = require(w, "scenario", str)
        if sc not in PAPER_SCENARIOS:
            _fail("witness.scenario", f"must be a known scenario ({', '.join(PAPER_SCENARIOS)}), got {sc!r}")
    if "variant" in w:
        var = w["variant"]
        if isinstance(var, dict):
            require(var, "name", str, where="witness.variant")
        elif not isinstance(var, str):
            _fail("witness.variant", f"must be an object with a name (or a name), got {type(var).__name__}")
    if "seed" in w and w["seed"] is not None:
        require(w, "seed", int)
    if "refine" in w:
        r = require(w, "refine", int)
        if r < 1:
            _fail("witness.refine", f"must be an integer >= 1, got {r}")
    for key in ("input", "case", "domain"):
        if key in w and w[key] is None:
            _fail(f"witness.{key}", "must not be null")
