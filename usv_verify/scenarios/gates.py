"""What to check on a scenario and which verdicts gate it: ``[variants]`` and ``[[gate]]`` (Theorem 3's readings).

:class:`Variants` are the readings the invariance analysis checks (envelope
clock, blend law); a :class:`Gate` is the verdict a claim family must reach
(:data:`DEFAULT_GATES` when the file names none). A gate may not name a reading
that ``[variants]`` leaves out (:func:`_check_gated_readings`).
"""

from __future__ import annotations

from dataclasses import dataclass

from usv_verify.model.shared import BlendLaw
from usv_verify.sim.types import ClockMode
from usv_verify.verdicts import Verdict

from .toml_reader import _Ctx, _Table

__all__ = ["GATE_CLAIMS", "Variants", "Gate", "DEFAULT_GATES"]

#: claim families a ``[[gate]]`` may name (``usv_verify.claims.invariance_claims``)
GATE_CLAIMS = (
    "thm3.invariance",
    "thm3.invariance.global-clock",
    "thm3.invariance.printed-eq46",
    "thm3.invariance.human-only",
)
_GATE_VERDICTS = tuple(v.value for v in Verdict if v is not Verdict.ERROR)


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

