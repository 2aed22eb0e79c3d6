"""The hand-over claims (issue 17): the autonomy after a hand-over, its effort, its dwell, and the readings.

Every check is shown able to fail: a planted sign-flipped position gain is caught, a reading that removes
the exit turns the verdict, the effort claim passes with limits the autonomy honours and fails with the
paper's, the dwell rule passes on holds that do not shrink with the period, and tampered witnesses are
refused or do not replay. The scenario is P_a1 cut to 12 s (its own case hands over at 10.93 s and 11.30 s),
with only its own case (no sampled trajectories) so that the file stays fast.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from usv_verify.analyses import handover as H
from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.claims import REGISTRY
from usv_verify.claims import handover_claims as HC
from usv_verify.claims.context import RunContext
from usv_verify.claims.witness import validate_witness
from usv_verify.errors import InvalidParameter, WitnessError
from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import tracking_error
from usv_verify.model.handover_readings import (NOT_THE_PAPERS, PAPER_HANDOVER, READINGS, HandoverReading,
                                                SaturatedDesign, get_reading, shrunken_nearest_point)
from usv_verify.profiles import get_budget
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.verdicts import Verdict
from _marks import slow

SMALL = H.HandoverBudget(name="test", samples=0, states=4, perturbations=1, continuous=1, ladder=(1, 2))
#: the standard profile with the small hand-over budget, and one run context the module's claims share
SMALL_BUDGET = replace(get_budget("standard"), handover=SMALL)
SMALL_CTX = RunContext(budget=SMALL_BUDGET)


@pytest.fixture(scope="module")
def pa1():
    return replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)


def _claims(sc) -> dict[str, Any]:
    return {c.id: c for c in HC.handover_claims(sc, key="T")}


@pytest.fixture(scope="module")
def claims_pa1(pa1):
    return _claims(pa1)


@pytest.fixture(scope="module")
def results_pa1(claims_pa1):
    ids = ["thm3.autonomy-after-handover/T", "thm3.autonomy-after-handover.nearest-shrunken/T",
           "thm3.handover-effort/T", "thm3.handover-effort.saturated-antiwindup/T"]
    return {cid: claims_pa1[cid].checked(SMALL_CTX) for cid in ids}


def _roundtrip(cid: str, witness: dict) -> dict:
    return json.loads(json.dumps({"claim_id": cid, "witness": witness}))


# -- the readings ------------------------------------------------------------------------------------------

def test_readings_are_labelled_and_validated():
    assert PAPER_HANDOVER.paper and "paper" in PAPER_HANDOVER.label
    assert set(READINGS) == {"nearest-shrunken", "capped-envelope", "saturated-antiwindup"}
    for r in READINGS.values():
        assert r.label == NOT_THE_PAPERS and not r.paper
        assert get_reading(r.name) is r
    for bad in (dict(name="a b"), dict(name="x", target_shrink=-1.0), dict(name="x", cap_factor=0.0),
                dict(name="x", z_max=0.4), dict(name="x", z_max=1.0), dict(name="paper", paper=True, saturate=True)):
        with pytest.raises(InvalidParameter):
            HandoverReading(**bad)
    with pytest.raises(Exception):
        get_reading("no-such-reading")


def test_nearest_point_of_shrunken_set():
    box = Polytope.box([-2.0, -2.5, -1.57], [-1.0, 0.5, 1.57])
    eta = np.array([[-1.07, 0.47, 1.32], [-1.5, -1.0, 0.0], [-3.0, 2.0, 2.0]])
    pts, off = shrunken_nearest_point(box, eta, 0.45)
    assert off == 0.45
    want = np.clip(eta, [-2.0 + 0.45, -2.5 + 0.45, -1.57 + 0.45], [-1.0 - 0.45, 0.5 - 0.45, 1.57 - 0.45])
    np.testing.assert_allclose(pts, want, atol=1e-9)
    # a hexagon (not a box): the projection is feasible and no random feasible point is closer
    ang = np.arange(6) * np.pi / 3
    S = np.c_[np.cos(ang), np.sin(ang), np.zeros(6)]
    hexa = Polytope(S=np.vstack([S, [[0, 0, 1.0], [0, 0, -1.0]]]), T=-np.r_[np.ones(6), 1.5, 1.5])
    x = np.array([[1.2, 0.3, 0.2]])
    p, _ = shrunken_nearest_point(hexa, x, 0.2)
    assert np.all(p @ hexa.S.T + hexa.T <= -0.2 + 1e-7)
    rng = np.random.default_rng(3)
    cand = rng.uniform(-1, 1, (20000, 3))
    cand = cand[np.all(cand @ hexa.S.T + hexa.T <= -0.2, axis=1)]
    assert np.linalg.norm(p - x) <= np.min(np.linalg.norm(cand - x, axis=1)) + 1e-9
    # a shrink that empties the set is halved until it does not
    _, off = shrunken_nearest_point(box, eta[:1], 0.8)
    assert off == 0.4


def test_saturated_design_clips_and_stops_windup(pa1):
    sat = SaturatedDesign(design=pa1.controller, limits=(2.0, 1.5, 1.5))
    assert sat.gains is pa1.controller.gains  # delegated
    st = H.stack_states([{k: np.asarray(v) for k, v in _own_states(pa1)[0].after.items()}])
    s0 = _own_states(pa1)[0]
    eta_d, eta_d_dot = pa1.reference.evaluate(s0.t)
    raw = pa1.controller.output(s0.t, s0.eta[None], s0.V[None], eta_d, eta_d_dot, st)
    out = sat.output(s0.t, s0.eta[None], s0.V[None], eta_d, eta_d_dot, st)
    assert np.any(np.abs(raw.tau) > [2.0, 1.5, 1.5])  # the paper's tau is far beyond the limits here
    assert np.all(np.abs(out.tau) <= [2.0, 1.5, 1.5])
    windup = (np.abs(raw.tau) > [2.0, 1.5, 1.5]) & (raw.alpha_c_dot * np.sign(raw.tau) > 0)
    assert np.all(out.alpha_c_dot[windup] == 0.0)
    assert np.all(out.Mhat_dot == 0.0)


# -- the analysis ----------------------------------------------------------------------------------------------

_OWN: dict = {}


def _own_states(sc):
    if "camp" not in _OWN:
        _OWN["camp"] = H.collect_handovers(sc, (), 0, 1)
    return _OWN["camp"].states


def test_handover_states_of_the_own_case(pa1):
    states = _own_states(pa1)
    assert [round(s.t, 4) for s in states] == [10.9325, 11.3]  # the first two hand-overs on P_a1
    s = states[0]
    assert abs(pa1.polytope.signed_margin(s.eta[None])[0] - 0.0309) < 1e-3
    widths = s.after["psi0_eta"] + pa1.controller.env_eta.psi_inf
    np.testing.assert_allclose(widths, [5.622, 20.492, 5.02], atol=2e-3)
    np.testing.assert_array_equal(s.after["alpha_c"], s.V)  # bumpless engagement
    # re-engaging from the state before the hand-over gives the loop's own engagement exactly
    _, cst, _ = H.engage_under(pa1, PAPER_HANDOVER, states, H.actuator_limits(pa1)[0])
    for c, st in zip(cst, states):
        for k in H.CSTATE_FIELDS:
            np.testing.assert_array_equal(c[k], st.after[k])


def test_safe_set_test_agrees_with_invariance(pa1):
    rng = np.random.default_rng(0)
    eta = rng.uniform([-2.2, -2.7, -1.7], [-0.8, 0.7, 1.7], (400, 3))
    V = rng.uniform(-0.5, 0.5, (400, 3))
    np.testing.assert_array_equal(H.safe_set_test(pa1)(eta, V), in_safe_set(pa1, eta, V))


def test_hold_sampled_and_continuous_agree_on_the_exit(pa1):
    states = _own_states(pa1)
    _, cst, tg = H.engage_under(pa1, PAPER_HANDOVER, states, H.actuator_limits(pa1)[0])
    outs, paths = H.hold_sampled(pa1, PAPER_HANDOVER, states, cst, tg, 5.0, keep_path=True)
    o = outs[0]
    assert o.exits and o.exit_face == "y >= -2.5" and 0.39 < o.exit_time < 0.41 and o.depth > 0.4
    assert o.peak_speed > 10 and o.peak_tau[0] > 1000
    assert paths.shape[1] == 2 and np.all(np.isfinite(paths[0]))
    c = H.hold_continuous(pa1, PAPER_HANDOVER, states[0], cst[0], None, 5.0)
    assert c.exits and c.exit_face == "y >= -2.5" and abs(c.exit_time - o.exit_time) < 0.01
    assert 0.4 < c.depth < o.depth  # the sampled loop overshoots a little more


def test_hold_durations_and_quantiles():
    k = np.array([1, 0, 1, 0, 0, 0, 1, 1, 0, 0])
    t = np.arange(10) * 0.5
    done, cens = H.hold_durations(k, t)
    assert done == [0.5, 1.5] and cens == [0.5]
    q = H.quantiles([1.0, 2.0, 3.0])
    assert q["min"] == 1.0 and q["median"] == 2.0 and q["max"] == 3.0 and q["n"] == 3
    assert H.quantiles([]) is None


def test_budget_fields_and_validation():
    @dataclass(frozen=True)
    class B:
        name: str = "ci"
        seed: int = 5
        handover_states: int = 7
        handover_ladder: tuple = (1, 3)

    hb = H.handover_budget(B())
    assert hb.states == 7 and hb.ladder == (1, 3) and hb.seed == 5
    assert hb.samples == H.PROFILE_DEFAULTS["standard"]["samples"]  # ci reads the standard entry
    for bad in (dict(hold=4.0), dict(states=0), dict(ladder=(2, 4)), dict(ladder=(1,)), dict(samples=-1)):
        with pytest.raises(InvalidParameter):
            H.HandoverBudget(**bad)


# -- the claims --------------------------------------------------------------------------------------------------

def test_registered_for_every_shipped_set():
    for sc in PAPER_SCENARIOS.values():
        s = sc.polytope.name
        for fam in (HC.FAMILY_AFTER, HC.FAMILY_EFFORT):
            assert f"{fam}/{s}" in REGISTRY
            for r in READINGS:
                assert f"{fam}.{r}/{s}" in REGISTRY
        assert f"{HC.FAMILY_DWELL}/{s}" in REGISTRY
        assert not REGISTRY[f"{HC.FAMILY_AFTER}/{s}"].gated


def test_paper_autonomy_leaves_and_the_witness_replays(claims_pa1, results_pa1):
    cid = "thm3.autonomy-after-handover/T"
    r = results_pa1[cid]
    assert r.verdict is Verdict.FALSIFIED
    ev = r.evidence
    first = ev["per_handover"][0]
    assert first["exit_face"] == "y >= -2.5" and first["depth"] > 0.4 and first["peak_tau_over_limits"][0] > 500
    assert ev["decisive"]["t"] == pytest.approx(10.9325)
    doc = _roundtrip(cid, r.witness)
    c = claims_pa1[cid]
    validate_witness(doc, claim=c)
    rep = c.replay(doc["witness"])
    assert rep.verdict is Verdict.FALSIFIED, rep.summary
    # a well-formed witness whose record is not what the hold does is not reproduced
    forged = copy.deepcopy(doc["witness"])
    forged["recorded"]["min_margin"] = 0.01
    assert c.replay(forged).verdict is not Verdict.FALSIFIED


@pytest.mark.parametrize("field,value", [
    (("handover", "controller", "alpha_c"), [0.0, 0.0, 0.0]),
    (("handover", "controller", "t0"), 0.0),
    (("handover", "controller", "psi0_eta"), [1.0, 1.0, 1.0]),
    (("handover", "controller", "kappa_hat"), [-1.0, 0.0, 0.0]),
    (("handover", "eta"), [0.0, 0.0, 0.0]),
    (("reading", "name"), "capped-envelope"),
    (("simulation", "dt"), 0.001),
    (("simulation", "hold"), 1.0),
    (("loop",), "nowhere"),
])
def test_tampered_witness_is_refused(claims_pa1, results_pa1, field, value):
    cid = "thm3.autonomy-after-handover/T"
    doc = _roundtrip(cid, results_pa1[cid].witness)
    node = doc["witness"]
    for k in field[:-1]:
        node = node[k]
    node[field[-1]] = value
    with pytest.raises(WitnessError):
        validate_witness(doc, claim=claims_pa1[cid])


def test_a_reading_that_removes_the_exit_turns_the_verdict(results_pa1):
    paper = results_pa1["thm3.autonomy-after-handover/T"]
    near = results_pa1["thm3.autonomy-after-handover.nearest-shrunken/T"]
    assert paper.verdict is Verdict.FALSIFIED
    assert near.verdict is Verdict.NOT_REFUTED, near.summary
    assert near.evidence["handover_states"]["left_P_a"] == 0 and near.evidence["n_cases"] >= 2
    assert "not the paper" in near.evidence["reading"]["label"]


class _FlippedPosition:
    """A planted fault: the autonomy with the sign of its position feedback flipped (it sees -e_eta)."""

    def __init__(self, design):
        self.design = design

    def __getattr__(self, name):
        return getattr(self.design, name)

    def _mirror(self, eta, eta_d):
        e = tracking_error(eta, eta_d)
        return np.asarray(eta, dtype=float) + e  # eta - (eta + e) = -e

    def output(self, t, eta, V, eta_d, eta_d_dot, state):
        return self.design.output(t, eta, V, self._mirror(eta, eta_d), eta_d_dot, state)

    def virtual_control(self, t, eta, eta_d, eta_d_dot, state):
        return self.design.virtual_control(t, eta, self._mirror(eta, eta_d), eta_d_dot, state)


def test_planted_sign_flipped_position_gain_is_caught(pa1):
    faulty = replace(pa1, controller=_FlippedPosition(pa1.controller))
    c = _claims(faulty)["thm3.autonomy-after-handover.nearest-shrunken/T"]
    r = c.checked(SMALL_BUDGET)
    assert r.verdict is Verdict.FALSIFIED, r.summary  # the same reading holds with the unfaulted autonomy
    assert c.replay(_roundtrip(c.id, r.witness)["witness"]).verdict is Verdict.FALSIFIED


def test_effort_claim_fails_with_the_papers_tau_and_holds_when_saturated(claims_pa1, results_pa1):
    paper = results_pa1["thm3.handover-effort/T"]
    assert paper.verdict is Verdict.FALSIFIED
    q = paper.evidence["peak_over_limit"]
    assert q["min"] > 100 and q["n"] >= 2 and {"median", "q90", "max"} <= set(q)
    c = claims_pa1["thm3.handover-effort/T"]
    assert c.replay(_roundtrip(c.id, paper.witness)["witness"]).verdict is Verdict.FALSIFIED
    sat = results_pa1["thm3.handover-effort.saturated-antiwindup/T"]
    assert sat.verdict is Verdict.NOT_REFUTED and sat.evidence["peak_over_limit"]["max"] <= 1.0


def test_effort_claim_holds_with_limits_the_autonomy_stays_within(pa1):
    big = replace(pa1, actuator_limits=np.array([1e7, 1e7, 1e7]))
    r = _claims(big)["thm3.handover-effort/T"].checked(SMALL_BUDGET)
    assert r.verdict is Verdict.NOT_REFUTED, r.summary


def test_dwell_claim_and_its_replay(claims_pa1):
    c = claims_pa1["thm3.dwell/T"]
    r = c.checked(SMALL_BUDGET)
    assert r.verdict is Verdict.FALSIFIED, r.summary
    lad = r.evidence["ladder"]
    assert [row["factor"] for row in lad] == [1, 2] and r.evidence["numpy_campaign_agrees_at_h"]
    assert all(row["min_in_periods"] <= HC.CHATTER_PERIODS for row in lad)
    doc = _roundtrip(c.id, r.witness)
    validate_witness(doc, claim=c)
    assert c.replay(doc["witness"]).verdict is Verdict.FALSIFIED
    forged = copy.deepcopy(doc["witness"])
    forged["recorded"]["min_holds"] = [0.5, 0.5]
    assert c.replay(forged).verdict is not Verdict.FALSIFIED


def test_dwell_rule_holds_on_holds_that_do_not_shrink(pa1, monkeypatch):
    an = HC.analysis_for(pa1, SMALL_CTX)
    fake = [{"factor": f, "control_period": pa1.dt / f, "dt": pa1.dt / f, "engagements": 3,
             "holds": [0.05, 0.08, 0.2], "censored": [], "per_case": {"own-case": ([0.05, 0.08, 0.2], [])},
             "seconds": 0.0, "engine": "numpy"} for f in (1, 2)]
    monkeypatch.setattr(an, "_dwell", fake)
    monkeypatch.setattr(an.camp, "trajectories", [replace(t, holds=[(0.0, d, False) for d in (0.05, 0.08, 0.2)])
                                                  for t in an.camp.trajectories])
    r = HC.dwell_verdict("thm3.dwell/T", pa1, SMALL_CTX, False)
    assert r.verdict is Verdict.NOT_REFUTED, r.summary


@slow
def test_failing_paths_and_the_figure(pa1):
    from usv_verify.claims.figure_data import handover_figure_data
    from usv_verify.output.handover_figures import handover_figure
    doc = HC.failing_paths(pa1, SMALL_CTX)
    assert doc["n_failing"] >= 1 and doc["paths"]
    record = handover_figure_data(pa1, SMALL_CTX)  # the same paths, as the results document's figure record
    fig = handover_figure(record)
    assert fig["svg"].startswith("<svg") and fig["kind"] == "handover" and "failing" in fig["caption"]
    assert handover_figure({**record, "data": {**record["data"], "paths": []}}) is None
