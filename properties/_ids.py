"""Parametrize property tests over registry claims, one test per claim id, marked with it; claims are
selected by their tags (``group:theorem3``, ``study:derivation``), never by id prefix."""

import pytest

from usv_verify.claims import REGISTRY


#: claims whose ``cost:`` tag puts their property run in the slow set (``pytest -m slow``, CI)
SLOW_COSTS = ("heavy", "expensive")


def claim_params(*tags: str, without: tuple[str, ...] = ()):
    """One param per claim with a tag of ``tags`` (none of ``without``), marked with its id, and ``slow``
    when its ``cost:`` is in :data:`SLOW_COSTS` (the campaigns and studies: left to ``pytest -m slow``)."""
    ids = [i for i, c in REGISTRY.items() if any(t in c.tags for t in tags) and not any(t in c.tags for t in without)]
    assert ids, f"no claim has a tag of {tags}"
    return [pytest.param(i, id=i, marks=[pytest.mark.claim(i)] +
                         ([pytest.mark.slow] if REGISTRY[i].tag("cost") in SLOW_COSTS else [])) for i in ids]
