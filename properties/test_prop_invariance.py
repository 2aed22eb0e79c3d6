"""Theorem 3 and eq. 46-48: invariance per set and reading, transparency, latch, switching.

The robustness ladders (saturation, disturbance, mismatch, controller period)
are long sweeps: they run under the dev and thorough profiles; under ci they
are left to `usv-verify report --profile standard` (the gated invariance claims
are also checked by `usv-verify check` in CI).
"""

import pytest

from _ids import claim_params
from usv_verify.profiles import active_profile_name

ROBUSTNESS = ("thm3.invariance.saturation", "thm3.invariance.disturbance", "thm3.invariance.mismatch",
              "thm3.invariance.period")


def _params():
    out = []
    for p in claim_params("thm3.", "eq48."):
        cid = p.values[0]
        marks = list(p.marks) + [pytest.mark.slow]
        if cid.startswith(ROBUSTNESS):
            marks.append(pytest.mark.skipif(active_profile_name() in ("ci", "quick"),
                                            reason="long robustness sweep: run with HYPOTHESIS_PROFILE=dev"))
        out.append(pytest.param(cid, id=cid, marks=marks))
    return out


@pytest.mark.parametrize("claim_id", _params())
def test_claim(claim_id, claim_check):
    claim_check(claim_id)
