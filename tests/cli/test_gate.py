"""The CI gate: exit 0 on expected verdicts, 1 on any mismatch (both ways), 2 on bad input."""

import json
import re

import pytest

from usv_verify.cli import main
from usv_verify.scenarios.shipped import scenario_text


def _config(tmp_path, gates: str) -> str:
    text = scenario_text("paper-fig4-pa3")
    text = re.sub(r"\[\[gate\]\].*", "", text, flags=re.S) + gates
    path = tmp_path / "case.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
def test_gate_fails_when_a_gated_claim_is_set_up_to_fail(tmp_path, capsys):
    cfg = _config(tmp_path, '\n[[gate]]\nclaim = "thm3.invariance.human-only"\nexpected = "not-refuted"\n')
    rc = main(["check", "--config", cfg, "--profile", "quick", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert not doc["passed"] and doc["mismatches"][0]["verdict"] == "falsified"
    assert "usv-verify replay" in doc["mismatches"][0]["command"]


@pytest.mark.slow
def test_gate_passes_when_verdicts_match(tmp_path, capsys):
    cfg = _config(tmp_path, '\n[[gate]]\nclaim = "thm3.invariance.human-only"\nexpected = "falsified"\n'
                            '\n[[gate]]\nclaim = "thm3.invariance.global-clock"\nexpected = "falsified"\n')
    rc = main(["check", "--config", cfg, "--profile", "quick"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "gate: pass" in out


def test_gate_exits_2_with_one_line_on_a_malformed_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text("paper-fig3-pa1").replace("[switch]", "[switch]\nb3 = 1.0", 1))
    rc = main(["check", "--config", str(bad)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "switch.b3" in err


def test_gate_exits_2_on_a_missing_file(tmp_path, capsys):
    rc = main(["check", "--config", str(tmp_path / "nope.toml")])
    assert rc == 2 and "nope.toml" in capsys.readouterr().err


def test_report_rejects_an_unknown_profile(capsys, tmp_path):
    rc = main(["report", "--profile", "enormous", "--out", str(tmp_path)])
    assert rc == 2 and "enormous" in capsys.readouterr().err


def test_an_inconclusive_gated_claim_is_undecided_below_the_standard_budget_and_a_mismatch_at_it():
    from usv_verify.claims.registry import Claim, ClaimRun, Method
    from usv_verify.claims.session import gate_outcome
    from usv_verify.profiles import get_budget
    from usv_verify.verdicts import CheckResult, Strength, Verdict

    claim = Claim(id="thm3.invariance/test", source="-", statement="-", method=Method.SIMULATION, check=None,
                  expected=Verdict.FALSIFIED, gated=True)
    run = ClaimRun(claim, CheckResult(claim_id=claim.id, verdict=Verdict.INCONCLUSIVE, summary="closest approach "
                                      "within the slack", strength=Strength.SAMPLED), 0.0)
    quick = gate_outcome([run], get_budget("quick"))
    assert quick.status == "undecided" and not quick.passed and not quick.mismatches
    assert "quick profile" in quick.undecided[0]["why"]
    standard = gate_outcome([run], get_budget("standard"))
    assert standard.status == "fail" and len(standard.mismatches) == 1 and not standard.undecided
    holds = ClaimRun(claim, CheckResult(claim_id=claim.id, verdict=Verdict.NOT_REFUTED, summary="-",
                                        evidence={"n_cases": 3, "distribution": "three cases"},
                                        strength=Strength.SAMPLED), 0.0)
    assert gate_outcome([holds], get_budget("quick")).status == "fail"  # a decided verdict is never undecided
