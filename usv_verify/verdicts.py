"""Verdicts: what a check says about a claim, never conflating "unknown" with "holds".

* ``proved``       -- a symbolic identity or a certificate (LP/MILP answer re-verified).
* ``falsified``    -- a concrete, replayable witness that the claim is false.
* ``not-refuted``  -- sampled: no counterexample among ``n_cases`` over a stated domain.
* ``inconclusive`` -- the check ran but cannot decide (budget exhausted, ...).
* ``error``        -- the check itself failed (crash, non-finite value, solver failure).

Only ``proved`` and ``not-refuted`` count as "holding", and only ``proved`` as
certain. A check that cannot tell returns ``inconclusive`` or ``error``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Verdict", "CheckResult"]


class Verdict(str, enum.Enum):
    PROVED = "proved"
    FALSIFIED = "falsified"
    NOT_REFUTED = "not-refuted"
    INCONCLUSIVE = "inconclusive"
    ERROR = "error"

    @property
    def holds(self) -> bool:
        """True for the two verdicts that mean "no evidence against the claim"."""
        return self in (Verdict.PROVED, Verdict.NOT_REFUTED)

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, kw_only=True)
class CheckResult:
    """The outcome of one check of one claim.

    Attributes
    ----------
    claim_id : str
        Stable id of the claim in the registry.
    verdict : Verdict
    summary : str
        One line a reader can act on ("max |e| after T = 3.1e-4 m over 200 runs").
    evidence : dict
        JSON-serialisable numbers backing the verdict (coverage for sampled
        checks: ``n_cases`` and ``domain``).
    witness : dict or None
        For ``falsified``: everything needed to replay the counterexample.
    """

    claim_id: str
    verdict: Verdict
    summary: str
    evidence: dict[str, Any] = field(default_factory=dict)
    witness: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.verdict, Verdict):
            object.__setattr__(self, "verdict", Verdict(self.verdict))
        if self.verdict is Verdict.FALSIFIED and self.witness is None:
            raise ValueError(f"claim {self.claim_id!r}: a falsified verdict needs a witness")
        if self.verdict is Verdict.NOT_REFUTED and "n_cases" not in self.evidence:
            raise ValueError(
                f"claim {self.claim_id!r}: a not-refuted verdict must state n_cases in evidence"
            )

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.claim_id,
            "verdict": self.verdict.value,
            "summary": self.summary,
            "evidence": self.evidence,
            "witness": self.witness,
        }
