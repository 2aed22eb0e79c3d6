"""Eq. 1-5: the rotation J(phi), the skew-symmetric C(V), free-motion energy (I-01, I-03)."""

import numpy as np
import pytest

from _ids import claim_params
from usv_verify.claims import get_claim
from usv_verify.verdicts import Verdict


@pytest.mark.parametrize("claim_id", claim_params("group:plant"))
def test_claim(claim_id, claim_check):
    claim_check(claim_id)


@pytest.mark.claim("plant.energy-decay")
def test_energy_decay_witness_replays_and_evidence_shows_the_indefinite_damping(claim_check):
    run = claim_check("plant.energy-decay")
    eig = run.result.evidence["eig_sym_D"]
    np.testing.assert_allclose(eig, [-2.25, 0.72, 5.04], atol=0.01)
    V = np.asarray(run.result.witness["input"], dtype=float)
    assert V.shape == (3,)
    replayed = get_claim("plant.energy-decay").replay(run.result.witness)
    assert replayed.verdict is Verdict.FALSIFIED


@pytest.mark.claim("plant.energy-decay")
def test_energy_decay_replay_of_a_decaying_velocity_does_not_fail():
    # pure surge: dE/dt = -d11 u^2 < 0
    replayed = get_claim("plant.energy-decay").replay({"input": [1.0, 0.0, 0.0]})
    assert replayed.verdict is Verdict.NOT_REFUTED
