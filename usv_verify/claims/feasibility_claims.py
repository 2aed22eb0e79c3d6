"""Assumption 1, compactness, Lemma 1 (three readings) and Remark 4 on the paper's four sets.

One claim per check and set (id ``<check>/<set>``), each backed by the LP /
enumeration certificates of :mod:`usv_verify.analyses.feasibility`. ``lemma1.near-b2``
uses the ``b2`` of the scenario on that set.
"""

from __future__ import annotations

from dataclasses import replace

from usv_verify.analyses import feasibility
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.verdicts import Verdict
from .registry import Method, claim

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
    "assumption1.nonempty": feasibility.nonempty,
    "assumption.compact": feasibility.bounded,
    "assumption1.rank": feasibility.rank_condition,
    "lemma1.literal": feasibility.max_violated,
    "lemma1.active": feasibility.max_active,
    "remark4.groups": feasibility.groups_invertible,
}


def _make(base_id: str, scenario_name: str, claim_id: str):
    def check(budget):
        sc = PAPER_SCENARIOS[scenario_name]
        if base_id == "lemma1.near-b2":
            result = feasibility.max_near(sc.polytope, sc.switch.b2)
        else:
            result = _FUNCS[base_id](sc.polytope)
        return replace(result, claim_id=claim_id)
    return check


for _name, _sc in PAPER_SCENARIOS.items():
    _set = _sc.polytope.name
    for _base, (_src, _reading) in _SOURCES.items():
        _id = f"{_base}/{_set}"
        _stmt = feasibility.CLAIM_IDS[_base]
        if _base == "lemma1.near-b2":
            _stmt += f" (b2 = {_sc.switch.b2:g})"
        claim(id=_id, source=_src, statement=f"{_set}: {_stmt}", method=Method.CERTIFICATE,
              expected=_EXPECTED[_set][_base], reading=_reading, tags=(_set,))(_make(_base, _name, _id))
