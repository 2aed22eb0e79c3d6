"""Property runs: every test here checks one registry claim under the session's profile.

The profile is the one the pytest edge (the repository's ``conftest.py``) read from
``HYPOTHESIS_PROFILE`` (``standard`` by default: derandomized, the gate's budget). The claims of this
process share one run context (:class:`usv_verify.claims.context.RunContext`), as the CLI's claims do,
so the readings of one set share their campaign. A failing test prints the claim's verdict, its witness
(the shrunk input) and the seed, so the case can be replayed with ``usv-verify replay``.
"""

import json

import pytest

from usv_verify.claims import get_claim, run_claim


def check_claim(claim_id: str, ctx):
    """Run ``claim_id`` in the run context ``ctx`` and assert its registry-expected verdict."""
    c = get_claim(claim_id)
    run = run_claim(claim_id, ctx)
    r = run.result
    b = ctx.budget
    assert r.verdict is c.expected, (
        f"claim {claim_id}: verdict {r.verdict.value}, expected {c.expected.value}\n"
        f"summary: {r.summary}\nprofile: {b.name}, seed base {b.seed}\n"
        f"witness: {json.dumps(r.witness, default=str)[:2000]}\n"
        f"evidence: {json.dumps(r.evidence, default=str)[:2000]}"
    )
    return run


@pytest.fixture
def claim_check(shared_context):
    """``claim_check(claim_id)``: the claim run in the session's shared context, its verdict asserted."""
    return lambda claim_id: check_claim(claim_id, shared_context)
