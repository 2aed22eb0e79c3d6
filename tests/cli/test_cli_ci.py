"""The gate as CI reads it: JUnit XML, GitHub annotations and step summary, progress lines, exit codes,
and bad input refused fast, before any heavy import."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import junitparser
import pytest

from usv_verify.cli import check as check_cmd
from usv_verify.cli import main
from usv_verify.cli.common import Progress
from usv_verify.claims.registry import Claim, Method
from usv_verify.verdicts import CheckResult, Verdict


def _claim(cid: str, expected: Verdict, got: Verdict, *, error: bool = False) -> Claim:
    def check(budget):
        if error:
            raise RuntimeError("planted failure")
        witness = {"planted": True} if got is Verdict.FALSIFIED else None
        return CheckResult(claim_id=cid, verdict=got, summary=f"planted {got.value}", evidence={}, witness=witness)
    return Claim(id=cid, source="test", statement="planted", method=Method.SIMULATION, check=check,
                 expected=expected, gated=True, tags=(f"family:{cid.split('/')[0]}",))


PLANTED = [
    _claim("fam.a/s1", Verdict.FALSIFIED, Verdict.FALSIFIED),
    _claim("fam.a/s2", Verdict.NOT_REFUTED, Verdict.FALSIFIED),  # the planted mismatch
    _claim("fam.b", Verdict.PROVED, Verdict.PROVED, error=True),  # the check itself fails: an error
]


@pytest.fixture
def planted(monkeypatch):
    monkeypatch.setattr(check_cmd, "gated_claims", lambda configs: list(PLANTED))


def test_junit_xml_has_a_testcase_per_gated_claim_and_a_failure_for_the_mismatch(planted, tmp_path, capsys,
                                                                               monkeypatch):
    monkeypatch.delenv("GITHUB_ACTIONS", raising=False)
    out = tmp_path / "gate.xml"
    rc = main(["check", "--profile", "quick", "--junit", str(out)])
    assert rc == 1
    xml = junitparser.JUnitXml.fromfile(str(out))
    suites = [xml] if isinstance(xml, junitparser.TestSuite) else list(xml)
    cases = {c.name: c for s in suites for c in s}
    assert set(cases) == {c.id for c in PLANTED}
    assert cases["fam.a/s2"].classname == "fam.a"
    assert cases["fam.a/s1"].is_passed
    failure = [r for r in cases["fam.a/s2"].result if isinstance(r, junitparser.Failure)]
    assert failure and "expected not-refuted, got falsified" in failure[0].message
    assert "usv-verify replay" in failure[0].text
    assert any(isinstance(r, junitparser.Error) for r in cases["fam.b"].result)
    assert suites[0].tests == 3 and suites[0].failures == 1 and suites[0].errors == 1


def test_github_actions_gets_one_error_annotation_per_mismatch_and_a_step_summary(planted, tmp_path, capsys,
                                                                                 monkeypatch):
    step = tmp_path / "step.md"
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(step))
    rc = main(["check", "--profile", "quick", "--summary", str(tmp_path / "s.md")])
    out = capsys.readouterr().out
    assert rc == 1
    errors = [line for line in out.splitlines() if line.startswith("::error ")]
    assert len(errors) == 2  # the mismatch and the error verdict (both mismatch the expectation)
    assert any("title=usv-verify gate%3A fam.a/s2::" in line and "expected not-refuted, got falsified" in line
               for line in errors)
    text = step.read_text()
    assert "usv-verify gate FAILED" in text and "`fam.a/s2`" in text
    assert (tmp_path / "s.md").read_text() in text


def test_without_github_actions_no_annotations(planted, capsys, monkeypatch):
    monkeypatch.delenv("GITHUB_ACTIONS", raising=False)
    main(["check", "--profile", "quick"])
    out = capsys.readouterr().out
    assert "::error" not in out
    assert out.index("UNEXPECTED") < out.index("MISMATCH")  # the unexpected verdicts come first


def test_passing_gate_junit_has_no_failures(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(check_cmd, "gated_claims", lambda configs: [PLANTED[0]])
    out = tmp_path / "g.xml"
    assert main(["check", "--profile", "quick", "--junit", str(out)]) == 0
    suite = junitparser.JUnitXml.fromfile(str(out))
    assert suite.failures == 0 and suite.errors == 0 and suite.tests == 1


def test_progress_on_a_non_terminal_is_one_line_per_claim_with_totals(planted, capsys, monkeypatch):
    monkeypatch.delenv("GITHUB_ACTIONS", raising=False)
    main(["check", "--profile", "quick"])
    err = capsys.readouterr().err.splitlines()  # pytest's capture is not a terminal
    lines = [e for e in err if e.startswith("[")]
    assert [e.split()[1] for e in lines] == [c.id for c in PLANTED]
    assert lines[1].split()[2] == "falsified" and lines[1].endswith(" s")
    assert err[-1].startswith("done: 3 claims in") and "1 error" in err[-1]


def test_progress_on_a_terminal_is_a_bar(capsys):
    import io
    buf = io.StringIO()
    p = Progress(buf, tty=True)
    p(1, 2, "x")
    p(2, 2, "y")
    assert buf.getvalue().startswith("\r[") and buf.getvalue().endswith("\n") and "done:" not in buf.getvalue()


def test_report_fail_on_gate_exits_1_when_the_gate_fails(monkeypatch, tmp_path, capsys):
    from usv_verify.claims.session import GateOutcome
    from usv_verify.cli import report as report_mod
    # a gate that fails, without running the report's claims: the outcome object only
    from usv_verify.cli.report import ReportOutcome
    failing = GateOutcome(checked=1, mismatches=({"id": "x", "command": "c", "expected": "a", "verdict": "b",
                                                  "summary": "s"},))

    def build(configs, profile, out_dir, progress=None, workers=None):
        return ReportOutcome(html_path=tmp_path / "r.html", json_path=tmp_path / "r.json", gate=failing,
                             counts={}, wall_time=0.0, results={"profile": profile})
    monkeypatch.setattr(report_mod, "build_report", build)
    assert main(["report", "--profile", "quick", "--out", str(tmp_path)]) == 0
    assert main(["report", "--profile", "quick", "--out", str(tmp_path), "--fail-on-gate"]) == 1


# -- bad input: exit 2, one line, fast ----------------------------------------------------------------------

def _cli(*args, env=None, timeout=30):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "usv_verify.cli", *args], capture_output=True, text=True,
                       timeout=timeout, env={**os.environ, **(env or {})})
    return r, time.perf_counter() - t0


def _bad_inputs(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    broken = tmp_path / "broken.toml"
    broken.write_text("[plant\nm11 = ")
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    return {
        "empty-file": ["check", "--config", str(empty)],
        "malformed-file": ["report", "--config", str(broken)],
        "bad-option": ["check", "--frobnicate"],
        "bad-profile": ["report", "--profile", "huge"],
        "out-is-a-file": ["report", "--out", str(a_file)],
        "out-missing-parent": ["report", "--out", str(tmp_path / "no" / "such")],
        "out-read-only": ["report", "--out", str(ro / "sub")],
        "sim-out-directory": ["simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--out", str(tmp_path)],
        "junit-in-missing-folder": ["check", "--junit", str(tmp_path / "no" / "g.xml")],
        "bad-engine": ["check"],
    }


BAD_CASES = ["empty-file", "malformed-file", "bad-option", "bad-profile", "out-is-a-file", "out-missing-parent",
             "out-read-only", "sim-out-directory", "junit-in-missing-folder", "bad-engine"]


def test_the_bad_input_cases_are_all_listed(tmp_path):
    assert sorted(_bad_inputs(tmp_path)) == sorted(BAD_CASES)


@pytest.mark.parametrize("case", BAD_CASES)
def test_bad_input_exits_2_with_one_line_within_1_5_s(case, tmp_path):
    if case == "out-read-only" and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    argv = _bad_inputs(tmp_path)[case]
    env = {"USV_VERIFY_ENGINE": "bogus"} if case == "bad-engine" else None
    # the machine is shared and noisy: the best of three runs is the figure the bound is about
    best = float("inf")
    for _ in range(3):
        r, seconds = _cli(*argv, env=env)
        assert r.returncode == 2, (case, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("usv-verify: error:"), r.stderr
        assert "Traceback" not in r.stderr and "internal error" not in r.stderr
        best = min(best, seconds)
        if best < 1.5:
            break
    assert best < 1.5, f"{case}: {best:.2f} s"


def test_bare_command_lists_the_commands():
    r, _ = _cli()
    assert r.returncode == 0
    for cmd in ("scenarios", "simulate", "claims", "replay", "certify", "report", "check"):
        assert any(line.split()[:1] == [cmd] for line in r.stdout.splitlines()), cmd


def test_every_help_lists_the_same_profiles():
    for cmd in ("claims", "report", "check"):
        r, _ = _cli(cmd, "--help")
        assert r.returncode == 0
        text = " ".join(r.stdout.split())
        assert "quick | standard (default) | thorough" in text, cmd


def test_simulate_refuses_a_series_over_the_size_limit_before_simulating(tmp_path):
    out = tmp_path / "big.json"
    # (the kept-samples limit of docs/limits.md bounds a default series below 200 MB; a lower limit shows the rule)
    r, seconds = _cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--t-final", "100",
                      "--out", str(out), "--max-out-mb", "5")
    assert r.returncode == 2 and "MB" in r.stderr and "--max-out-mb" in r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_the_series_estimate_bounds_the_written_file(tmp_path):
    """The estimate is an upper bound of the JSON actually written (so the limit is never passed)."""
    from usv_verify.cli.simulate import series_megabytes
    from usv_verify.scenarios.shipped import get_scenario
    out = tmp_path / "s.json"
    r, _ = _cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "shared", "--t-final", "2", "--out", str(out))
    assert r.returncode == 0
    estimate = series_megabytes(get_scenario("paper-fig3-pa1").sim_options(t_final=2.0)) * 1e6
    assert out.stat().st_size <= estimate < 4 * out.stat().st_size


def test_simulate_text_says_what_the_run_did(tmp_path):
    r, _ = _cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "human", "--t-final", "30")
    assert r.returncode == 0
    assert "left P_a1 at t =" in r.stdout and "settling time" not in r.stdout  # no envelope in human mode
    r, _ = _cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "shared", "--t-final", "5")
    assert "hand-overs (switch changes):" in r.stdout and "settling time" in r.stdout


def test_a_mismatch_on_a_scenario_file_prints_a_replay_command_that_names_the_file():
    """The command printed for a user-scenario mismatch must select a claim `claims --only` knows: it
    carries the file (--config) and the profile that found the verdict."""
    import shlex
    from types import SimpleNamespace

    from usv_verify.claims.session import gate_outcome
    from usv_verify.profiles import get_budget
    from usv_verify.claims.registry import ClaimRun
    c = _claim("fam.a/mine", Verdict.NOT_REFUTED, Verdict.FALSIFIED)
    run = ClaimRun(c, c.checked(None), 0.0)
    cfg = SimpleNamespace(source="my dir/mine.toml")
    gate = gate_outcome([run], get_budget("quick"), [cfg])
    cmd = gate.mismatches[0]["command"]
    words = shlex.split(cmd.split("&&")[0])
    assert words[:2] == ["usv-verify", "claims"] and words[words.index("--config") + 1] == "my dir/mine.toml"
    assert words[words.index("--profile") + 1] == "quick" and words[words.index("--only") + 1] == "fam.a/mine"
