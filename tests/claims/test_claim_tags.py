"""Claims are recognised by their tags (issue 16.5): the vocabulary is validated, every registered claim
carries the tags the rest of the suite reads, and ``usv-verify claims --tag`` selects by them."""

from __future__ import annotations

import pytest

from usv_verify.claims import REGISTRY
from usv_verify.claims.registry import COSTS, GROUPS, Claim, Method
from usv_verify.profiles import get_budget
from usv_verify.verdicts import Verdict


def _claim(tags):
    return Claim(id="x.y/z", source="-", statement="-", method=Method.PROPERTY, check=None,
                 expected=Verdict.NOT_REFUTED, tags=tags)


@pytest.mark.parametrize("tags, what", [
    (("invariance",), "must be 'key:value'"),
    (("colour:red",), "must be 'key:value'"),
    (("family:a", "family:b"), "more than one family"),
    (("group:nowhere",), "group=.nowhere. is invalid: must be one of"),
    (("cost:free",), "cost=.free. is invalid: must be one of"),
])
def test_a_malformed_tag_is_refused(tags, what):
    with pytest.raises(ValueError, match=what):
        _claim(tags)


def test_every_registered_claim_carries_one_family_and_one_known_group():
    for c in REGISTRY.values():
        assert len(c.tag_values("family")) == 1 and c.group in GROUPS, c.id
        assert c.tag("cost") in (None, *COSTS), c.id
    # a claim without a family tag is its own family (never an id parsed)
    assert _claim(()).family == "x.y/z"


def test_the_quick_profile_skips_exactly_the_expensive_claims():
    quick = get_budget("quick")
    skipped = {c.id for c in REGISTRY.values() if quick.skips(c.tags, c.gated)}
    assert skipped == {c.id for c in REGISTRY.values() if c.tag("cost") == "expensive" and not c.gated}
    assert "thm1.autonomy.continuous" in skipped and "thm3.invariance/P_a1" not in skipped
    # a gated claim is never skipped, whatever its tags
    assert not quick.skips(("cost:expensive",), True)


def test_the_claims_of_one_set_share_a_campaign_and_robustness_ladders_do_not():
    share = {c.id: c.tag("share") for c in REGISTRY.values() if "study:invariance" in c.tags}
    assert share["thm3.invariance/P_a1"] == share["thm3.invariance.human-only/P_a1"] == "campaign/P_a1"
    assert share["thm3.invariance.saturation/P_a1"] is None


def test_claims_tag_selects_and_bad_tags_exit_2(capsys):
    from usv_verify.cli import main
    assert main(["claims", "--tag", "study:invariance", "--tag", "set:P_a3", "--list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == [c.id for c in REGISTRY.values() if "study:invariance" in c.tags and c.tag("set") == "P_a3"]
    assert len(listed) == 4
    for argv, words in ((["--tag", "nocolon"], "KEY:VALUE"), (["--tag", "colour:red"], "unknown key 'colour'"),
                        (["--tag", "set:P_a9"], "values here: P_a1, P_a2, P_a3, P_a4")):
        assert main(["claims", *argv, "--list"]) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1, err


def test_deferred_claims_keep_their_place_and_a_failing_builder_fails_every_read():
    from usv_verify.claims.registry import _Registry

    def c(cid):
        return Claim(id=cid, source="-", statement="-", method=Method.PROPERTY, check=None,
                     expected=Verdict.NOT_REFUTED)

    reg = _Registry()
    reg.add(c("a"))
    reg.defer(lambda: [c("b1"), c("b2")])
    reg.add(c("z"))
    assert reg._pending == 1 and list(reg) == ["a", "b1", "b2", "z"] and reg._pending == 0
    with pytest.raises(ValueError, match="twice"):
        reg.add(c("b1"))
    bad = _Registry()
    bad.add(c("a"))

    def broken():
        raise OSError("scenario file unreadable")
    bad.defer(broken)
    for _ in range(2):  # never a silently empty or partial registry
        with pytest.raises(OSError, match="unreadable"):
            len(bad)
