"""Eq. 26-32, Remark 7, v: the sympy derivation checks (printed variants expected falsified)."""

import pytest

from _ids import claim_params


@pytest.mark.parametrize("claim_id", claim_params("study:derivation"))
def test_claim(claim_id, claim_check):
    run = claim_check(claim_id)
    if run.result.verdict.value == "falsified":
        assert run.result.witness is not None
