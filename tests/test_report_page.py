"""The safety report tested as a page: rendered in headless Chromium, escaped, schema-valid."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from usv_verify.scenarios.config import load_scenario
from usv_verify.output.report import build_report
from usv_verify.scenarios.shipped import scenario_text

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


def test_every_claim_has_a_strength_and_no_proof_is_less_than_rigorous(report):
    doc = json.loads(report.json_path.read_text())
    assert doc["claims"]
    for c in doc["claims"]:
        assert c["strength"] in ("rigorous", "numerical", "sampled"), c["id"]
        if c["verdict"] == "proved":
            assert c["strength"] == "rigorous", c["id"]
        if c["verdict"] == "not-refuted" and c["strength"] == "sampled":
            ev = c["evidence"]
            assert ev["violation_probability_upper_95"] == pytest.approx(1 - 0.05 ** (1 / ev["n_cases"]))


def test_page_shows_strength_badges_and_the_legend(report):
    html = report.html_path.read_text()
    doc = json.loads(report.json_path.read_text())
    assert 'id="legend"' in html and "Clopper-Pearson" in html and "from that distribution" in html
    for strength in ("rigorous", "numerical", "sampled"):
        assert f'<span class="s s-{strength}">{strength}</span>' in html
    badges = re.findall(r'<span class="s s-(rigorous|numerical|sampled)">', html)
    assert len(badges) >= 2 * len(doc["claims"])  # claims table + evidence heading (+ the legend's three)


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


# -- figures stay truthful when decimated -------------------------------------------------------


def test_decimation_keeps_every_extremum_and_nan_gap():
    import numpy as np

    from usv_verify.output.figures import BUCKETS, decimate

    rng = np.random.default_rng(5)
    n = 6001  # 15 s of 2.5 ms samples: not a multiple of the bucket width
    y = np.cumsum(rng.standard_normal(n))
    y[1234] += 500.0  # one-sample spike
    y[4321] -= 500.0  # one-sample dip
    y[5000:5100] = np.nan  # a gap
    z = np.sin(np.arange(n) / 7.0)
    idx = decimate(y, z)
    assert idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    assert len(idx) <= 2 + BUCKETS * 6 and len(idx) < n / 2
    assert {1234, 4321, 4999, 5000, 5099, 5100} <= set(idx.tolist())
    w = -(-n // BUCKETS)
    for lo in range(0, n, w):  # every bucket: the kept samples span the same range as all of them
        for v in (y, z):
            full, kept = v[lo:lo + w], v[idx[(idx >= lo) & (idx < lo + w)]]
            if np.any(np.isfinite(full)):
                assert np.nanmax(kept) == np.nanmax(full) and np.nanmin(kept) == np.nanmin(full)
    short = np.arange(100.0)
    assert np.array_equal(decimate(short), np.arange(100))


def test_switch_signal_keeps_every_switch():
    import numpy as np

    from usv_verify.output.figures import step_points

    k = np.ones(6001)
    for a, b in ((100, 101), (2000, 2050), (5999, 6001)):  # a one-sample pulse, a longer one, one at the end
        k[a:b] = 0.0
    k[3000:3010] = np.nan
    i = step_points(k)
    rebuilt = k[i][np.searchsorted(i, np.arange(k.size), side="right") - 1]  # step(where="post") of the kept points
    assert np.array_equal(rebuilt, k, equal_nan=True) and len(i) < 20


def test_margin_figure_marks_the_closest_approach():
    import numpy as np

    from usv_verify.output import figures

    t = np.linspace(0.0, 15.0, 6001)
    m = 0.1 - 0.1 * np.exp(-((t - 4.2) / 0.3) ** 2)
    m[1680] = -4.1e-5  # a dip of one sample (t = 4.2 s)
    svg = figures.margin_over_time({"shared": (t, m, figures.SHARED)}, "margin")
    assert svg.startswith("<svg") and "closest -4.1e-05 at t = 4.2 s" in svg
    assert "<image" not in svg  # vector only, no raster


def test_findings_are_labelled_by_kind():
    from usv_verify.claims.registry import Claim, ClaimRun, Method
    from usv_verify.output.report import finding_category
    from usv_verify.verdicts import CheckResult, Strength, Verdict

    def run(tags, summary, witness, evidence=None, method=Method.SIMULATION):
        c = Claim(id="x/y", source="-", statement="-", method=method, check=None, expected=Verdict.FALSIFIED,
                  tags=tags)
        return ClaimRun(c, CheckResult(claim_id="x/y", verdict=Verdict.FALSIFIED, summary=summary, witness=witness,
                                       evidence=evidence or {}, strength=Strength.SAMPLED), 0.0)

    inv = ("invariance", "P_a1", "consistent")
    assert finding_category(run(inv, "precondition_failed at t = 1 s", {"case": {"status": "precondition_failed"}})) \
        == "precondition failed"
    assert finding_category(run(inv, "barrier_breached at t = 2 s", {"case": {"status": "barrier_breached"}})) \
        == "barrier breached"
    assert finding_category(run(inv, "leaves P_a", {"case": {"status": "ok"}, "certified": True},
                                {"period_ladder": {"finding": "persists"}})) == "left the set (design finding, certified)"
    assert finding_category(run(inv, "leaves P_a", {"case": {"status": "ok"}},
                                {"period_ladder": {"finding": "vanishes"}})) == "left the set (sampling effect)"
    assert finding_category(run((), "typo", {"input": 1}, method=Method.SYMBOLIC)) == "printed equation"
