"""The report page drawn from a results document alone: ``usv-verify render``, and its agreement with ``report``.

``fixtures/results.json`` is a trimmed quick report of the paper's four scenarios (a subset of the claims,
every figure's series thinned, plus one hand-over figure record so that every kind of figure is drawn);
regenerate it with ``python tests/output/test_render.py reports/results.json`` after
``usv-verify report --profile quick`` (see :func:`trim`).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from usv_verify.cli import main

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "results.json"


def _doc() -> dict:
    return json.loads(FIXTURE.read_text())


def _anchor(cid: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", cid)


@pytest.fixture(scope="module")
def page() -> str:
    """The fixture's page, drawn once (about 17 figures)."""
    from usv_verify.output.render import render_html

    return render_html(_doc())


# -- the fixture's page --------------------------------------------------------------------------

def test_the_fixture_is_small_and_a_current_results_document():
    from usv_verify.claims.session import SCHEMA
    from usv_verify.output.report import SCHEMA as RENDERS, read_results

    assert FIXTURE.stat().st_size < 300_000
    assert SCHEMA == RENDERS  # what the session writes is what the renderer draws
    doc = read_results(FIXTURE)
    kinds = {f["kind"] for b in doc["figures"]["simulations"] for f in b["figures"]}
    assert kinds == {"xy", "margin", "error-ratio", "fig56"} and doc["figures"]["handover"]
    assert {c["verdict"] for c in doc["claims"]} >= {"proved", "falsified", "not-refuted", "inconclusive"}


def test_the_page_shows_every_claim_finding_and_figure_with_no_field_missing(page):
    from usv_verify.output.findings import report_findings

    doc = _doc()
    for c in doc["claims"]:  # every claim, in its group, with its verdict
        assert re.search(rf'<details class="claim[^"]*" id="c-{re.escape(_anchor(c["id"]))}" '
                         rf'data-verdict="{c["verdict"]}"', page), c["id"]
    groups = {c["group"] for c in doc["claims"]}
    assert len(re.findall(r'<div class="group" id="g-', page)) == len(groups)
    findings = report_findings(doc)
    assert findings and len(re.findall(r"<tr[^>]*>", page.split('id="findings-table"')[1].split("</table>")[0])) \
        == len(findings) + 1
    for c in findings:
        if c["witness_file"]:
            assert f'href="{c["witness_file"]}"' in page and f"<code>{c['replay']}</code>" in page
    records = [f for b in doc["figures"]["simulations"] for f in b["figures"]] + doc["figures"]["handover"]
    for f in records:  # every figure record drawn as inline SVG, with a caption
        assert re.search(rf'<figure id="fig-{re.escape(f["id"])}"[^>]*><svg.*?</svg>\s*<figcaption>[^<]+</figcaption>',
                         page, flags=re.S), f["id"]
    assert page.count("<svg") >= len(records) + 2  # and the campaigns' closest approaches and the margins
    for row in doc["scenarios"]:
        assert f"<tr><td>{row['name']}</td><td>{row['figure']}</td><td>{row['set']}</td>" in page
    assert "Fig. 5 and 6" in page and 'id="paper-Fig3"' in page and 'id="paper-Fig4"' in page
    assert not re.search(r">\s*None\s*<|\bNone\b(?= s\b)|\bnan mm\b|\{\{|\}\}", page)  # nothing unfilled


# -- the command ------------------------------------------------------------------------------------

@pytest.mark.slow
def test_render_into_a_new_folder_writes_the_page_and_what_it_links(tmp_path, capsys, page):
    out = tmp_path / "page"
    assert main(["render", str(FIXTURE), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (out / "safety-report.html").read_text() == page
    assert (out / "results.json").read_bytes() == FIXTURE.read_bytes()  # a copy, not a rewrite
    linked = sorted(c["witness_file"] for c in _doc()["claims"] if c["witness_file"])
    assert linked and sorted(f"witnesses/{p.name}" for p in (out / "witnesses").iterdir()) == linked


def test_report_and_render_give_the_same_page(tmp_path, page):
    """What report writes after its session (witnesses, results.json, the page rendered from the text written),
    and render of that results.json: the same bytes (and the fixture's own page: the text round-trips)."""
    from usv_verify.output.report import results_text, write_report

    assert results_text(_doc()) == FIXTURE.read_text()
    files = write_report(_doc(), tmp_path / "r")
    written = files.html_path.read_bytes()
    assert written == page.encode()
    files.html_path.unlink()
    assert main(["render", str(files.json_path)]) == 0
    assert files.html_path.read_bytes() == written


@pytest.mark.slow
def test_render_of_a_fresh_report_is_byte_identical(tmp_path):
    """A real quick report on one scenario file (claims run, figures simulated), then render: same bytes."""
    from usv_verify.scenarios.shipped import scenario_text

    cfg = tmp_path / "one.toml"
    cfg.write_text(scenario_text("paper-fig4-pa3"))
    out = tmp_path / "report"
    assert main(["report", "--config", str(cfg), "--profile", "quick", "--out", str(out)]) == 0
    written = (out / "safety-report.html").read_bytes()
    assert main(["render", str(out / "results.json"), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "safety-report.html").read_bytes() == written
    assert main(["render", str(out / "results.json")]) == 0
    assert (out / "safety-report.html").read_bytes() == written


def _bad_inputs(tmp_path: Path) -> dict[str, list[str]]:
    not_json = tmp_path / "not.json"
    not_json.write_text("{ this is not json")
    a_list = tmp_path / "list.json"
    a_list.write_text("[1, 2]")
    old = tmp_path / "old.json"
    old.write_text(json.dumps({**_doc(), "schema": "usv-verify.results/1"}))
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({k: v for k, v in _doc().items() if k != "figures"}))
    escape = tmp_path / "escape.json"
    doc = _doc()
    doc["claims"][0]["witness_file"] = "../../outside.json"
    escape.write_text(json.dumps(doc))
    pie = tmp_path / "pie.json"
    doc = _doc()
    doc["figures"]["simulations"][0]["figures"][0]["kind"] = "pie"
    pie.write_text(json.dumps(doc))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    return {"missing": ["render", str(tmp_path / "nope.json")],
            "not-json": ["render", str(not_json)],
            "not-a-document": ["render", str(a_list)],
            "other-schema": ["render", str(old)],
            "missing-key": ["render", str(partial)],
            "witness-out-of-folder": ["render", str(escape), "--out", str(tmp_path / "x")],
            "unknown-figure-kind": ["render", str(pie), "--out", str(tmp_path / "x")],
            "a-folder": ["render", str(tmp_path)],
            "out-read-only": ["render", str(FIXTURE), "--out", str(ro / "sub")],
            "out-is-a-file": ["render", str(FIXTURE), "--out", str(not_json)]}


@pytest.mark.parametrize("case", ["missing", "not-json", "not-a-document", "other-schema", "missing-key",
                                  "witness-out-of-folder", "unknown-figure-kind", "a-folder", "out-read-only",
                                  "out-is-a-file"])
def test_bad_input_exits_2_with_one_line(case, tmp_path, capsys):
    import os

    if case == "out-read-only" and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    rc = main(_bad_inputs(tmp_path)[case])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-verify: error:") and "Traceback" not in err, err
    assert not (tmp_path / "x" / "safety-report.html").exists()
    if case == "other-schema":
        assert "usv-verify.results/1" in err and "usv-verify.results/2" in err


# -- the fixture, made from a quick report --------------------------------------------------------------

def _thin(x, n: int = 40):
    """Every series of a figure record cut to about ``n`` samples (first and last kept), recursively."""
    import numpy as np

    if isinstance(x, dict):
        lengths = {len(v) for v in x.values() if isinstance(v, list) and len(v) > n
                   and not isinstance(v[0], (list, dict))}
        if len(lengths) == 1:  # the columns of one series (t and its values; x and y)
            size = lengths.pop()
            keep = np.unique(np.linspace(0, size - 1, n).round().astype(int))
            return {k: ([v[i] for i in keep] if isinstance(v, list) and len(v) == size else _thin(v, n))
                    for k, v in x.items()}
        return {k: _thin(v, n) for k, v in x.items()}
    if isinstance(x, list):
        return [_thin(v, n) for v in x]
    return x


#: evidence fields of the invariance campaigns the fixture leaves out (the page shows them as raw JSON only)
_LARGE = ("counterexample_ladders", "search", "families", "design")


def _cut(x, n: int = 8):
    """Every list in ``x`` cut to its first ``n`` entries, recursively (evidence and witnesses, for size)."""
    if isinstance(x, dict):
        return {k: _cut(v, n) for k, v in x.items()}
    if isinstance(x, list):
        return [_cut(v, n) for v in x[:n]]
    return x


def trim(doc: dict, handover: dict | None = None) -> dict:
    """A small results document from a quick report of the paper's scenarios: the claims the paper-figure
    tables link, the margins, a few of every group (skipped, baseline and falsified ones among them),
    the lists in evidence and witnesses cut, every figure thinned, and ``handover`` (a hand-over figure record) added."""
    keep_ids = {f"thm3.invariance{v}/P_a{i}" for v in ("", ".human-only") for i in range(1, 5)}
    keep_ids |= {"fig5.no-ppc", "fig5.ppc", "fig5.ftppc", "margins.settled", "margins.sampled"}
    per_group: dict[str, int] = {}
    claims = []
    for c in doc["claims"]:
        per_group[c["group"]] = per_group.get(c["group"], 0) + 1
        if c["id"] in keep_ids or per_group[c["group"]] <= 3:
            ev = {k: v for k, v in c["evidence"].items() if k not in _LARGE}
            claims.append({**c, "evidence": _cut(ev), "witness": _cut(c["witness"])})
    ids = {c["id"] for c in claims}
    counts: dict[str, int] = {}
    for c in claims:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    gate = dict(doc["gate"], checked=sum(c["gated"] for c in claims),
                mismatches=[m for m in doc["gate"]["mismatches"] if m["id"] in ids],
                undecided=[m for m in doc["gate"]["undecided"] if m["id"] in ids])
    gate["passed"] = not gate["mismatches"] and not gate["undecided"]
    gate["status"] = "fail" if gate["mismatches"] else ("undecided" if gate["undecided"] else "pass")
    figures = {"simulations": _thin(doc["figures"]["simulations"]),
               "handover": _thin(doc["figures"]["handover"] + ([handover] if handover else []))}
    return {**doc, "claims": claims, "counts": counts, "gate": gate, "figures": figures}


if __name__ == "__main__":  # python tests/output/test_render.py reports/results.json
    from usv_verify.claims.figure_data import handover_figure_data
    from usv_verify._json import jsonable
    from usv_verify.output.report import results_text
    from usv_verify.scenarios.shipped import get_scenario

    source = json.loads(Path(sys.argv[1]).read_text())
    record = jsonable(handover_figure_data(get_scenario("paper-fig3-pa1"), source["profile"], max_paths=3))
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    FIXTURE.write_text(results_text(trim(source, record)))
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size:,} bytes)")
