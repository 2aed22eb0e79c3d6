"""Definition 1-2, Remark 2, eq. 15-16: the envelope and the error transformation."""

import pytest

from _ids import claim_params


@pytest.mark.parametrize("claim_id", claim_params("group:definitions"))
def test_claim(claim_id, claim_check):
    claim_check(claim_id)
