"""Regression tests of six defects: the quick profile's skipped claims reported as unexpected, the hand-over
budget of an unlisted profile, a dataclass field declared twice, bare ``ValueError`` in validation, and
comments that narrate history."""

from __future__ import annotations

import ast
import dataclasses
import io
import re
from pathlib import Path

import pytest

from usv_verify.errors import InvalidParameter, UnknownName

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "usv_verify"


def _sources():
    return [p for p in sorted(PACKAGE_DIR.rglob("*.py")) if "__pycache__" not in p.parts]


# -- 1. print_unexpected and the claims a profile skips ------------------------------------------------------

def _fake_claim(cid, tags, gated=False):
    from usv_verify.claims.registry import Claim, Method
    from usv_verify.verdicts import Verdict
    return Claim(id=cid, source="-", statement="-", method=Method.PROPERTY, check=None,
                 expected=Verdict.NOT_REFUTED, tags=tags, gated=gated)


def test_claims_the_quick_profile_skips_are_not_unexpected():
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.registry import ClaimRun, execute
    from usv_verify.cli.common import print_unexpected
    from usv_verify.profiles import get_budget
    from usv_verify.verdicts import CheckResult, Verdict
    quick = get_budget("quick")
    skipped = [c for c in REGISTRY.values() if quick.skips(c.tags, c.gated)]
    assert skipped, "the quick profile skips no registered claim"
    runs = [execute(c, quick) for c in skipped]  # a skipped claim returns at once, inconclusive
    assert all(r.result.verdict is Verdict.INCONCLUSIVE and not r.matches_expected for r in runs)
    # a fake claim the profile skips, and one it runs whose verdict differs from its expectation
    fake_skipped = _fake_claim("fake.expensive/x", ("cost:expensive",))
    odd = _fake_claim("fake.light/x", ("cost:light",))
    runs += [ClaimRun(fake_skipped, CheckResult(claim_id=fake_skipped.id, verdict=Verdict.INCONCLUSIVE,
                                                summary="not run"), 0.0),
             ClaimRun(odd, CheckResult(claim_id=odd.id, verdict=Verdict.ERROR, summary="boom"), 0.0)]
    out = io.StringIO()
    print_unexpected(runs, stream=out, budget=quick)
    text = out.getvalue()
    assert f"({len(skipped) + 1} claims not run in the quick profile" in text
    assert "UNEXPECTED: 1 claim(s)" in text and "fake.light/x" in text
    for r in runs[:-1]:
        assert f"  {r.claim.id}:" not in text


# -- 2. the hand-over budget of each profile -----------------------------------------------------------------

def test_handover_budget_of_the_standard_profile_and_its_alias():
    from usv_verify.analyses import handover as H
    from usv_verify.profiles import ALIASES, PROFILES, get_budget
    # every profile has its own entry (none falls back to another's), and no entry names an unknown profile
    assert set(H.PROFILE_DEFAULTS) == set(PROFILES)
    std = H.handover_budget(get_budget("standard"))
    # the standard budget the README and docs/interpretations.md state: 8 samples per family, at most
    # 32 hand-over states, 3 perturbations each
    assert (std.samples, std.states, std.perturbations, std.continuous, std.ladder) == (8, 32, 3, 2, (1, 2, 4, 10))
    assert ALIASES["ci"] == "standard"

    @dataclasses.dataclass(frozen=True)
    class Ci:
        name: str = "ci"
        seed: int = 20261213

    ci = H.handover_budget(Ci())
    assert (ci.samples, ci.states, ci.perturbations, ci.continuous, ci.ladder) == \
        (std.samples, std.states, std.perturbations, std.continuous, std.ladder)
    quick = H.handover_budget(get_budget("quick"))
    assert quick.states == H.PROFILE_DEFAULTS["quick"]["states"] != std.states


def test_handover_budget_of_an_unknown_profile_names_the_known_ones():
    from usv_verify.analyses import handover as H

    @dataclasses.dataclass(frozen=True)
    class Odd:
        name: str = "nightly"
        seed: int = 1

    with pytest.raises(UnknownName) as info:
        H.handover_budget(Odd())
    assert isinstance(info.value, InvalidParameter)
    msg = str(info.value)
    assert "'nightly'" in msg and "profile" in msg
    for known in ("quick", "standard", "dev", "thorough", "ci"):
        assert known in msg


# -- 3. each dataclass field declared once -------------------------------------------------------------------

def _is_dataclass_decorator(node: ast.expr) -> bool:
    target = node.func if isinstance(node, ast.Call) else node
    return (isinstance(target, ast.Name) and target.id == "dataclass") or \
        (isinstance(target, ast.Attribute) and target.attr == "dataclass")


def test_no_dataclass_declares_a_field_twice():
    repeats = []
    n_classes = 0
    for path in _sources():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for cls in ast.walk(tree):
            if not isinstance(cls, ast.ClassDef) or not any(map(_is_dataclass_decorator, cls.decorator_list)):
                continue
            n_classes += 1
            names = [s.target.id for s in cls.body if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name)]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                repeats.append(f"{path.relative_to(PACKAGE_DIR.parent)}:{cls.lineno} {cls.name}: {', '.join(dup)}")
    assert n_classes > 10, "no dataclass found: the scan is broken"
    assert not repeats, "fields declared more than once:\n" + "\n".join(repeats)


def test_report_outcome_has_each_field_once():
    from usv_verify.cli.report import ReportOutcome
    names = [f.name for f in dataclasses.fields(ReportOutcome)]
    assert len(names) == len(set(names)) and "runs" in names


# -- 4. validation raises the project's InvalidParameter ------------------------------------------------------

@pytest.mark.parametrize("tags, field", [
    (("invariance",), "tags"),
    (("colour:red",), "tags"),
    (("family:a", "family:b"), "tags"),
    (("group:nowhere",), "group"),
    (("cost:free",), "cost"),
])
def test_claim_validation_raises_invalid_parameter(tags, field):
    with pytest.raises(InvalidParameter) as info:
        _fake_claim("x.y/z", tags)
    assert info.value.name.endswith(field) and "x.y/z" in str(info.value)
    assert str(info.value).startswith(info.value.name)


@pytest.mark.parametrize("changes, field", [
    (dict(invariance_trajectories=15), "invariance_trajectories"),
    (dict(invariance_trajectories=True), "invariance_trajectories"),
    (dict(invariance_trajectories=100.0), "invariance_trajectories"),
    (dict(certify="some"), "certify"),
])
def test_budget_validation_raises_invalid_parameter(changes, field):
    from usv_verify.profiles import get_budget
    with pytest.raises(InvalidParameter) as info:
        dataclasses.replace(get_budget("standard"), **changes)
    assert info.value.name == field and str(info.value).startswith(f"{field}=")
    assert info.value.value == next(iter(changes.values()))


# -- 6. no comment or docstring narrates history --------------------------------------------------------------

HISTORY = re.compile(r"issue [0-9]+|former home", re.IGNORECASE)


def test_no_comment_or_docstring_refers_to_an_issue_or_a_former_home():
    hits = []
    for path in _sources():
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{path.relative_to(PACKAGE_DIR.parent)}:{k}: {line.strip()}")
    assert not hits, "say what the code does, not its history:\n" + "\n".join(hits)
