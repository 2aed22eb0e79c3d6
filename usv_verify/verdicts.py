"""Verdicts: what a check says about a claim, never conflating "unknown" with "holds".

* ``proved``       -- a symbolic identity or an exact certificate; only with strength ``rigorous``.
* ``falsified``    -- a concrete, replayable witness that the claim is false.
* ``not-refuted``  -- no counterexample: a finite search (``sampled``: ``n_cases``
  over a stated ``distribution``) or a floating-point computation whose error is
  only estimated (``numerical``).
* ``inconclusive`` -- the check ran but cannot decide (budget exhausted, ...).
* ``error``        -- the check itself failed (crash, non-finite value, solver failure).

Only ``proved`` and ``not-refuted`` count as "holding", and only ``proved`` as
certain. A check that cannot tell returns ``inconclusive`` or ``error``.

Strength (how much the verdict can be trusted)
----------------------------------------------
* ``rigorous``  -- a symbolic identity, a certificate re-verified in exact
  rational arithmetic, or validated numerics with every rounding accounted for;
* ``numerical`` -- a floating-point computation whose error is estimated, not bounded;
* ``sampled``   -- a finite search over cases drawn from a stated distribution.

A sampled ``not-refuted`` carries ``evidence["n_cases"]`` (distinct cases) and
``evidence["distribution"]`` (in words), and the result itself computes
``evidence["violation_probability_upper_95"]``: the one-sided 95 % Clopper-Pearson
upper bound on the probability that a case drawn from *that distribution*
violates the claim, given 0 violations in ``n_cases`` (``1 - 0.05**(1/n)``).
It says nothing about inputs outside the distribution.

``strength`` may be left ``None`` by a check; :func:`usv_verify.claims.registry.execute`
then fills it from the claim's method, and downgrades a ``proved`` that is not
rigorous to ``not-refuted`` (numerical). A ``CheckResult`` built with an explicit
strength is checked at construction.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Verdict", "Strength", "CheckResult", "clopper_pearson_upper", "clopper_pearson_interval", "CONFIDENCE"]

#: confidence level of the violation-probability bound of sampled verdicts
CONFIDENCE = 0.95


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


class Strength(str, enum.Enum):
    """How the verdict was earned (see the module docstring)."""

    RIGOROUS = "rigorous"
    NUMERICAL = "numerical"
    SAMPLED = "sampled"

    def __str__(self) -> str:
        return self.value


def _check_binomial(k, n, confidence) -> None:
    """``k`` of ``n`` draws (integers, ``0 <= k <= n``, ``n >= 1``) at a ``confidence`` in (0, 1)."""
    from usv_verify.errors import InvalidParameter
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidParameter("n", n, "must be an integer >= 1")
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= n:
        raise InvalidParameter("k", k, f"must be an integer in [0, n = {n}]")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise InvalidParameter("confidence", confidence, "must be a number in (0, 1)")


def clopper_pearson_upper(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound on a binomial proportion.

    With ``k`` violations in ``n`` independent draws, the probability ``p`` of a
    violation satisfies ``p <= clopper_pearson_upper(k, n)`` with confidence
    ``confidence``: the bound is the ``p`` at which ``P(X <= k | n, p) = 1 - confidence``,
    i.e. the ``confidence`` quantile of ``Beta(k + 1, n - k)``. For ``k = 0`` it is
    exactly ``1 - (1 - confidence)**(1/n)``; for ``k = n`` it is 1.

    Parameters
    ----------
    k : int
        Violations observed, ``0 <= k <= n``.
    n : int
        Cases drawn, ``n >= 1``.
    confidence : float
        In (0, 1).
    """
    _check_binomial(k, n, confidence)
    alpha = 1.0 - confidence
    if k == n:
        return 1.0
    if k == 0:
        return -math.expm1(math.log(alpha) / n)  # 1 - alpha**(1/n), accurate for large n
    from scipy.stats import beta
    return float(beta.ppf(confidence, k + 1, n - k))


def clopper_pearson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided (equal-tailed) Clopper-Pearson interval ``(lower, upper)`` on a binomial proportion
    from ``k`` successes in ``n`` independent draws: each end has ``(1 - confidence) / 2`` outside it
    (the quantiles of ``Beta(k, n - k + 1)`` and ``Beta(k + 1, n - k)``); 0 and 1 at the edges."""
    _check_binomial(k, n, confidence)
    from scipy.stats import beta
    tail = (1.0 - confidence) / 2.0
    lower = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
    upper = 1.0 if k == n else float(beta.ppf(1.0 - tail, k + 1, n - k))
    return lower, upper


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
        checks: ``n_cases``, ``domain`` and ``distribution``).
    witness : dict or None
        For ``falsified``: everything needed to replay the counterexample.
    strength : Strength or None
        ``rigorous`` | ``numerical`` | ``sampled``; ``None`` lets the registry
        fill it from the claim's method. Invariants (checked here): ``proved``
        only with ``rigorous``; a sampled ``not-refuted`` states ``n_cases`` (an
        integer >= 1) and ``distribution`` in evidence, and gets
        ``violation_probability_upper_95`` added.
    """

    claim_id: str
    verdict: Verdict
    summary: str
    evidence: dict[str, Any] = field(default_factory=dict)
    witness: dict[str, Any] | None = None
    strength: Strength | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.verdict, Verdict):
            object.__setattr__(self, "verdict", Verdict(self.verdict))
        if self.strength is not None and not isinstance(self.strength, Strength):
            object.__setattr__(self, "strength", Strength(self.strength))
        if self.verdict is Verdict.FALSIFIED and self.witness is None:
            raise ValueError(f"claim {self.claim_id!r}: a falsified verdict needs a witness")
        if self.verdict is Verdict.PROVED and self.strength not in (None, Strength.RIGOROUS):
            raise ValueError(
                f"claim {self.claim_id!r}: a proved verdict needs strength rigorous, got {self.strength.value} "
                "(report not-refuted with that strength instead)"
            )
        if self.verdict is Verdict.NOT_REFUTED:
            if self.strength is Strength.RIGOROUS:
                raise ValueError(f"claim {self.claim_id!r}: a rigorous check that holds is proved, not not-refuted")
            if (self.strength in (None, Strength.SAMPLED)) and "n_cases" not in self.evidence:
                raise ValueError(
                    f"claim {self.claim_id!r}: a not-refuted verdict must state n_cases in evidence"
                )
            if self.strength is Strength.SAMPLED:
                self._check_sampled()

    def _check_sampled(self) -> None:
        n = self.evidence["n_cases"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"claim {self.claim_id!r}: a sampled not-refuted needs n_cases >= 1 (an integer), "
                             f"got {n!r}")
        dist = self.evidence.get("distribution")
        if not isinstance(dist, str) or not dist.strip():
            raise ValueError(f"claim {self.claim_id!r}: a sampled not-refuted must state its sampling "
                             "distribution in evidence['distribution'] (in words)")
        bound = clopper_pearson_upper(0, n)
        ev = dict(self.evidence)
        ev["violation_probability_upper_95"] = bound
        object.__setattr__(self, "evidence", ev)

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.claim_id,
            "verdict": self.verdict.value,
            "strength": None if self.strength is None else self.strength.value,
            "summary": self.summary,
            "evidence": self.evidence,
            "witness": self.witness,
        }
