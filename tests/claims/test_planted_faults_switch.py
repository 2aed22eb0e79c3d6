"""Planted faults in the shared switch must turn the invariance verdicts (issue: safety analyses)."""

import dataclasses
import numpy as np
import pytest

from usv_verify.sim import simulator
from usv_verify.claims import invariance_claims, run_claim
from usv_verify.profiles import get_budget
from usv_verify.scenarios import get_scenario
from usv_verify.verdicts import Verdict




def _ignore_dangerous(k_prev, row_safe, row_dangerous, rows):
    """Fault: k_sf ignores the dangerous set (never hands control to the autonomy)."""
    safe = row_safe[:, rows].all(axis=-1)
    return np.where(safe, 1.0, k_prev)


def _never_release(k_prev, row_safe, row_dangerous, rows):
    """Fault: once the autonomy has the vessel it keeps it, and it takes it from t = 0."""
    return np.zeros_like(k_prev)


@pytest.mark.slow
def test_switch_ignoring_the_dangerous_set_is_caught_within_the_ci_budget(numpy_engine, monkeypatch):
    monkeypatch.setattr(simulator, "switch_update_rows", _ignore_dangerous)
    # 64 trajectories, an eighth of the quick budget: caught with less than any profile spends; a 5 s horizon
    # (the numpy engine, which the fault patches, re-runs every counterexample's ladder at up to 10x the steps)
    small = dataclasses.replace(get_budget("quick"), invariance_trajectories=64)
    sc = dataclasses.replace(get_scenario("paper-fig3-pa1"), t_final=5.0)
    ic = invariance_claims
    camp = ic.run_campaign(sc, ic.CONSISTENT, 64, small.seed, sc.t_final)
    result = ic.invariance_verdict("thm3.invariance/P_a1", sc, ic.CONSISTENT, small, campaign=camp)
    assert result.verdict is Verdict.FALSIFIED, result.summary
    w = result.witness
    assert w["case"]["min_margin"] < 0
    res = ic.replay_run(sc, ic.CONSISTENT, w["case"])
    assert res.summary.handovers[0] == 0  # the faulty switch never handed over
    assert w["scenario"] == "paper-fig3-pa1"


@pytest.mark.slow
def test_without_the_fault_the_switch_acts_and_any_exit_is_shallow():
    """The control: without the fault the first trajectories stay inside (the paper's case and the
    initial design), and whatever the whole quick budget finds, the switch hands over on its way and
    the exit is sub-millimetre (the faulty switch's witness leaves by metres, without a hand-over)."""
    run = run_claim("thm3.invariance/P_a1", get_budget("quick"))
    ev = run.result.evidence
    assert ev["search"]["paper_robustness"] > 0
    if run.result.verdict is Verdict.FALSIFIED:
        res = invariance_claims.replay_run(get_scenario("paper-fig3-pa1"), invariance_claims.CONSISTENT,
                                           run.result.witness["case"])
        assert res.summary.handovers[0] > 0 and res.summary.min_margin[0] > -1e-3
    else:
        assert ev["smallest_margin"] > 0


def test_transparency_catches_a_blend_that_leaks_tau(numpy_engine, monkeypatch):
    from usv_verify.claims import switch_claims as sw

    def leaky(k_groups, u_h, tau, law=None):
        k = np.min(k_groups, axis=-1)
        return k[..., None] * u_h + 1e-9 * tau, k

    monkeypatch.setattr(sw, "blend", leaky)
    assert run_claim("thm3.transparency", get_budget("ci")).result.verdict is Verdict.FALSIFIED


def test_latch_claim_catches_a_switch_without_memory(numpy_engine, monkeypatch):
    from usv_verify.claims import switch_claims as sw

    def forgetful(k_prev, cls):
        return np.where(cls.dangerous, 0.0, 1.0)  # hysteresis treated as safe

    monkeypatch.setattr(sw, "update_switch", forgetful)
    assert run_claim("eq48.latch", get_budget("ci")).result.verdict is Verdict.FALSIFIED
