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
from dataclasses import dataclass
from typing import Callable

from usv_verify.errors import UnknownName
from usv_verify.profiles import Budget, get_budget
from usv_verify.verdicts import CheckResult, Verdict

__all__ = ["Method", "Claim", "claim", "REGISTRY", "get_claim", "claim_ids", "run_claim", "run_claims", "execute"]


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
          reading: tuple[str, ...] = (), gated: bool = False, replay=None, tags: tuple[str, ...] = ()):
    """Decorator registering ``check(budget) -> CheckResult`` as the check of a claim."""

    def register(check):
        if id in REGISTRY:
            raise ValueError(f"claim id {id!r} registered twice")
        REGISTRY[id] = Claim(id=id, source=source, statement=statement, method=Method(method),
                             check=check, expected=Verdict(expected), reading=tuple(reading),
                             gated=gated, replay=replay, tags=tuple(tags))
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
        doc.update(verdict=r["verdict"], summary=r["summary"], evidence=r["evidence"],
                   witness=r["witness"], seconds=round(self.seconds, 3))
        return doc


def run_claim(claim_id: str, budget: Budget | str | None = None) -> ClaimRun:
    """Run one registered claim's check; a check that raises gives verdict ``error``, never a crash."""
    return execute(get_claim(claim_id), budget)


def execute(c: Claim, budget: Budget | str | None = None) -> ClaimRun:
    """Run ``c``'s check (registered or not); exceptions become verdict ``error``."""
    b = budget if isinstance(budget, Budget) else get_budget(budget)
    t0 = time.perf_counter()
    if b.skips(c.id, c.gated):
        return ClaimRun(c, CheckResult(
            claim_id=c.id, verdict=Verdict.INCONCLUSIVE,
            summary=f"not run in the {b.name} profile (an expensive sweep); run with --profile standard",
            evidence={"skipped_by_profile": b.name}), 0.0)
    try:
        result = c.check(b)
        if not isinstance(result, CheckResult) or result.claim_id != c.id:
            raise TypeError(f"check of {c.id!r} returned {result!r}, not its CheckResult")
    except Exception as err:  # the check itself failed: that is verdict error, with the cause
        result = CheckResult(
            claim_id=c.id, verdict=Verdict.ERROR,
            summary=f"the check itself failed: {type(err).__name__}: {err}",
            evidence={"traceback": traceback.format_exc(limit=6)},
        )
    return ClaimRun(c, result, time.perf_counter() - t0)


def run_claims(ids: list | None = None, budget: Budget | str | None = None,
               progress: Callable[[int, int, str], None] | None = None) -> list[ClaimRun]:
    """Run claims given by id or as :class:`Claim` objects, in order."""
    items = [get_claim(i) if isinstance(i, str) else i for i in (claim_ids() if ids is None else ids)]
    runs = []
    for k, c in enumerate(items):
        if progress is not None:
            progress(k, len(items), c.id)
        runs.append(execute(c, budget))
    if progress is not None:
        progress(len(ids), len(ids), "")
    return runs
