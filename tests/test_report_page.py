"""The safety report tested as a page: rendered in headless Chromium, escaped, schema-valid."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from usv_verify.config import load_scenario
from usv_verify.report import build_report
from usv_verify.scenarios import scenario_text

SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "results.schema.json"
EVIL = "<script>alert(1)</script>"


def _evil_config(tmp_path: Path) -> Path:
    text = scenario_text("paper-fig4-pa3")
    text = re.sub(r'^name = ".*"$', f'name = "{EVIL}"', text, count=1, flags=re.M)
    text = re.sub(r'^description = ".*"$', 'description = "<img src=x onerror=alert(2)> & more"', text,
                  count=1, flags=re.M)
    path = tmp_path / "evil.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    cfg = load_scenario(_evil_config(tmp))
    out = build_report([cfg], "quick", tmp / "out")
    return out


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_results_json_validates_against_the_documented_schema(report):
    jsonschema = pytest.importorskip("jsonschema")
    doc = json.loads(report.json_path.read_text())
    jsonschema.validate(doc, json.loads(SCHEMA.read_text()))
    ids = [c["id"] for c in doc["claims"]]
    assert f"thm3.invariance/{EVIL}" in ids and f"thm3.invariance.human-only/{EVIL}" in ids
    assert doc["gate"]["checked"] >= 2


def test_scenario_strings_are_escaped(report):
    html = report.html_path.read_text()
    assert EVIL not in html and "<img src=x" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert len(re.findall(r"<script", html, flags=re.I)) == 0  # the page has no script at all


def test_page_is_self_contained(report):
    html = report.html_path.read_text()
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', html), "no network resources"
    assert "<style>" in html and html.count("<svg") >= 4


def test_page_renders_in_headless_chromium(report, tmp_path):
    chromium = _chromium()
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing in CI: .ci/run installs Debian's chromium package")
        pytest.skip("Chromium is not installed here (Debian package 'chromium'; .ci/run installs it)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0"]
    url = report.html_path.resolve().as_uri()
    shot = report.html_path.parent / "safety-report.png"
    r = subprocess.run([chromium, *flags, "--window-size=1300,2200", f"--screenshot={shot}", url],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert shot.exists() and shot.stat().st_size > 20_000
    console_errors = [line for line in r.stderr.splitlines()
                      if "CONSOLE" in line and ("ERROR" in line or "Uncaught" in line)]
    assert not console_errors, console_errors
    dom = subprocess.run([chromium, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120).stdout
    assert 'id="claims-table"' in dom
    rows = re.findall(r"<tr[ >]", dom[dom.index('id="claims-table"'):dom.index("</table>", dom.index('id="claims-table"'))])
    assert len(rows) >= 8  # header + the user scenario's claims
    assert dom.count("<svg") >= 4  # x-y paths, margin, k_sf, error vs envelope
    assert "<script>alert" not in dom and "&lt;script&gt;alert(1)&lt;/script&gt;" in dom


@pytest.mark.slow
def test_two_runs_with_the_same_seed_give_the_same_verdicts_and_figures(report, tmp_path):
    cfg = load_scenario(_evil_config(tmp_path))
    again = build_report([cfg], "quick", tmp_path / "again")
    a, b = json.loads(report.json_path.read_text()), json.loads(again.json_path.read_text())
    assert [(c["id"], c["verdict"], c["summary"]) for c in a["claims"]] == \
           [(c["id"], c["verdict"], c["summary"]) for c in b["claims"]]

    def svgs(path):
        return re.findall(r"<svg.*?</svg>", path.read_text(), flags=re.S)

    assert svgs(report.html_path) == svgs(again.html_path)
