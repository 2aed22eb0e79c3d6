"""The seven certificate checks of a set (Assumption 1, compactness, Lemma 1, Remark 4): claim ids and check_all.
"""

from __future__ import annotations

from usv_verify import _validate as v
from usv_verify.model.constraints import Polytope
from usv_verify.verdicts import CheckResult

from .assumption1 import nonempty, rank_condition
from .certificate_check import _check_polytope
from .compactness import bounded
from .enumeration import MAX_LPS
from .lemma1 import max_active, max_near, max_violated
from .remark4 import groups_invertible

__all__ = ["CLAIM_IDS", "check_all"]

CLAIM_IDS = {
    "assumption1.nonempty": "P_a = {eta : S eta + T <= 0} is nonempty (Assumption 1)",
    "assumption.compact": "P_a is compact (stated after Assumption 2)",
    "assumption1.rank": "rank(S_sel) < rank([S_sel T_sel]) for every l in [n+1, m] rows (Assumption 1)",
    "lemma1.literal": "for any eta at most n constraints are violated (Lemma 1 as printed)",
    "lemma1.active": "at any point of P_a at most n constraints are active (sound reading of Lemma 1)",
    "lemma1.near-b2": "rows within b2 of their boundary at one point of P_a fit in one group (eq. 20)",
    "remark4.groups": "every constraint group has invertible S^i and N_c <= C(m, n) (Remark 4)",
}


def check_all(P: Polytope, b2: float, max_lps: int = MAX_LPS) -> list[CheckResult]:
    """All seven checks of :mod:`usv_verify.analyses.feasibility` on ``P`` (``b2`` for :func:`max_near`), in the order of :data:`CLAIM_IDS`."""
    P = _check_polytope(P)
    b2 = v.positive("b2", b2)
    return [
        nonempty(P),
        bounded(P),
        rank_condition(P),
        max_violated(P, max_lps=max_lps),
        max_active(P, max_lps=max_lps),
        max_near(P, b2, max_lps=max_lps),
        groups_invertible(P),
    ]
