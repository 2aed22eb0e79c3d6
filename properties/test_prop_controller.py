"""Remark 7, v of eq. 28 and Proposition 1: the controller's claims (I-09, I-12, I-14)."""

import pytest

from _ids import claim_params
from usv_verify.claims import get_claim
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.verdicts import Verdict


@pytest.mark.parametrize("claim_id", claim_params("group:controller", without=("study:derivation",)))
def test_claim(claim_id, claim_check):
    claim_check(claim_id)


def _paper_row(name):
    s = get_scenario(name)
    row = {k: getattr(s.reference, k)[0].tolist() for k in ("c0", "c1", "A", "w", "phase")}
    row.update(eta0=s.eta0.tolist(), V0=s.V0.tolist(), names=name)
    return row


@pytest.mark.slow
@pytest.mark.claim("rem7.guard-effect")
@pytest.mark.parametrize("sigma, verdict", [(0.1, Verdict.FALSIFIED), (1e-3, Verdict.NOT_REFUTED)],
                         ids=["sigma-0.1-breaches", "sigma-1e-3-within-10pct"])
def test_guard_effect_replay_on_paper_fig4_pa3(sigma, verdict):
    """The replay re-simulates one row: at sigma = 0.1 the guard breaches the barrier on Fig. 4 / P_a3."""
    witness = {"input": {"sigma": sigma, "scenario": "paper-fig4-pa3", "row": _paper_row("paper-fig4-pa3"),
                         "t_final": 12.0}}
    assert get_claim("rem7.guard-effect").replay(witness).verdict is verdict


@pytest.mark.claim("prop1.kappa-nonneg.euler")
def test_euler_beyond_h_b_bar_one_goes_negative_in_the_evidence(claim_check):
    ev = claim_check("prop1.kappa-nonneg.euler").result.evidence
    beyond = ev["beyond_domain_h_2.5ms_kappa0_1_omega_0"]
    assert beyond["1"]["kappa_after_steps_1_to_4"] == [0.0] * 4
    assert beyond["1.5"]["kappa_after_steps_1_to_4"][0] == pytest.approx(-0.5)
    assert abs(beyond["2.5"]["kappa_after_steps_1_to_4"][3]) > 1.0  # growing oscillation
    assert ev["paper_h_b_bar"] == pytest.approx(0.0175)
