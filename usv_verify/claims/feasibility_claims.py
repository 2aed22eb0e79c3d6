"""Assumption 1, compactness, Lemma 1 (three readings) and Remark 4 on the paper's four sets.

One claim per check and set (id ``<check>/<set>``), each backed by the LP /
enumeration certificates of :mod:`usv_verify.analyses.feasibility`. ``lemma1.near-b2``
uses the ``b2`` of the scenario on that set.
"""

from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction

import numpy as np

from usv_verify.analyses.feasibility.assumption1 import nonempty, rank_condition
from usv_verify.analyses.feasibility.catalogue import CLAIM_IDS
from usv_verify.analyses.feasibility.compactness import bounded
from usv_verify.analyses.feasibility.lemma1 import max_active, max_near, max_violated
from usv_verify.analyses.feasibility.remark4 import groups_invertible
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .registry import Claim, Method, defer

P, F = Verdict.PROVED, Verdict.FALSIFIED

_SOURCES = {
    "assumption1.nonempty": ("Assumption 1, eq. 18", ("I-22",)),
    "assumption.compact": ("Section II.D (after Assumption 2)", ("I-29",)),
    "assumption1.rank": ("Assumption 1", ()),
    "lemma1.literal": ("Lemma 1 (as printed)", ()),
    "lemma1.active": ("Lemma 1 (sound reading)", ()),
    "lemma1.near-b2": ("Lemma 1 / eq. 20 (group construction)", ("I-23", "I-26")),
    "remark4.groups": ("Remark 4", ("I-23",)),
}

#: expected verdicts per set: P_a2 and P_a4 are unbounded (the paper assumes compactness)
_EXPECTED = {
    "P_a1": dict.fromkeys(_SOURCES, P),
    "P_a2": {**dict.fromkeys(_SOURCES, P), "assumption.compact": F},
    "P_a3": dict.fromkeys(_SOURCES, P),
    "P_a4": {**dict.fromkeys(_SOURCES, P), "assumption.compact": F},
}

_FUNCS = {
    "assumption1.nonempty": nonempty,
    "assumption.compact": bounded,
    "assumption1.rank": rank_condition,
    "lemma1.literal": max_violated,
    "lemma1.active": max_active,
    "remark4.groups": groups_invertible,
}


def run_check(base_id: str, P, b2: float, claim_id: str):
    """The certificate check ``base_id`` on the set ``P`` (``b2``: the switch threshold of lemma1.near-b2),
    as ``claim_id``; a witness carries its claim id (``usv-verify replay`` needs it)."""
    result = max_near(P, b2) if base_id == "lemma1.near-b2" else _FUNCS[base_id](P)
    result = replace(result, claim_id=claim_id)
    if result.witness is not None:
        result = replace(result, witness={"claim_id": claim_id, **result.witness})
    return result


def _exact_ray(P, witness: dict) -> str | None:
    """Why the witness's ray (``direction`` d, ``point`` eta0) does not prove P unbounded, or None when it
    does: d != 0, S d <= 0 and S eta0 + T <= 0, decided in exact rational arithmetic on the floats."""
    d = [Fraction(float(x)) for x in witness["direction"]]
    p = [Fraction(float(x)) for x in witness["point"]]
    if all(x == 0 for x in d):
        return "the direction is 0"
    S = [[Fraction(float(x)) for x in row] for row in np.asarray(P.S)]
    T = [Fraction(float(x)) for x in np.asarray(P.T)]
    for j, row in enumerate(S):
        if sum(a * b for a, b in zip(row, d)) > 0:
            return f"row {j}: S[{j}] . d > 0 (the ray leaves the set)"
        if sum(a * b for a, b in zip(row, p)) + T[j] > 0:
            return f"row {j}: the point is outside the set"
    return None


def _plain(w: dict):
    """A witness without its claim id, as JSON reads it back (lists, floats)."""
    return json.loads(json.dumps({k: v for k, v in w.items() if k != "claim_id"}, default=str))


def replay_for(base_id: str, polytope_of, b2_of, claim_id: str | None = None):
    """``replay(witness)`` of a feasibility claim: an unboundedness ray (assumption.compact) is verified
    exactly on the claim's set; every other certificate is recomputed on the set and must come out
    falsified with the same witness. ``polytope_of()``/``b2_of()`` give the claim's set and threshold."""
    def replay(witness: dict) -> CheckResult:
        cid = claim_id or witness["claim_id"]
        P = polytope_of()
        if base_id == "assumption.compact" and "direction" in witness:
            why = _exact_ray(P, witness)
            if why is None:
                return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.RIGOROUS,
                                   summary=f"replayed: eta0 + k d stays in {P.name} for every k >= 0 (checked in "
                                           f"exact rational arithmetic): the set is unbounded", witness=witness)
            return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                               summary=f"replayed: the witness's ray does not prove unboundedness: {why}",
                               evidence={"n_cases": 1})
        again = run_check(base_id, P, b2_of(), cid)
        same = again.witness is not None and _plain(again.witness) == _plain(witness)
        if again.verdict is Verdict.FALSIFIED and same:
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=again.strength,
                               summary=f"replayed: the certificate recomputed on {P.name} gives the same witness: "
                                       f"{again.summary}", witness=witness)
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED if again.verdict is not Verdict.FALSIFIED
                           else Verdict.INCONCLUSIVE, strength=Strength.NUMERICAL, evidence={"n_cases": 1},
                           summary=f"replayed: recomputed {again.verdict.value}"
                                   f"{'' if same else ' with a different witness'}: {again.summary}")
    return replay


def _make(base_id: str, scenario_name: str):
    def check(ctx):
        sc = PAPER_SCENARIOS[scenario_name]
        return run_check(base_id, sc.polytope, sc.switch.b2, ctx.claim_id)
    return check


def _shipped_claims() -> list[Claim]:
    """The certificate claims of every shipped set (``<family>/<set>``), built from the scenario files when
    the registry is first read (:func:`usv_verify.claims.registry.defer`), not at import."""
    out = []
    for name, sc in PAPER_SCENARIOS.items():
        set_ = sc.polytope.name
        for base, (src, reading) in _SOURCES.items():
            cid = f"{base}/{set_}"
            stmt = CLAIM_IDS[base]
            if base == "lemma1.near-b2":
                stmt += f" (b2 = {sc.switch.b2:g})"
            out.append(Claim(id=cid, source=src, statement=f"{set_}: {stmt}", method=Method.CERTIFICATE,
                             check=_make(base, name), expected=_EXPECTED[set_][base], reading=reading,
                             tags=(f"family:{base}", "group:sets", f"set:{set_}"),
                             replay=replay_for(base, lambda _n=name: PAPER_SCENARIOS[_n].polytope,
                                               lambda _n=name: PAPER_SCENARIOS[_n].switch.b2, cid)))
    return out


defer(_shipped_claims)
