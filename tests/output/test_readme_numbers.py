"""The documentation's generated blocks agree with what the tool produces: "What it finds" in README.md,
the performance figures in docs/performance.md.

``scripts/readme_numbers.py`` makes the blocks from a ``results.json`` and the shipped benchmark files;
each page carries its own between ``<!-- generated:NAME -->`` markers. The slow test makes a fresh quick
report and fails when a page's block differs from what the script makes of it (or is missing); the
fast tests show the comparison catches a changed number, a changed benchmark, a missing block and a
block on the wrong page.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"


def _script():
    spec = importlib.util.spec_from_file_location("readme_numbers", ROOT / "scripts" / "readme_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


rn = _script()


def _claim(cid: str, verdict: str, summary: str, *, expected: str, witness=None, strength="sampled") -> dict:
    return {"id": cid, "source": "-", "statement": "-", "reading": [], "method": "simulation-sweep",
            "verdict": verdict, "strength": strength, "gated": False, "expected": expected, "summary": summary,
            "evidence": {}, "witness": witness, "seconds": 0.1}


def _doc() -> dict:
    """A small results document of registered claims (what the fast tests feed the script)."""
    claims = [_claim("fig5.ftppc", "falsified", "paper-fig3-pa1, FTPPC: max |e| after T = 0.00315 m >= 0.001 m",
                     expected="falsified", witness={"bound": 0.001, "measured": {}}),
              {**_claim("fig5.ppc", "not-refuted", "classic PPC: below the bounds", expected="not-refuted"),
               "evidence": {"n_cases": 4, "distribution": "the four scenarios"}},
              _claim("thm3.invariance.human-only/P_a1", "falsified", "P_a1, human-only: leaves P_a by 2.8 m",
                     expected="falsified", witness={"case": {"status": "ok"}}),
              _claim("thm3.invariance/P_a1", "inconclusive", "P_a1, consistent: no exit; within the slack",
                     expected="falsified")]
    return {"profile": "quick", "seed": 7, "counts": {"falsified": 2, "not-refuted": 1, "inconclusive": 1},
            "gate": {"passed": False, "status": "undecided", "checked": 1, "mismatches": [],
                     "undecided": [{"id": "thm3.invariance/P_a1"}]}, "claims": claims}


def test_the_blocks_say_what_the_results_say():
    blocks = rn.generate(_doc(), BENCH)
    f = blocks["findings"]
    assert "- 4 claims: 0 proved, 2 falsified, 1 not-refuted, 1 inconclusive, 0 error." in f
    assert "| Fig. 5-6 | `fig5.ftppc` | falsified | numerical: stated bound not met | paper-fig3-pa1, FTPPC: max " \
           "\\|e\\| after T = 0.00315 m >= 0.001 m |" in f
    assert "| `thm3.invariance/P_a1` | inconclusive (expected falsified) | unexpected verdict |" in f
    assert "`fig5.ppc`" not in f  # as expected and not falsified: not a finding
    assert "human-only runs leave their sets (1 claims: `thm3.invariance.human-only/P_a1`)" in f
    b = json.loads((BENCH / "results.json").read_text())
    p = blocks["performance"]
    assert f"{b['batched']['wall_s_median']:.3g} s" in p and f"{b['loops'][0]['speedup_batched']:.1f}x" in p


def test_a_changed_number_a_changed_benchmark_and_a_missing_block_are_caught(tmp_path):
    doc = _doc()
    readme = "intro\n\n" + rn.render(rn.generate(doc, BENCH)) + "\n\nmore\n"
    assert rn.differences(readme, rn.generate(doc, BENCH)) == []
    doc["claims"][0]["summary"] = doc["claims"][0]["summary"].replace("0.00315", "0.00316")
    diffs = rn.differences(readme, rn.generate(doc, BENCH))
    assert len(diffs) == 1 and "'findings'" in diffs[0] and "0.00316" in diffs[0]
    bench = tmp_path / "bench"
    shutil.copytree(BENCH, bench, ignore=shutil.ignore_patterns("*.py", "*.csv", "*.md"))
    b = json.loads((bench / "results.json").read_text())
    b["batched"]["wall_s_median"] *= 2
    (bench / "results.json").write_text(json.dumps(b))
    diffs = rn.differences(readme, rn.generate(_doc(), bench))
    assert len(diffs) == 1 and "'performance'" in diffs[0]
    no_block = readme.replace(rn.marker("performance"), "")
    assert any("no block <!-- generated:performance -->" in d
               for d in rn.differences(no_block, rn.generate(_doc(), BENCH)))


def test_the_check_command_exits_0_1_2(tmp_path, capsys):
    results = tmp_path / "results.json"
    results.write_text(json.dumps(_doc()))
    blocks = rn.generate(_doc(), BENCH)
    readme, perf = tmp_path / "README.md", tmp_path / "performance.md"
    readme.write_text("# x\n\n" + rn.render({"findings": blocks["findings"]}) + "\n")
    perf.write_text("# Performance\n\n" + rn.render({"performance": blocks["performance"]}) + "\n")
    args = ["--results", str(results), "--benchmarks", str(BENCH)]
    assert rn.main([*args, "--check", str(readme)]) == 0
    assert rn.main([*args, "--check", str(readme), str(perf)]) == 0
    readme.write_text(readme.read_text().replace("0.00315", "0.00999"))
    assert rn.main([*args, "--check", str(readme)]) == 1
    assert "differs" in capsys.readouterr().err
    assert rn.main([*args, "--check", str(perf)]) == 0
    assert rn.main([*args, "--check", str(tmp_path / "missing.md")]) == 2
    assert rn.main(["--results", str(tmp_path / "missing.json")]) == 2
    capsys.readouterr()
    assert rn.main([*args, "--block", "performance"]) == 0
    out = capsys.readouterr().out
    assert rn.marker("performance") in out and rn.marker("findings") not in out


def test_each_block_is_checked_on_its_own_page(tmp_path):
    """README.md must carry the findings, docs/performance.md the performance figures, each only its own."""
    assert rn.HOMES == {"findings": "README.md", "performance": "docs/performance.md"}
    blocks = rn.generate(_doc(), BENCH)
    readme, perf, other = tmp_path / "README.md", tmp_path / "performance.md", tmp_path / "notes.md"
    readme.write_text(rn.render({"performance": blocks["performance"]}) + "\n")  # the wrong block
    perf.write_text("no block here\n")
    other.write_text("nothing\n")
    diffs = rn.check_pages([readme, perf, other], blocks)
    assert len(diffs) == 3, diffs
    assert "README.md has no block <!-- generated:findings -->" in diffs[0]
    assert "performance.md has no block <!-- generated:performance -->" in diffs[1]
    assert "notes.md has no generated block" in diffs[2]
    other.write_text(rn.render({"findings": blocks["findings"]}) + "\n")  # another page: the blocks it has
    assert rn.check_pages([other], blocks) == []


@pytest.mark.slow
def test_the_pages_blocks_agree_with_a_fresh_quick_report_and_the_benchmark_files(paper_report):
    blocks = rn.generate(json.loads(paper_report.json_path.read_text()), BENCH)
    regenerate = ("`usv-verify report --profile quick && python scripts/readme_numbers.py --block NAME`, "
                  "then `python scripts/readme_numbers.py --check`")
    for name, home in rn.HOMES.items():
        text = (ROOT / home).read_text(encoding="utf-8")
        assert name in rn.readme_blocks(text), (f"{home} has no generated block {name!r}: paste the output of "
                                                f"{regenerate.replace('NAME', name)} into it")
        assert rn.differences(text, {name: blocks[name]}, page=home) == [], (
            f"{home} disagrees with the tool; regenerate with {regenerate.replace('NAME', name)}")
