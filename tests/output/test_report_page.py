"""The safety report tested as a page: rendered in headless Chromium, escaped, schema-valid."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from usv_verify.scenarios.config import load_scenario
from usv_verify.cli.report import build_report
from usv_verify.scenarios.shipped import scenario_text
from _marks import slow

SCHEMA = Path(__file__).resolve().parents[2] / "docs" / "results.schema.json"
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


@slow  # builds its own quick report (about 30 s)
def test_results_json_validates_against_the_documented_schema(report):
    jsonschema = pytest.importorskip("jsonschema")
    doc = json.loads(report.json_path.read_text())
    jsonschema.validate(doc, json.loads(SCHEMA.read_text()))
    ids = [c["id"] for c in doc["claims"]]
    assert f"thm3.invariance/{EVIL}" in ids and f"thm3.invariance.human-only/{EVIL}" in ids
    assert doc["gate"]["checked"] >= 2


@slow  # builds its own quick report (about 30 s)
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


@slow  # builds its own quick report (about 30 s)
def test_page_shows_strength_badges_and_the_legend(report):
    html = report.html_path.read_text()
    doc = json.loads(report.json_path.read_text())
    assert 'id="legend"' in html and "Clopper-Pearson" in html and "from that distribution" in html
    for strength in ("rigorous", "numerical", "sampled"):
        assert f'<span class="s s-{strength}">{strength}</span>' in html
    badges = re.findall(r'<span class="s s-(rigorous|numerical|sampled)">', html)
    assert len(badges) >= len(doc["claims"]) + 3  # every claim's row (+ the legend's three)


@slow  # builds its own quick report (about 30 s)
def test_scenario_strings_are_escaped(report):
    html = report.html_path.read_text()
    assert EVIL not in html and "<img src=x" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    scripts = re.findall(r"<script\b[^>]*>(.*?)</script>", html, flags=re.I | re.S)
    assert len(scripts) == 1 and "the claim filter" in scripts[0]  # only the page's own inline script
    assert "alert" not in scripts[0]


@slow  # builds its own quick report (about 30 s)
def test_page_is_self_contained(report):
    html = report.html_path.read_text()
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', html), "no network resources"
    assert "<style>" in html and html.count("<svg") >= 4


@slow  # builds its own quick report (about 30 s)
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
    doc = json.loads(report.json_path.read_text())
    assert len(re.findall(r'<details class="claim[ "]', dom)) == len(doc["claims"]) >= 7
    assert dom.count("<svg") >= 3  # x-y paths, margin and k_sf, error over the envelope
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

    from usv_verify.claims.figure_data import BUCKETS, decimate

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

    from usv_verify.claims.figure_data import step_points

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
    from usv_verify.claims.session import claim_record
    from usv_verify.output.findings import finding_category
    from usv_verify.verdicts import CheckResult, Strength, Verdict

    def run(tags, summary, witness, evidence=None, method=Method.SIMULATION, source="-", strength=Strength.SAMPLED,
            verdict=Verdict.FALSIFIED):
        c = Claim(id="x/y", source=source, statement="-", method=method, check=None, expected=Verdict.FALSIFIED,
                  tags=tags)
        return claim_record(ClaimRun(c, CheckResult(claim_id="x/y", verdict=verdict, summary=summary, witness=witness,
                                                    evidence=evidence or {}, strength=strength), 0.0))

    inv = ("study:invariance", "set:P_a1", "reading:consistent")
    assert finding_category(run(inv, "precondition_failed at t = 1 s", {"case": {"status": "precondition_failed"}})) \
        == "precondition failed"
    assert finding_category(run(inv, "barrier_breached at t = 2 s", {"case": {"status": "barrier_breached"}})) \
        == "barrier breached"
    assert finding_category(run(inv, "leaves P_a", {"case": {"status": "ok"}, "certified": True},
                                {"period_ladder": {"finding": "persists"}})) == "left the set (design finding, certified)"
    assert finding_category(run(inv, "leaves P_a", {"case": {"status": "ok"}},
                                {"period_ladder": {"finding": "vanishes"}})) == "left the set (sampling effect)"
    assert finding_category(run((), "typo", {"input": 1}, method=Method.SYMBOLIC)) == "printed typo"
    assert finding_category(run((), "max |e| = 0.003 m >= 0.001 m", {"bound": 0.001, "measured": {}})) \
        == "numerical: stated bound not met"
    assert finding_category(run((), "unstable", {"x": 1}, method=Method.LINEARIZATION,
                                strength=Strength.NUMERICAL)) == "numerical evidence"
    assert finding_category(run(("study:invariance", "study:robustness", "set:P_a1"), "barrier_breached at t = 3 s",
                                {"case": {"status": "barrier_breached"}}, source="Theorem 3.1, beyond the paper")) \
        == "not in the paper: barrier breached"
    assert finding_category(run((), "no exit", None, verdict=Verdict.INCONCLUSIVE)) == "unexpected verdict"


# -- the paper's report as a reader sees it: layout, collapsed evidence, the filter --------------------

#: the page budget of issue 14: at most 12 screens of 1400 x 900 with the evidence collapsed
WIDTH, SCREEN, SCREENS = 1400, 900, 12


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: the
    browser reads commands on fd 3 and writes replies on fd 4, NUL-terminated JSON). Standard library
    only: no websocket client, no Playwright."""

    def __init__(self, chromium: str, profile: Path, width: int = WIDTH, height: int = SCREEN):
        r_in, self._w = os.pipe()  # we write, the browser reads (its fd 3)
        self._r, w_out = os.pipe()  # the browser writes (its fd 4), we read

        def fds():  # in the child: the pipe ends onto fds 3 and 4 (via high copies, so dup2 never meets itself)
            a, b = os.dup(r_in), os.dup(w_out)
            os.dup2(a, 3)
            os.dup2(b, 4)

        flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--remote-debugging-pipe",
                 f"--user-data-dir={profile}", f"--window-size={width},{height}", "about:blank"]
        self.proc = subprocess.Popen([chromium, *flags], preexec_fn=fds, close_fds=False, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(r_in)
        os.close(w_out)
        self.size, self._buf, self._n, self.session = (width, height), b"", 0, None

    def send(self, method: str, params: dict | None = None, timeout: float = 90.0) -> dict:
        import time

        self._n += 1
        msg = {"id": self._n, "method": method, "params": params or {}}
        if self.session:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while True:
            while b"\0" not in self._buf:
                assert time.monotonic() < end, f"no reply to {method} within {timeout} s"
                chunk = os.read(self._r, 1 << 20)
                assert chunk, "Chromium closed the DevTools pipe"
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._n:
                assert "error" not in reply, f"{method}: {reply['error']}"
                return reply.get("result", {})

    def open(self, url: str) -> None:
        import time

        self.session = None
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        w, h = self.size
        self.send("Emulation.setDeviceMetricsOverride", {"width": w, "height": h, "deviceScaleFactor": 1,
                                                         "mobile": False})
        self.send("Page.navigate", {"url": url})
        for _ in range(600):
            if self.eval("document.readyState") == "complete":
                return
            time.sleep(0.1)
        raise AssertionError(f"{url} did not finish loading")

    def eval(self, expr: str):
        r = self.send("Runtime.evaluate", {"expression": expr, "returnByValue": True})
        assert "exceptionDetails" not in r, r["exceptionDetails"]
        return r["result"].get("value")

    def screenshot(self, path: Path, full: bool = False) -> None:
        import base64

        params: dict = {"format": "png"}
        if full:
            params.update(captureBeyondViewport=True, clip={"x": 0, "y": 0, "width": self.size[0], "scale": 1,
                                                            "height": self.eval("document.documentElement.scrollHeight")})
        path.write_bytes(base64.b64decode(self.send("Page.captureScreenshot", params, timeout=180)["data"]))

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=15)
        except (AssertionError, OSError):
            self.proc.kill()
        self.proc.wait(timeout=60)
        os.close(self._w)
        os.close(self._r)


# paper_report: the quick report on the paper's four scenarios, once per session (tests/conftest.py)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    chromium = _chromium()
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing in CI: .ci/run installs Debian's chromium package")
        pytest.skip("Chromium is not installed here (Debian package 'chromium'; .ci/run installs it)")
    b = Browser(chromium, tmp_path_factory.mktemp("chromium-profile"))
    yield b
    b.close()


_VISIBLE = "Array.from(document.querySelectorAll('details.claim')).filter(d => d.offsetParent !== null)"


@pytest.mark.slow
def test_page_fits_twelve_screens_with_findings_first_and_evidence_collapsed(paper_report, browser):
    browser.open(paper_report.html_path.resolve().as_uri())
    height = browser.eval("document.documentElement.scrollHeight")
    browser.screenshot(paper_report.html_path.parent / "page-top.png")
    browser.screenshot(paper_report.html_path.parent / "page-full.png", full=True)
    assert height <= SCREENS * SCREEN, f"page is {height} px tall: {height / SCREEN:.1f} screens of {SCREEN} px"
    order = browser.eval("Array.from(document.querySelectorAll('main > section')).map(s => s.id)")
    assert order[:3] == ["summary", "findings", "claims"], order
    doc = json.loads(paper_report.json_path.read_text())
    assert browser.eval("document.querySelectorAll('details.claim').length") == len(doc["claims"])
    assert browser.eval("document.querySelectorAll('details.claim[open]').length") == 0
    assert not browser.eval("Array.from(document.querySelectorAll('details.claim .body'))"
                            ".some(b => b.checkVisibility())")  # no evidence body is shown
    assert browser.eval("Array.from(document.querySelectorAll('details.claim')).every(d => "
                        "d.getBoundingClientRect().height - d.querySelector('summary').getBoundingClientRect().height"
                        " < 3)")  # each claim is as tall as its one row
    findings = browser.eval("document.querySelectorAll('#findings-table tr').length") - 1
    assert findings == len([c for c in doc["claims"] if c["verdict"] == "falsified" and ".human-only/" not in c["id"]
                            or c["verdict"] != c["expected"] and "skipped_by_profile" not in c["evidence"]])
    # the budget is a real constraint: the same page with every claim opened is far taller
    opened = browser.eval("document.querySelectorAll('details').forEach(d => d.open = true); "
                          "document.documentElement.scrollHeight")
    assert opened > 3 * SCREENS * SCREEN


@pytest.mark.slow
def test_filter_by_verdict_and_search_from_the_url(paper_report, browser):
    doc = json.loads(paper_report.json_path.read_text())
    falsified = [c["id"] for c in doc["claims"] if c["verdict"] == "falsified"]
    url = paper_report.html_path.resolve().as_uri()
    browser.open(url)
    assert browser.eval(f"{_VISIBLE}.length") == len(doc["claims"])  # no filter: every claim
    assert browser.eval("document.getElementById('filter').hidden") is False
    browser.open(url + "?verdict=falsified")
    shown = browser.eval(f"{_VISIBLE}.map(d => d.id)")
    assert sorted(shown) == sorted(f"c-{re.sub(r'[^A-Za-z0-9_-]+', '-', i)}" for i in falsified)
    groups = browser.eval("Array.from(document.querySelectorAll('#claims .group')).filter(g => !g.hidden)"
                          ".map(g => g.querySelectorAll('details.claim[data-verdict=falsified]').length)")
    assert groups and all(n > 0 for n in groups)  # a group without a shown claim is hidden
    browser.open(url + "?verdict=falsified,inconclusive&q=p_a3")
    want = [c["id"] for c in doc["claims"] if c["verdict"] in ("falsified", "inconclusive")
            and "p_a3" in " ".join([c["id"], c["source"], c["statement"], c["summary"]]).lower()]
    assert want and browser.eval(f"{_VISIBLE}.length") == len(want)
    # typing in the search box filters (with the verdict boxes as they are) and goes into the address
    word = next(c["id"] for c in doc["claims"] if c["verdict"] == "proved")
    text = {c["id"]: " ".join([c["id"], c["source"], c["statement"], c["summary"]]).lower() for c in doc["claims"]}
    n = browser.eval(f"const q = document.getElementById('q'); q.value = {json.dumps(word)}; "
                     f"q.dispatchEvent(new Event('input')); {_VISIBLE}.length")
    assert n == sum(word.lower() in text[c["id"]] for c in doc["claims"] if c["verdict"] in ("falsified", "inconclusive"))
    n = browser.eval("document.querySelectorAll('#filter input[name=verdict]').forEach(b => { b.checked = true; "
                     f"b.dispatchEvent(new Event('change')); }}); {_VISIBLE}.length")
    assert n == sum(word.lower() in t for t in text.values()) >= 1
    assert "q=" in browser.eval("location.search") and "verdict=" not in browser.eval("location.search")


@pytest.mark.slow
def test_the_filter_test_fails_without_the_script_and_a_link_opens_its_claim(paper_report, browser, tmp_path):
    html = paper_report.html_path.read_text()
    bare = tmp_path / "no-script.html"
    bare.write_text(re.sub(r"<script>.*?</script>", "", html, flags=re.S))
    doc = json.loads(paper_report.json_path.read_text())
    browser.open(bare.resolve().as_uri() + "?verdict=falsified")
    # without the script every claim stays shown (the filter test above would fail) and the controls are hidden
    assert browser.eval(f"{_VISIBLE}.length") == len(doc["claims"])
    assert browser.eval("document.getElementById('filter').hidden") is True
    target = next(c["id"] for c in doc["claims"] if c["verdict"] == "falsified")
    anchor = "c-" + re.sub(r"[^A-Za-z0-9_-]+", "-", target)
    browser.open(paper_report.html_path.resolve().as_uri() + "#" + anchor)
    assert browser.eval(f"document.getElementById('{anchor}').open") is True
    assert browser.eval("document.querySelectorAll('details.claim[open]').length") == 1


# -- what the page says: groups, witnesses, captions, numbers -------------------------------------------


def test_every_registered_claim_has_a_group_of_the_paper_and_new_families_are_ready(tmp_path):
    """Grouping reads the ``group:`` tag only (never the id): every registered claim has one of the paper's
    groups, a scenario file's claims inherit their family's, and a claim without one is shown, under other."""
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.registry import Claim, Method
    from usv_verify.claims.user_claims import user_claims
    from usv_verify.claims.session import CLAIM_GROUPS, claim_group
    from usv_verify.scenarios.config import load_scenario
    from usv_verify.scenarios.shipped import scenario_text
    from usv_verify.verdicts import Verdict

    def c(cid, tags=()):
        return Claim(id=cid, source="-", statement="-", method=Method.SIMULATION, check=None,
                     expected=Verdict.PROVED, tags=tags)

    assert all(claim_group(cl) in CLAIM_GROUPS for cl in REGISTRY.values()), \
        [cl.id for cl in REGISTRY.values() if claim_group(cl) not in CLAIM_GROUPS]
    for cid in ("thm3.autonomy-after-handover/P_a1", "thm3.handover-effort/P_a2", "thm3.dwell/P_a3"):
        assert claim_group(REGISTRY[cid]) == "theorem3"
    text = scenario_text("paper-fig3-pa1").replace('name = "paper-fig3-pa1"', 'name = "mine"')
    text += '\n[[requirement]]\nid = "r1"\nmode = "auto"\nstl = "always (margin >= 0)"\n'
    mine = {x.id: x for x in user_claims([load_scenario(text, source="mine.toml")])}
    assert claim_group(mine["fig5.ftppc/mine"]) == "fig5-6"  # a scenario file's claim of a paper family
    assert claim_group(mine["req.r1/mine"]) == "requirements"
    assert claim_group(mine["thm3.dwell/mine"]) == "theorem3"
    assert all(claim_group(x) in CLAIM_GROUPS for x in mine.values()), \
        [x.id for x in mine.values() if claim_group(x) not in CLAIM_GROUPS]
    # the id says nothing: a claim without a group tag is shown under other, whatever its id
    assert claim_group(c("fig5.ftppc/x")) == "other"
    assert claim_group(c("zzz.new/x", tags=("group:plant",))) == "plant"


def test_headline_is_the_first_clause_outside_brackets():
    from usv_verify.output.findings import headline

    assert headline("P_a3: leaves P_a by 0.797 mm at t = 3.2 s (found by policy after 2 trajectories; halved)") \
        == "P_a3: leaves P_a by 0.797 mm at t = 3.2 s"
    assert headline("breach: |z[x]| = 0.3 [t - T = -0.02 s; ratio 0.19]; 24 of 64 fail") \
        == "breach: |z[x]| = 0.3 [t - T = -0.02 s; ratio 0.19]"
    assert headline("no clause mark here") == "no clause mark here"
    assert headline("no level refuted it; first undecided: mismatch 10%: no exit; more") \
        == "no level refuted it; first undecided: mismatch 10%: no exit"  # a clause with its number


def test_numbers_carry_units_and_fields_readable_labels():
    from usv_verify.output.formatting import evidence_rows, fmt_length, fmt_value

    assert fmt_length(0.00315) == "3.15 mm" and fmt_length(-2.51) == "-2.51 m" and fmt_length(-0.0008) == "-0.8 mm"
    rows = dict(evidence_rows({"smallest_margin": -0.0007973, "n_cases": 10000, "seconds": 1.5,
                               "critical_period_ms": 17.67, "some_new_field": "x", "margins_sample": [1.0]}))
    assert rows == {"closest approach to the boundary": "-0.797 mm", "distinct cases": "10,000",
                    "wall time": "1.5 s", "critical controller period": "17.67 ms", "some new field": "x"}
    assert fmt_value("rungs", list(range(20))) == "20 values from 0 to 19"


@pytest.mark.slow
def test_witnesses_beside_results_json_are_linked_and_replayable(paper_report):
    from usv_verify.claims.witness import validate_witness
    from usv_verify.claims.session import witness_file_name

    doc = json.loads(paper_report.json_path.read_text())
    html = paper_report.html_path.read_text()
    folder = paper_report.json_path.parent / "witnesses"
    falsified = [c for c in doc["claims"] if c["verdict"] == "falsified" and c["witness"] is not None]
    assert falsified and sorted(p.name for p in folder.glob("*.json")) == \
        sorted(witness_file_name(c["id"]) for c in falsified)
    for c in falsified:
        w = json.loads((folder / witness_file_name(c["id"])).read_text())
        assert w == {"claim_id": c["id"], "witness": c["witness"]}
        validate_witness(w)  # what `usv-verify replay` reads first
        assert f'href="witnesses/{witness_file_name(c["id"])}"' in html
    assert paper_report.witnesses == {c["id"]: folder / witness_file_name(c["id"]) for c in falsified}


def test_a_stale_witness_file_is_removed(tmp_path):
    from usv_verify.claims.registry import Claim, ClaimRun, Method
    from usv_verify.claims.session import claim_record
    from usv_verify.output.report import write_witnesses
    from usv_verify.verdicts import CheckResult, Strength, Verdict

    c = Claim(id="x.y/z", source="-", statement="-", method=Method.SIMULATION, check=None, expected=Verdict.FALSIFIED)
    run = ClaimRun(c, CheckResult(claim_id=c.id, verdict=Verdict.FALSIFIED, summary="-", witness={"a": 1.5},
                                  strength=Strength.SAMPLED), 0.0)
    (tmp_path / "witnesses").mkdir()
    (tmp_path / "witnesses" / "old_claim.json").write_text("{}")
    (tmp_path / "witnesses" / "notes.txt").write_text("kept")
    written = write_witnesses([claim_record(run)], tmp_path)
    assert sorted(p.name for p in (tmp_path / "witnesses").iterdir()) == ["notes.txt", "x.y_z.json"]
    assert json.loads(written["x.y/z"].read_text()) == {"claim_id": "x.y/z", "witness": {"a": 1.5}}


@pytest.mark.slow
def test_raw_evidence_is_complete_and_the_default_view_has_no_field_names(paper_report):
    import html as _html

    doc = json.loads(paper_report.json_path.read_text())
    page = paper_report.html_path.read_text()
    raws = re.findall(r"<summary>raw evidence \(JSON, as in results.json\)</summary><pre>(.*?)</pre>", page, flags=re.S)
    def canonical(evs):
        return sorted(json.dumps(e, sort_keys=True) for e in evs)

    assert canonical(json.loads(_html.unescape(r)) for r in raws) == canonical(c["evidence"] for c in doc["claims"])
    heads = re.findall(r'<details class="claim[^"]*"[^>]*>\s*<summary>(.*?)</summary>', page, flags=re.S)
    labels = re.findall(r"<div class=\"body\">.*?</div>", page, flags=re.S)
    assert len(heads) == len(doc["claims"]) and labels
    fields = {k for c in doc["claims"] for k in c["evidence"] if "_" in k}  # internal names (snake_case)
    assert fields
    for body in labels:
        for th in re.findall(r"<tr><th>(.*?)</th>", body):
            assert _html.unescape(th) not in fields, th  # evidence fields under readable labels


@pytest.mark.slow
def test_figures_use_the_scenarios_horizon_and_captions_match_simulate(paper_report):
    import html as _html

    from usv_verify.scenarios.shipped import PAPER_SCENARIOS
    from usv_verify.sim.simulator import Mode, simulate

    page = paper_report.html_path.read_text()
    for name, sc in PAPER_SCENARIOS.items():
        res = simulate(sc.problem(), Mode.SHARED, sc.sim_options())  # what `usv-verify simulate` runs
        fig = re.search(rf'<figure id="fig-{name}-margin">.*?<figcaption>(.*?)</figcaption>', page, flags=re.S)
        assert fig, name
        caption = _html.unescape(fig.group(1))
        assert f"{sc.t_final:g} s (the scenario's horizon)" in caption
        assert f"switches {int(res.summary.handovers[0])} times" in caption, (name, caption)
    from usv_verify.output.page import FIG56_STATED, PAPER_FIG34, PAPER_FIG34_STATES

    blocks = re.findall(r'<h3 id="paper-[^"]*">(.*?)</h3>', page)
    figs = sorted({sc.figure for sc in PAPER_SCENARIOS.values()} & set(PAPER_FIG34))
    assert [b.split(":")[0] for b in blocks] == [*figs, "Fig. 5 and 6"]
    for _, stated in PAPER_FIG34_STATES:  # what the paper states, beside this run's numbers
        assert page.count(f"<tr><td>{_html.escape(stated, quote=True)}</td>") == len(figs)
    for fig, stated in FIG56_STATED.items():
        assert re.search(rf'<figure id="fig-{fig.replace(". ", "-")}-paper-fig[^"]*">', page), fig
        for label, (bound, op) in stated.items():
            assert f"{label}: paper {_html.escape(op)} {bound:g} m" in page  # the stated bound in the figure


def test_the_report_draws_the_hand_over_figure_for_a_failing_set_only():
    """Issue 17: the autonomy-only paths from the failing hand-over states, over the set, for each set whose
    thm3.autonomy-after-handover claim is falsified in the run (and none where it is not)."""
    from usv_verify.claims.registry import ClaimRun, get_claim
    from usv_verify.claims.figure_data import handover_figures
    from usv_verify.output.handover_figures import handover_figure
    from usv_verify.profiles import get_budget
    from usv_verify.scenarios.shipped import get_scenario
    from usv_verify.verdicts import CheckResult, Verdict
    sc = get_scenario("paper-fig3-pa1")
    cid = "thm3.autonomy-after-handover/P_a1"

    def run(verdict):
        res = CheckResult(claim_id=cid, verdict=verdict, summary="s", evidence={"n_cases": 1, "distribution": "d"},
                          witness={"x": 1} if verdict is Verdict.FALSIFIED else None)
        return ClaimRun(get_claim(cid), res, 0.0)
    budget = get_budget("quick")
    assert handover_figures([run(Verdict.NOT_REFUTED)], [sc], budget) == []
    figs = handover_figures([run(Verdict.FALSIFIED)], [sc], budget)
    drawn = [handover_figure(f) for f in figs]  # the records' data, drawn
    assert len(figs) == 1 and drawn[0]["svg"].lstrip().startswith("<svg") and "P_a1" in drawn[0]["caption"]
