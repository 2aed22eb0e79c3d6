"""Linearized robustness margins of the FTPPC loop (usv_verify.analyses.margins): settled, frozen-time, sampled."""

import pytest

from _ids import claim_params


@pytest.mark.parametrize("claim_id", claim_params("group:margins"))
def test_claim(claim_id, claim_check):
    claim_check(claim_id)
