"""Parametrize property tests over registry claims, one test per claim id, marked with it."""

import pytest

from usv_verify.claims import claim_ids


def claim_params(*prefixes: str):
    ids = [i for i in claim_ids() if i.startswith(prefixes)]
    assert ids, f"no claim starts with {prefixes}"
    return [pytest.param(i, id=i, marks=pytest.mark.claim(i)) for i in ids]
