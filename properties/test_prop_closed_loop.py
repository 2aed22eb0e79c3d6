"""Theorem 1 in autonomy mode and Fig. 5-6: simulation-backed closed-loop claims.

``test_claim`` asserts each claim's registry-expected verdict under the active
profile; ``test_witness_replays`` writes each falsifying witness through JSON
and replays it (one scenario, re-simulated alone), which must reproduce the
verdict and, for Theorem 1, the same stop message.
"""

import json

import pytest

from _ids import claim_params
from usv_verify.claims import REGISTRY, run_claim
from usv_verify.verdicts import Verdict

PREFIXES = ("group:theorem1", "group:fig5-6")
_RUNS = {}  # claim id -> ClaimRun of test_claim, reused by the replay test (speed only)


@pytest.mark.slow
@pytest.mark.parametrize("claim_id", claim_params(*PREFIXES))
def test_claim(claim_id, claim_check):
    _RUNS[claim_id] = claim_check(claim_id)


FALSIFIED = [p for p in claim_params(*PREFIXES) if REGISTRY[p.values[0]].expected is Verdict.FALSIFIED]


@pytest.mark.slow
@pytest.mark.parametrize("claim_id", FALSIFIED)
def test_witness_replays(claim_id, shared_context):
    run = _RUNS.get(claim_id) or run_claim(claim_id, shared_context)
    assert run.result.verdict is Verdict.FALSIFIED, run.result.summary
    witness = json.loads(json.dumps(run.result.witness))
    replayed = REGISTRY[claim_id].replay(witness)
    assert replayed.verdict is Verdict.FALSIFIED, replayed.summary
    if claim_id == "thm1.autonomy":
        # the batch's first failing scenario, simulated alone, stops the same way at the same time
        assert replayed.evidence["message"] == witness["message"]
        assert replayed.evidence["status"] == witness["status"]
