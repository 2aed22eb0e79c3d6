"""Parametrize property tests over registry claims, one test per claim id, marked with it; claims are
selected by their tags (``group:theorem3``, ``study:derivation``), never by id prefix."""

import pytest

from usv_verify.claims import REGISTRY


def claim_params(*tags: str, without: tuple[str, ...] = ()):
    ids = [i for i, c in REGISTRY.items() if any(t in c.tags for t in tags) and not any(t in c.tags for t in without)]
    assert ids, f"no claim has a tag of {tags}"
    return [pytest.param(i, id=i, marks=pytest.mark.claim(i)) for i in ids]
