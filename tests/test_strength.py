"""Strength of verdicts: the invariants of CheckResult, the Clopper-Pearson bound, the registry's defaults."""

from __future__ import annotations

import math

import pytest
from hypothesis import strategies as st
from scipy.stats import binom

from usv_verify.claims import margin_claims as mc
from usv_verify.claims.registry import Claim, Method, execute
from usv_verify.claims.runner import property_check
from usv_verify.errors import InvalidParameter
from usv_verify.profiles import get_budget
from usv_verify.verdicts import CheckResult, Strength, Verdict, clopper_pearson_upper

P, NR, F = Verdict.PROVED, Verdict.NOT_REFUTED, Verdict.FALSIFIED
RIG, NUM, SMP = Strength.RIGOROUS, Strength.NUMERICAL, Strength.SAMPLED


# -- Clopper-Pearson -------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 10, 59, 76, 1000, 10**6])
def test_zero_violations_bound_is_closed_form(n):
    assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)


@pytest.mark.parametrize("k,n", [(0, 5), (1, 10), (3, 40), (7, 100), (99, 100)])
def test_bound_is_where_the_binomial_tail_is_five_percent(k, n):
    p = clopper_pearson_upper(k, n)
    assert binom.cdf(k, n, p) == pytest.approx(0.05, abs=1e-9)
    assert binom.cdf(k, n, p * 0.99) > 0.05  # any smaller p is still plausible: the bound is tight


def test_bound_is_one_when_every_case_fails():
    assert clopper_pearson_upper(4, 4) == 1.0


@pytest.mark.parametrize("k,n", [(0, 0), (-1, 3), (4, 3), (0, 2.5), (True, 3)],
                         ids=["n=0", "k<0", "k>n", "n-float", "k-bool"])
def test_bound_rejects_bad_counts(k, n):
    with pytest.raises(InvalidParameter):
        clopper_pearson_upper(k, n)


# -- CheckResult invariants ------------------------------------------------------------------

def _cr(verdict, strength, **ev):
    return CheckResult(claim_id="x", verdict=verdict, summary="s", evidence=ev, strength=strength)


@pytest.mark.parametrize("strength", [NUM, SMP])
def test_proved_needs_rigorous(strength):
    with pytest.raises(ValueError, match="rigorous"):
        _cr(P, strength)


def test_rigorous_holding_is_proved_not_not_refuted():
    with pytest.raises(ValueError, match="proved"):
        _cr(NR, RIG)


@pytest.mark.parametrize("ev,match", [
    ({"distribution": "uniform"}, "n_cases"),
    ({"n_cases": 0, "distribution": "uniform"}, "n_cases >= 1"),
    ({"n_cases": 3.0, "distribution": "uniform"}, "integer"),
    ({"n_cases": 3}, "distribution"),
    ({"n_cases": 3, "distribution": "  "}, "distribution"),
], ids=["no-n", "n-zero", "n-float", "no-distribution", "blank-distribution"])
def test_sampled_not_refuted_states_its_coverage(ev, match):
    with pytest.raises(ValueError, match=match):
        _cr(NR, SMP, **ev)


def test_sampled_not_refuted_gets_its_bound_and_json_has_strength():
    r = _cr(NR, SMP, n_cases=76, distribution="76 random trajectories")
    assert r.evidence["violation_probability_upper_95"] == pytest.approx(1 - 0.05 ** (1 / 76))
    doc = r.to_json()
    assert doc["strength"] == "sampled" and doc["evidence"]["violation_probability_upper_95"] < 0.04


def test_numerical_not_refuted_needs_no_sample_size():
    assert _cr(NR, NUM).strength is NUM


# -- the registry fills and downgrades -------------------------------------------------------

def _claim(method, result):
    return Claim(id="x", source="s", statement="s", method=method, check=lambda b: result, expected=NR)


def test_an_unstated_certificate_proof_is_downgraded():
    run = execute(_claim(Method.CERTIFICATE, CheckResult(claim_id="x", verdict=P, summary="box")), "quick")
    assert run.result.verdict is NR and run.result.strength is NUM
    assert "downgraded from proved" in run.result.summary and run.result.evidence["downgraded_from"] == "proved"


@pytest.mark.parametrize("method", [Method.LINEARIZATION, Method.SIMULATION, Method.PROPERTY])
def test_no_unstated_proof_survives_outside_symbolic(method):
    run = execute(_claim(method, CheckResult(claim_id="x", verdict=P, summary="ok")), "quick")
    assert run.result.verdict is NR and run.result.strength is NUM


def test_a_symbolic_proof_is_rigorous_and_a_symbolic_falsification_numerical():
    run = execute(_claim(Method.SYMBOLIC, CheckResult(claim_id="x", verdict=P, summary="ok")), "quick")
    assert run.result.verdict is P and run.result.strength is RIG
    w = CheckResult(claim_id="x", verdict=F, summary="no", witness={"point": 1})
    assert execute(_claim(Method.SYMBOLIC, w), "quick").result.strength is NUM


def test_a_simulation_without_distribution_is_marked_unstated():
    r = CheckResult(claim_id="x", verdict=NR, summary="ok", evidence={"n_cases": 12, "domain": "the box"})
    run = execute(_claim(Method.SIMULATION, r), "quick")
    ev = run.result.evidence
    assert run.result.strength is SMP and ev["distribution_stated"] is False and "the box" in ev["distribution"]
    assert ev["violation_probability_upper_95"] == pytest.approx(1 - 0.05 ** (1 / 12))


def test_an_explicitly_numerical_proof_is_an_error_not_a_proof():
    def check(b):
        return CheckResult(claim_id="x", verdict=P, summary="ok", strength=NUM)
    run = execute(Claim(id="x", source="s", statement="s", method=Method.CERTIFICATE, check=check, expected=P), "quick")
    assert run.result.verdict is Verdict.ERROR and "rigorous" in run.result.summary
    assert run.to_json()["strength"] == "numerical"


# -- checks that state their strength --------------------------------------------------------

def test_property_check_counts_distinct_cases_and_states_its_distribution():
    r = property_check("x", st.just(1.0), lambda x: None, get_budget("quick"), domain="the constant 1")
    assert r.verdict is NR and r.strength is SMP
    assert r.evidence["n_cases"] == 1 and r.evidence["n_calls"] >= 1
    assert "Hypothesis" in r.evidence["distribution"] and "the constant 1" in r.evidence["distribution"]
    assert r.evidence["violation_probability_upper_95"] == pytest.approx(0.95)


def test_property_check_distinct_count_on_many_values():
    r = property_check("x", st.integers(0, 3), lambda x: None, get_budget("quick"), domain="0..3")
    assert 1 <= r.evidence["n_cases"] <= 4 <= r.evidence["n_calls"]


@pytest.mark.slow
def test_the_settled_lyapunov_certificate_is_numerical_not_a_proof():
    r = mc.check_settled_stable(None, trajectory=False)
    assert r.verdict is NR and r.strength is NUM and "not proved" in r.summary
    assert r.evidence["certificate"]["certified"] is True
    assert math.isfinite(r.evidence["certificate"]["radius"]) and "strength_note" in r.evidence


@pytest.mark.slow
def test_an_invariance_campaign_counts_its_initial_design_as_its_independent_cases():
    """The search counts its initial design's independent draws (not its face pushes, nor CMA-ES): they are
    the campaign's independent cases (a count of 0 made every not-refuted invariance verdict state
    n_cases = 1)."""
    from usv_verify.claims.invariance_claims import paper_campaign
    from usv_verify.profiles import get_budget
    camp = paper_campaign("paper-fig4-pa4", get_budget("quick"))["consistent"]
    designs = sum(r.design.n for r in camp.reports)
    assert designs > 0 and camp.n_design == designs
    assert camp.n_design < camp.n_trajectories
    d = camp.design()
    assert d["n"] == designs and 0 <= d["exits"] <= d["n"]
    lo, hi = d["clopper_pearson_95"]
    assert 0.0 <= lo <= d["rate"] <= hi <= 1.0
