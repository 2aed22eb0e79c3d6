"""The invariance claims on the falsifier (usv_verify/claims/invariance_claims.py): verdict rules,
witnesses that replay and validate, certification, and campaigns that do not depend on where they run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.claims import campaign
from usv_verify.claims import invariance_claims as ic
from usv_verify.claims import REGISTRY, run_claim
from usv_verify.claims.witness import validate_witness
from usv_verify.errors import WitnessError
from usv_verify.profiles import get_budget
from usv_verify.scenarios import get_scenario
from usv_verify.sim import simulator
from usv_verify.sim.executor import ProcessExecutor
from usv_verify.verdicts import Strength, Verdict

#: the slow set (campaigns, ladders and certification at the quick budget): `pytest -m slow`, and CI
pytestmark = pytest.mark.slow

QUICK = get_budget("quick")


@pytest.fixture(scope="module")
def p_a3_witness():
    run = run_claim("thm3.invariance/P_a3", QUICK)
    assert run.result.verdict is Verdict.FALSIFIED, run.result.summary
    return run.result.witness


def test_a_counterexample_is_halved_laddered_and_replays(p_a3_witness):
    run = run_claim("thm3.invariance/P_a3", QUICK)
    ev = run.result.evidence
    assert ev["halved_step_margin"] < 0 and ev["period_ladder"]["finding"] in ("persists", "vanishes")
    assert len(ev["period_ladder"]["rungs"]) == 4
    assert ev["n_trajectories"] <= QUICK.invariance_trajectories
    replayed = ic._replay_for(ic.CONSISTENT)(p_a3_witness)
    assert replayed.verdict is Verdict.FALSIFIED


def test_the_witness_validates_and_each_forgery_is_refused(p_a3_witness):
    doc = {"claim_id": "thm3.invariance/P_a3", "witness": p_a3_witness}
    validate_witness(doc)
    sc = get_scenario("paper-fig4-pa3")

    def forged(**changes):
        w = {**p_a3_witness, **{k: v for k, v in changes.items() if k != "case"}}
        if "case" in changes:
            w["case"] = {**p_a3_witness["case"], **changes["case"]}
        return {"claim_id": "thm3.invariance/P_a3", "witness": w}

    x = list(p_a3_witness["case"]["x"])
    cases = {
        "scenario": forged(scenario="paper-fig3-pa1"),
        "variant.name": forged(variant={**p_a3_witness["variant"], "name": "printed-eq46"}),
        "variant.dt": forged(variant={**p_a3_witness["variant"], "dt": 0.001}),
        "case.x": forged(case={"x": [1.5] + x[1:]}),
        "case.eta0": forged(case={"eta0": [0.0, 0.0, 0.0]}),
        "case.V0": forged(case={"V0": [1.0, 1.0, 1.0]}),
        "case.family": forged(case={"family": {**p_a3_witness["case"]["family"], "horizon": 100.0}}),
        "refine": forged(refine=7),
    }
    for what, doc in cases.items():
        with pytest.raises(WitnessError) as err:
            validate_witness(doc)
        assert what.split()[0].split(".")[0] in str(err.value), (what, str(err.value))


def test_an_initial_state_outside_the_set_is_refused(p_a3_witness):
    """The premise of Theorem 3: (eta0, V0) in P_a and R_s. On a user set whose face lies 5 cm from
    the reference's start, a unit point at the corner of the initial box decodes outside it."""
    sc = get_scenario("paper-fig4-pa3")
    P = sc.polytope
    eta_d0 = sc.reference.evaluate(0.0)[0][0]
    T = P.T.copy()
    j = int(np.argmin(P.row_margins(eta_d0[None])[0]))  # the nearest face, moved to 5 cm from the start
    T[j] = -(P.S[j] @ eta_d0) - 0.05 * np.linalg.norm(P.S[j])
    narrow = dataclasses.replace(sc, name="narrow", polytope=dataclasses.replace(P, T=T))
    claim = ic.scenario_claims(narrow, ["thm3.invariance"])[0]
    fam = ic.family_from_json(p_a3_witness["case"]["family"])
    L = fam.lever_dimension
    for signs in np.ndindex(3, 3, 3):
        x = np.array(p_a3_witness["case"]["x"])
        x[L:L + 3] = np.array(signs) - 1.0
        dec = fam.decode(narrow, x[None])
        if not in_safe_set(narrow, dec.eta0, dec.V0)[0]:
            break
    else:
        pytest.fail("no corner of the initial box is outside the narrowed set")
    w = {**p_a3_witness, "claim_id": claim.id, "scenario": "narrow",
         "case": {**p_a3_witness["case"], "x": x.tolist(), "eta0": dec.eta0[0].tolist(), "V0": dec.V0[0].tolist()}}
    with pytest.raises(WitnessError, match="P_a and in R_s"):
        claim.validate(w)


def test_a_closest_approach_within_the_slack_is_inconclusive_never_not_refuted():
    # 32 trajectories on P_a1: the face pushes come close, nothing leaves (the standard budget finds exits)
    run = run_claim("thm3.invariance/P_a1", dataclasses.replace(QUICK, invariance_trajectories=32))
    r = run.result
    ev = r.evidence
    assert ev["smallest_margin"] > 0  # nothing found ...
    assert ev["smallest_margin"] <= ev["inter_step_slack"]  # ... but closer than the step resolves
    assert r.verdict is Verdict.INCONCLUSIVE and "cannot be excluded" in r.summary


def test_a_human_without_force_on_a_wide_set_is_not_refuted_with_a_stated_bound():
    sc = get_scenario("paper-fig3-pa1")
    P = sc.polytope
    wide = dataclasses.replace(P, T=P.T - 50.0 * P.row_norms)  # every face moved 50 m outwards
    weak = dataclasses.replace(sc, name="no-human", joystick_gain=np.zeros(3), polytope=wide)
    claim = ic.scenario_claims(weak, ["thm3.invariance"])[0]
    r = claim.checked(QUICK)
    assert r.verdict is Verdict.NOT_REFUTED, r.summary
    assert r.strength is Strength.SAMPLED
    n = r.evidence["n_cases"]
    assert 1 <= n < r.evidence["n_trajectories"] and r.evidence["distribution"]
    assert r.evidence["violation_probability_upper_95"] == pytest.approx(1 - 0.05 ** (1 / n))


def test_a_switch_that_never_hands_over_is_falsified(numpy_engine, monkeypatch):
    def never(k_prev, row_safe, row_dangerous, rows):  # planted fault: k_sf stays with the human
        return np.ones_like(k_prev)
    monkeypatch.setattr(simulator, "switch_update_rows", never)
    # caught by the search with an eighth of the quick budget; the claim's verdict on a planted switch fault
    # (with its ladders, on the numpy engine: 170 s) is tests/claims/test_planted_faults_switch.py's
    sc = dataclasses.replace(get_scenario("paper-fig3-pa1"), t_final=5.0)  # 5 s: the numpy engine is slow
    camp = ic.run_campaign(sc, ic.CONSISTENT, 64, QUICK.seed, sc.t_final)
    assert camp.violated, camp.to_json()
    res = ic.replay_run(sc, ic.CONSISTENT, camp.best().case)
    assert res.summary.handovers[0] == 0 and res.summary.min_margin[0] < 0


def test_certification_proves_the_p_a3_exit(p_a3_witness):
    cert = REGISTRY["thm3.invariance/P_a3"].certify(p_a3_witness)
    assert cert["certified"] and cert["status"] == "exit certified"
    assert cert["min_margin_lower"] <= cert["min_margin_upper"] < 0  # the whole enclosure is outside P_a
    assert 0 < cert["enclosure_width_max"] < 1e-2


def test_campaign_parts_give_the_same_result_serially_and_on_processes(monkeypatch):
    monkeypatch.setattr(campaign, "PART_TRAJECTORIES", 40)
    sc = get_scenario("paper-fig3-pa2")
    serial = ic.run_campaign(sc, ic.CONSISTENT, 241, 5, sc.t_final)
    assert len(serial.reports) == 6  # 240 trajectories after the paper's case, in parts of 40
    with ProcessExecutor(2) as ex:
        pooled = ic.run_campaign(sc, ic.CONSISTENT, 241, 5, sc.t_final, executor=ex)
    assert pooled.n_trajectories == serial.n_trajectories
    assert pooled.best().robustness == serial.best().robustness
    assert [r.to_json()["deepest"] for r in pooled.reports] == [r.to_json()["deepest"] for r in serial.reports]


class _CountingExecutor:
    """An in-process executor that records what it was handed (the context's executor must reach the
    campaign's parts)."""

    workers = 2

    def __init__(self):
        self.calls = 0

    def map(self, fn, *iterables):
        self.calls += 1
        return [fn(*args) for args in zip(*iterables)]


def test_the_run_contexts_executor_runs_the_campaign_parts_and_its_cache_is_by_value(monkeypatch):
    from usv_verify.claims.context import RunContext

    monkeypatch.setattr(campaign, "PART_TRAJECTORIES", 40)
    budget = dataclasses.replace(QUICK, invariance_trajectories=161)
    ex = _CountingExecutor()
    ctx = RunContext(budget=budget, executor=ex)
    sc = get_scenario("paper-fig3-pa2")
    first = ic.scenario_campaign(sc, ctx, [ic.CONSISTENT])
    assert ex.calls >= 1  # the campaign's parts went through the context's executor
    # the same scenario loaded again (another object, the same value) is served from the context's cache
    again = ic.scenario_campaign(dataclasses.replace(sc), ctx, [ic.CONSISTENT])
    assert again["consistent"] is first["consistent"] and ctx.caches.hits >= 1
    # a changed value is not (planted: the key by id() of an equal copy would have missed, by name would hit)
    other = dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * 0.9))
    assert ic.scenario_campaign(other, ctx, [ic.CONSISTENT])["consistent"] is not first["consistent"]
    # a fresh context shares nothing
    fresh = ic.scenario_campaign(sc, RunContext(budget=budget), [ic.CONSISTENT])
    assert fresh["consistent"] is not first["consistent"]
    assert fresh["consistent"].best().robustness == first["consistent"].best().robustness


def test_the_certify_command(p_a3_witness, tmp_path, capsys):
    import json

    from usv_verify.cli import main

    good = tmp_path / "w.json"
    good.write_text(json.dumps({"claim_id": "thm3.invariance/P_a3", "witness": p_a3_witness}))
    assert main(["certify", str(good), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["certified"] is True and out["min_margin_upper"] < 0 and out["claim_id"] == "thm3.invariance/P_a3"
    forged = tmp_path / "f.json"
    forged.write_text(json.dumps({"claim_id": "thm3.invariance/P_a3",
                                  "witness": {**p_a3_witness, "scenario": "paper-fig3-pa1"}}))
    assert main(["certify", str(forged)]) == 2
    assert "witness.scenario" in capsys.readouterr().err
    other = tmp_path / "o.json"
    other.write_text(json.dumps({"claim_id": "thm1.autonomy", "witness": {"claim_id": "thm1.autonomy"}}))
    assert main(["certify", str(other)]) == 2


def test_trajectories_to_a_counterexample_count_every_search_before_it():
    from usv_verify.analyses.multiscale import Run

    def run(sim, rob, arm="piecewise/6", status="ok"):
        return Run(case={"family": {}, "x": []}, robustness=rob, min_margin=rob, t_min_margin=1.0, status=status,
                   message="", arm=arm, phase="bandit", simulation=sim)

    def part(n, first=None, deepest=None):
        from types import SimpleNamespace as NS
        exits = [r for r in (deepest, first) if r is not None and r.exits]
        return NS(n_simulations=n, first=first, deepest=deepest, deepest_defined=None,
                  counterexamples=lambda: sorted(exits, key=lambda r: r.robustness))

    camp = ic.Campaign(variant=ic.CONSISTENT, budget=301, horizon=30.0, paper_case={}, paper_robustness=0.01,
                       reports=[part(100, deepest=run(40, 0.001)), part(100, deepest=run(70, 0.002)),
                                part(100, first=run(60, -0.003), deepest=run(90, -0.02, arm="pulse"))])
    assert camp.simulations_to_first == 1 + 100 + 100 + 60  # the third part's first, after both others
    best = camp.best()
    assert best.robustness == -0.02 and best.simulations == 1 + 200 + 90 and best.found_by == "pulse (bandit)"
    assert [c.robustness for c in camp.counterexamples()] == [-0.02, -0.003]
