"""The claims registry: one entry per claim of the paper, the single source of truth.

A :class:`Claim` names where the claim comes from in the paper, what it states,
the reading adopted (ids of ``docs/interpretations.md``), how it is checked,
whether the CI gate checks it and with which expected verdict, and the
function that checks it. The property tests, ``usv-verify claims``, the report
and the gate all read this registry.

Check modules register their claims with :func:`claim`; importing
:mod:`usv_verify.claims` imports them all.
"""

from __future__ import annotations

import enum
import time
import traceback
from dataclasses import dataclass, replace
from typing import Callable

from usv_verify.errors import UnknownName
from usv_verify.profiles import Budget, get_budget
from usv_verify.verdicts import CheckResult, Strength, Verdict

__all__ = ["Method", "Claim", "claim", "REGISTRY", "get_claim", "claim_ids", "run_claim", "run_claims", "execute",
           "default_strength", "with_strength"]


class Method(str, enum.Enum):
    SYMBOLIC = "symbolic"
    CERTIFICATE = "certificate"  # exact enumeration or convex (LP/MILP) certificate
    PROPERTY = "property-based"  # Hypothesis
    SIMULATION = "simulation-sweep"
    LINEARIZATION = "linearization"


@dataclass(frozen=True, kw_only=True)
class Claim:
    """One claim and its check.

    ``expected`` is the verdict this implementation is known to produce (a
    finding against the paper is expected ``falsified``); the property tests
    assert it, and the gate compares gated claims against it.
    ``replay(witness)`` re-runs a falsifying witness and returns a result.
    ``validate(witness)`` (optional) checks a witness's premise and domain
    before a replay: it receives the ``witness`` dict (after the generic checks
    of :func:`usv_verify.claims.witness.validate_witness`) and raises
    :class:`usv_verify.errors.WitnessError` ``(field, rule)`` for the first
    field that breaks a rule; it returns nothing. The helpers of
    :mod:`usv_verify.claims.witness` (``require``, ``number``, ``vector``,
    ``in_range``) build such hooks in a few lines. ``context`` pins the
    ``scenario``/``variant`` its witnesses must carry, ``witness_shape`` (a
    :class:`usv_verify.claims.witness.WitnessShape`) their fields.
    """

    id: str
    source: str
    statement: str
    method: Method
    check: Callable[[Budget], CheckResult]
    expected: Verdict
    reading: tuple[str, ...] = ()
    gated: bool = False
    replay: Callable[[dict], CheckResult] | None = None
    tags: tuple[str, ...] = ()
    validate: Callable[[dict], None] | None = None
    context: dict | None = None
    witness_shape: object | None = None

    def to_json(self) -> dict:
        return {
            "id": self.id,
            "source": self.source,
            "statement": self.statement,
            "reading": list(self.reading),
            "method": self.method.value,
            "gated": self.gated,
            "expected": self.expected.value,
        }


REGISTRY: dict[str, Claim] = {}


def claim(*, id: str, source: str, statement: str, method: Method, expected: Verdict | str,
          reading: tuple[str, ...] = (), gated: bool = False, replay=None, tags: tuple[str, ...] = (),
          validate=None, context: dict | None = None, witness_shape=None):
    """Decorator registering ``check(budget) -> CheckResult`` as the check of a claim."""

    def register(check):
        if id in REGISTRY:
            raise ValueError(f"claim id {id!r} registered twice")
        REGISTRY[id] = Claim(id=id, source=source, statement=statement, method=Method(method),
                             check=check, expected=Verdict(expected), reading=tuple(reading),
                             gated=gated, replay=replay, tags=tuple(tags),
                             validate=validate, context=context, witness_shape=witness_shape)
        return check

    return register


def claim_ids() -> list[str]:
    return list(REGISTRY)


def get_claim(claim_id: str) -> Claim:
    try:
        return REGISTRY[claim_id]
    except KeyError as err:
        raise UnknownName("claim", claim_id, claim_ids()) from err


@dataclass(frozen=True)
class ClaimRun:
    """A claim together with its result and the wall time the check took."""

    claim: Claim
    result: CheckResult
    seconds: float

    @property
    def matches_expected(self) -> bool:
        return self.result.verdict is self.claim.expected

    def to_json(self) -> dict:
        doc = self.claim.to_json()
        r = self.result.to_json()
        doc.update(verdict=r["verdict"], strength=r["strength"], summary=r["summary"], evidence=r["evidence"],
                   witness=r["witness"], seconds=round(self.seconds, 3))
        return doc


#: strength of a result whose check left it unset, by method and verdict (see :func:`default_strength`)
_SAMPLED_METHODS = (Method.PROPERTY, Method.SIMULATION)


def default_strength(method: Method, verdict: Verdict) -> Strength:
    """The strength a result of ``method`` gets when its check did not state one.

    Only a ``proved`` symbolic identity is rigorous by default; a certificate is
    rigorous only when its check re-verified it exactly and said so (otherwise
    ``numerical``); property tests and simulation sweeps are ``sampled``;
    linearizations ``numerical``.
    """
    if method is Method.SYMBOLIC:
        return Strength.RIGOROUS if verdict is Verdict.PROVED else Strength.NUMERICAL
    if method in _SAMPLED_METHODS:
        return Strength.SAMPLED
    if method in (Method.CERTIFICATE, Method.LINEARIZATION):
        return Strength.NUMERICAL
    raise ValueError(f"internal: no default strength for method {method!r}")


def with_strength(c: Claim, result: CheckResult) -> CheckResult:
    """``result`` with its strength filled in from ``c.method`` where the check left it ``None``.

    A ``proved`` that is not rigorous never survives: it becomes ``not-refuted``
    (numerical) and the summary says why. A sampled ``not-refuted`` whose check
    did not state its distribution gets one derived from ``evidence["domain"]``,
    marked ``distribution_stated: False``.
    """
    if result.strength is not None:
        return result
    s = default_strength(c.method, result.verdict)
    if result.verdict is Verdict.PROVED and s is not Strength.RIGOROUS:
        return replace(result, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                       summary=f"{result.summary} [downgraded from proved: a {c.method.value} result not "
                               "re-verified exactly is numerical evidence, not a proof]",
                       evidence={**result.evidence, "downgraded_from": "proved"})
    if result.verdict is Verdict.NOT_REFUTED and s is Strength.SAMPLED and "distribution" not in result.evidence:
        domain = result.evidence.get("domain")
        dist = (f"not stated by the check; the sampled domain is: {domain}" if domain
                else "not stated by the check")
        return replace(result, strength=s,
                       evidence={**result.evidence, "distribution": dist, "distribution_stated": False})
    return replace(result, strength=s)


def run_claim(claim_id: str, budget: Budget | str | None = None) -> ClaimRun:
    """Run one registered claim's check; a check that raises gives verdict ``error``, never a crash."""
    return execute(get_claim(claim_id), budget)


def execute(c: Claim, budget: Budget | str | None = None) -> ClaimRun:
    """Run ``c``'s check (registered or not); exceptions become verdict ``error``."""
    b = budget if isinstance(budget, Budget) else get_budget(budget)
    t0 = time.perf_counter()
    if b.skips(c.id, c.gated):
        return ClaimRun(c, with_strength(c, CheckResult(
            claim_id=c.id, verdict=Verdict.INCONCLUSIVE,
            summary=f"not run in the {b.name} profile (an expensive sweep); run with --profile standard",
            evidence={"skipped_by_profile": b.name})), 0.0)
    try:
        result = c.check(b)
        if not isinstance(result, CheckResult) or result.claim_id != c.id:
            raise TypeError(f"check of {c.id!r} returned {result!r}, not its CheckResult")
        result = with_strength(c, result)
    except Exception as err:  # the check itself failed: that is verdict error, with the cause
        result = CheckResult(
            claim_id=c.id, verdict=Verdict.ERROR,
            summary=f"the check itself failed: {type(err).__name__}: {err}",
            evidence={"traceback": traceback.format_exc(limit=6)},
            strength=default_strength(c.method, Verdict.ERROR),
        )
    return ClaimRun(c, result, time.perf_counter() - t0)


def run_claims(ids: list | None = None, budget: Budget | str | None = None,
               progress: Callable[..., None] | None = None) -> list[ClaimRun]:
    """Run claims given by id or as :class:`Claim` objects (all registered ones for ``None``), in order.

    ``progress(k, n, claim_id, run)`` is called after each claim with the number done so far and its run.
    """
    items = [get_claim(i) if isinstance(i, str) else i for i in (claim_ids() if ids is None else ids)]
    runs = []
    for k, c in enumerate(items):
        runs.append(execute(c, budget))
        if progress is not None:
            progress(k + 1, len(items), c.id, runs[-1])
    return runs
