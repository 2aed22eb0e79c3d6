"""Assumption 1, compactness, Lemma 1 readings, Remark 4 on the paper's four sets (certificates)."""

import pytest

from _ids import claim_params


@pytest.mark.parametrize("claim_id", claim_params("group:sets"))
def test_claim(claim_id, claim_check):
    claim_check(claim_id)
