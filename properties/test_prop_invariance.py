"""Theorem 3 and eq. 46-48: invariance per set and reading, transparency, latch, switching.

The robustness ladders (saturation, disturbance, mismatch, controller period)
are long sweeps: they run under the dev and thorough profiles; under ci they
are left to `usv-verify report --profile standard`. The gated per-set invariance
readings (`thm3.invariance*/<set>` but printed-eq46; 10,000 trajectories on the
consistent reading under ci) are the gate's claims: under ci and quick they are checked by `usv-verify check`, which
`.ci/run` runs right after the tests at the same budget, and here under dev and
thorough. The mechanics of those claims (halving, ladder, witnesses,
certification, the slack rule) are tested at the quick budget in
`tests/claims/test_invariance_claims.py`.
"""

import pytest

from _ids import claim_params
from usv_verify.claims import get_claim



def _params():
    out = []
    for p in claim_params("group:theorem3"):
        cid = p.values[0]
        c = get_claim(cid)
        marks = list(p.marks)
        if "study:handover" in c.tags:
            marks.append(pytest.mark.long_study("hand-over study (15-20 s of CPU per set): tests/claims/test_handover_claims.py "
                                                   "checks its verdicts and planted faults, the report runs it"))
        elif "study:robustness" in c.tags:
            marks.append(pytest.mark.long_study("long robustness sweep"))
        elif "study:invariance" in c.tags and c.gated:
            marks.append(pytest.mark.long_study("a campaign of the gate: `usv-verify check` runs it at this budget "
                                                   "(.ci/run, after the tests)"))
        out.append(pytest.param(cid, id=cid, marks=marks))
    return out


@pytest.mark.parametrize("claim_id", _params())
def test_claim(claim_id, claim_check):
    claim_check(claim_id)
