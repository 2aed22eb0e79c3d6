"""One horizon rule: a shipped scenario gets the same invariance verdicts whether it is shipped or read back
from ``usv-verify scenarios --show`` (issue: a shipped file read back failed its own gate), and every
campaign searches the scenario's whole ``[simulation] t_final``."""

from __future__ import annotations

import dataclasses

import pytest

from usv_verify.claims import REGISTRY
from usv_verify.claims import invariance_claims as ic
from usv_verify.claims.context import RunContext, value_key
from usv_verify.claims.registry import execute
from usv_verify.claims.user_claims import config_claims
from usv_verify.profiles import get_budget
from usv_verify.scenarios.config import load_scenario
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, scenario_text

#: the slow set (every test runs campaigns over the scenarios' 30 s horizon): `pytest -m slow`, and CI
pytestmark = pytest.mark.slow

#: a small budget (the comparison is of two runs of the same deterministic search, not of the verdicts'
#: strength); no certification, which does not depend on where the claim came from
SMALL = dataclasses.replace(get_budget("quick"), invariance_trajectories=48, certify="none")


def _read_back(name: str):
    return load_scenario(scenario_text(name))


@pytest.mark.parametrize("name", sorted(PAPER_SCENARIOS))
def test_a_shipped_scenario_read_back_is_the_shipped_scenario_and_gates_the_same_verdicts(name):
    cfg = _read_back(name)
    shipped = PAPER_SCENARIOS[name]
    assert value_key(cfg.scenario) == value_key(shipped)  # the campaigns' memo key: equal by value
    set_name = shipped.polytope.name
    for c in config_claims(cfg):
        if c.gated and c.family.startswith("thm3.invariance"):
            twin = REGISTRY[f"{c.family}/{set_name}"]
            assert c.expected is twin.expected, (c.id, c.expected, twin.expected)


@pytest.mark.parametrize("name", sorted(PAPER_SCENARIOS))
def test_the_file_and_the_shipped_claim_search_the_same_campaign(name):
    cfg = _read_back(name)
    set_name = PAPER_SCENARIOS[name].polytope.name
    own = next(c for c in config_claims(cfg) if c.id == f"thm3.invariance/{name}")
    shipped = REGISTRY[f"thm3.invariance/{set_name}"]
    a = execute(own, RunContext(budget=SMALL)).result
    b = execute(shipped, RunContext(budget=SMALL)).result
    assert a.verdict is b.verdict
    for key in ("horizon", "n_trajectories", "first", "deepest_margin", "smallest_margin", "design"):
        assert a.evidence[key] == b.evidence[key], key
    assert a.evidence["horizon"] == PAPER_SCENARIOS[name].t_final == 30.0


def test_the_campaign_searches_the_scenarios_own_horizon():
    sc = dataclasses.replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)
    camp = ic.scenario_campaign(sc, RunContext(budget=SMALL), [ic.CONSISTENT])["consistent"]
    assert camp.horizon == 12.0
    assert all(r.horizon == 12.0 for r in camp.reports)
    assert all(a.family["horizon"] == 12.0 for r in camp.reports for a in r.arms)
    # planted: a campaign told another horizon is told apart (the memo is keyed by the horizon)
    other = ic.scenario_campaign(sc, RunContext(budget=SMALL), [ic.CONSISTENT], horizon=6.0)["consistent"]
    assert other.horizon == 6.0
