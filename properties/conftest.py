"""Property runs: every test here checks one registry claim under the active profile.

The profile comes from ``HYPOTHESIS_PROFILE`` (``ci`` by default: derandomized,
small budgets). A failing test prints the claim's verdict, its witness (the
shrunk input) and the seed, so the case can be replayed with
``usv-verify replay``.
"""

import json

import pytest
from hypothesis import settings

from usv_verify.claims import get_claim, run_claim
from usv_verify.profiles import active_profile_name, get_budget, register_hypothesis_profiles

register_hypothesis_profiles()
settings.load_profile(active_profile_name())


def pytest_report_header(config):
    b = get_budget()
    return (f"usv-verify profile: {b.name} (max_examples={b.max_examples}, sim_batch={b.sim_batch}, "
            f"sim_batches={b.sim_batches}, derandomize={b.derandomize}, seed={b.seed})")


def check_claim(claim_id: str):
    """Run ``claim_id`` under the active profile and assert its registry-expected verdict."""
    c = get_claim(claim_id)
    run = run_claim(claim_id, get_budget())
    r = run.result
    assert r.verdict is c.expected, (
        f"claim {claim_id}: verdict {r.verdict.value}, expected {c.expected.value}\n"
        f"summary: {r.summary}\nprofile: {get_budget().name}, seed base {get_budget().seed}\n"
        f"witness: {json.dumps(r.witness, default=str)[:2000]}\n"
        f"evidence: {json.dumps(r.evidence, default=str)[:2000]}"
    )
    return run


@pytest.fixture
def claim_check():
    return check_claim
