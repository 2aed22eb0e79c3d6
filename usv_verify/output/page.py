"""The report page's model: what each section shows, built from a results document alone.

:func:`page_model` turns a results document (``results.json``) into the values the template
(``templates/report.html.j2``) shows: the gate and counts, the findings, the claims by group with their
evidence collapsed under them, the paper's Fig. 3-6 beside what the paper states, the other figures
(drawn by :mod:`usv_verify.output.report_figures`), the scenario table, the interpretations ledger and
the reproducibility table. Deterministic given the document (and the ledger, ``docs/interpretations.md``).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

from usv_verify.verdicts import Verdict

from .findings import deepest_line, finding_category, headline, is_baseline, is_skipped, report_findings
from .formatting import evidence_rows, fmt_length, fmt_number
from .report_figures import FIG56_STATED, claim_figures, run_words, simulation_figures

__all__ = ["VERDICT_ORDER", "PAPER_FIG34", "PAPER_FIG34_STATES", "FIG56_STATED", "FIG56_CLAIMS", "page_model",
           "claim_entry", "ledger_html"]

#: the verdicts in the order the page counts them
VERDICT_ORDER = [v.value for v in Verdict]
#: what the paper's section IV states for its Fig. 3 and 4 (the trajectory figures)
PAPER_FIG34 = {
    "Fig. 3": "Straight-line tracking in the convex set P_a1 (eq. 49) and the concave set P_a2 (eq. 50)",
    "Fig. 4": "Tracking a curve in the convex set P_a3 (eq. 51) and the concave set P_a4 (eq. 52)",
}
PAPER_FIG34_STATES = (
    ("human", "the red line (human input only) violates the constraints"),
    ("shared", "the blue line (shared controller) shows no apparent violation, also near the boundary"),
    ("tracking", "the adaptive shared controller also enhances tracking performance"),
)
#: the claim that checks each controller's statement of Fig. 5-6
FIG56_CLAIMS = {"no PPC": "fig5.no-ppc", "classic PPC": "fig5.ppc", "FTPPC": "fig5.ftppc"}


def _anchor(claim_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", claim_id)


# -- claims ---------------------------------------------------------------------------------------

def claim_entry(c: dict) -> dict:
    """Everything the page shows of one claim record: the row, and the evidence collapsed under it."""
    ev = c["evidence"]
    bound = ev.get("violation_probability_upper_95")
    strength = c["strength"] if c["strength"] is not None else "unstated"
    entry = {
        "id": c["id"], "anchor": _anchor(c["id"]), "group": c["group"], "source": c["source"],
        "statement": c["statement"], "reading": c["reading"], "method": c["method"],
        "verdict": c["verdict"], "strength": strength, "expected": c["expected"],
        "matches": c["verdict"] == c["expected"], "gated": c["gated"], "summary": c["summary"],
        "seconds": f"{c['seconds']:.2f} s", "distribution": ev.get("distribution"),
        "coverage": (f"{ev['n_cases']} distinct cases" + (f" over {ev['domain']}" if ev.get("domain") else ""))
        if "n_cases" in ev else None,
        "bound": None if bound is None else f"p(violation) <= {fmt_number(bound)} (95 %, n = {ev['n_cases']})",
        "rows": evidence_rows(ev), "raw": json.dumps(ev, indent=1, allow_nan=False),
        "witness_raw": json.dumps(c["witness"], indent=1) if c["witness"] else None,
        "witness_href": c.get("witness_file"), "replay": c.get("replay"),
    }
    entry["search"] = " ".join([c["id"], c["source"], c["statement"], c["summary"], entry["verdict"],
                                entry["strength"]]).lower()
    return entry


def _group_models(groups: list[dict], entries: list[dict]) -> list[dict]:
    """The claim groups in page order (empty groups left out), each with its verdict counts."""
    out = []
    for g in groups:
        members = [e for e in entries if e["group"] == g["key"]]
        if members:
            counts = {v: sum(e["verdict"] == v for e in members) for v in VERDICT_ORDER}
            out.append({"key": g["key"], "title": g["title"], "claims": members,
                        "counts": {v: n for v, n in counts.items() if n},
                        "unexpected": sum(not e["matches"] for e in members)})
    return out


def _finding_models(doc: dict, entries: dict[str, dict]) -> list[dict]:
    return [{**entries[c["id"]], "category": finding_category(c), "headline": headline(c["summary"]),
             "deepest": deepest_line(c["evidence"]), "unexpected": c["verdict"] != c["expected"]}
            for c in report_findings(doc)]


# -- the paper's figures ----------------------------------------------------------------------------

def _claim_link(claims_by_id: dict, cid: str) -> dict | None:
    c = claims_by_id.get(cid)
    if c is None:
        return None
    return {"id": cid, "anchor": _anchor(cid), "verdict": c["verdict"], "headline": headline(c["summary"])}


def _fig34_rows(facts_list: list[dict], claims_by_id: dict) -> list[dict]:
    rows = []
    for key, stated in PAPER_FIG34_STATES:
        found, links = [], []
        for f in facts_list:
            s = f["set"]
            if key == "tracking":
                found.append(f"{f['scenario']}: position error to the reference at {f['horizon']:g} s: human only "
                             f"{fmt_length(f['human']['final_position_error'])}, shared "
                             f"{fmt_length(f['shared']['final_position_error'])}")
                continue
            label = "human only" if key == "human" else "shared"
            found.append(f"{f['scenario']}: {run_words(label, f[key], s)}")
            links.append(_claim_link(claims_by_id, f"thm3.invariance{'.human-only' if key == 'human' else ''}/{s}"))
        rows.append({"stated": stated, "found": found, "claims": [c for c in links if c]})
    return rows


def _fig56_rows(facts: dict, claims_by_id: dict) -> list[dict]:
    rows = []
    for label, (bound, op) in FIG56_STATED[facts["figure"]].items():
        f = facts["runs"][label]
        what = "max |e| over the run" if op == ">" else "max |e| after T"
        got = f["max_all"] if op == ">" else f["max_after_T"]
        rows.append({"stated": f"{label}: |e| {op} {fmt_length(bound)}",
                     "found": [f"{facts['scenario']}: {what} = {fmt_length(got)} ({'as stated' if (got > bound if op == '>' else got < bound) else 'not as stated'})"],
                     "claims": [c for c in [_claim_link(claims_by_id, FIG56_CLAIMS[label])] if c]})
    return rows


def _paper_figure_models(results: list[dict], claims_by_id: dict) -> list[dict]:
    """The paper's Fig. 3-6 side by side with what the paper states and what this run found."""
    out = []
    for fig, title in PAPER_FIG34.items():
        parts = [r for r in results if r["facts"].get("figure") == fig and "human" in r["facts"]]
        if parts:
            out.append({"name": fig, "title": f"{fig}: {title}",
                        "figures": [f for r in parts for f in r["figures"] if f["kind"] == "xy"],
                        "rows": _fig34_rows([r["facts"] for r in parts], claims_by_id)})
    for r in results:
        f = r["facts"]
        if "runs" in f:
            out.append({"name": f["figure"], "title": f"{f['figure']}: tracking error e_eta with different control "
                                                      f"strategies", "figures": r["figures"],
                        "rows": _fig56_rows(f, claims_by_id)})
    # Fig. 5 and 6 side by side, as one block
    f56 = [m for m in out if m["name"] in ("Fig. 5", "Fig. 6")]
    if len(f56) == 2:
        merged = {"name": "Fig. 5-6", "title": "Fig. 5 and 6: tracking error e_eta with different control strategies",
                  "figures": f56[0]["figures"] + f56[1]["figures"],
                  "rows": [{"stated": f"{m['name']}, {row['stated']}", "found": row["found"], "claims": row["claims"]}
                           for m in f56 for row in m["rows"]]}
        out = [m for m in out if m not in f56] + [merged]
    return out


# -- the rest of the page ------------------------------------------------------------------------------

def ledger_html() -> str:
    """The interpretations ledger (``docs/interpretations.md`` of the source tree) as HTML: headings and
    paragraphs, ``**bold**`` and ``code``, each ledger entry anchored ``ledger-I-<n>``."""
    path = Path(__file__).resolve().parents[2] / "docs" / "interpretations.md"
    if not path.exists():
        return "<p>The ledger (docs/interpretations.md) is not part of this installation.</p>"
    out, para = [], []

    def inline(text: str) -> str:
        t = html.escape(text)
        t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
        return re.sub(r"`([^`]+)`", r"<code>\1</code>", t)

    def flush():
        if para:
            text = " ".join(para)
            m = re.match(r"\*\*(I-\d+)", text) or re.match(r"[-*] \*\*(I-\d+)", text)
            anchor = f' id="ledger-{m.group(1)}"' if m else ""
            out.append(f"<p{anchor}>{inline(text)}</p>")
            para.clear()

    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            flush()
            level = min(len(line) - len(line.lstrip("#")) + 2, 6)
            out.append(f"<h{level}>{inline(line.lstrip('#').strip())}</h{level}>")
        elif not line.strip():
            flush()
        else:
            para.append(line.strip())
    flush()
    return "\n".join(out)


def _repro_rows(doc: dict) -> list[tuple[str, str]]:
    env = doc["environment"]
    return [("usv-verify", env["usv_verify"]), ("python", env["python"]), ("platform", env["platform"]),
            *[(k, v) for k, v in env["packages"].items()], ("git commit", env["git_commit"] or "not available"),
            ("simulation engine", env["engine"]), ("profile", doc["profile"]), ("seed", doc["seed"]),
            *[(f"config {c['name']}", f"{c['source']} sha256={c['sha256']}") for c in doc["config"]],
            ("wall time", f"{doc['wall_time_s']} s"), ("generated", doc["generated_at"])]


def _scenario_rows(doc: dict) -> list[dict]:
    return [{"name": s["name"], "figure": s["figure"], "set": s["set"],
             "switch": f"{s['switch'][0]:g}, {s['switch'][1]:g}", "t_final": f"{s['t_final']:g} s",
             "description": s["description"]} for s in doc["scenarios"]]


def page_model(doc: dict) -> dict:
    """The template's values for the results document ``doc`` (figures drawn here)."""
    claims = doc["claims"]
    entries = {c["id"]: claim_entry(c) for c in claims}
    claims_by_id = {c["id"]: c for c in claims}
    skipped = [entries[c["id"]] for c in claims if is_skipped(c)]
    baselines = [entries[c["id"]] for c in claims if is_baseline(c) and c["verdict"] == "falsified"]
    fig_results = simulation_figures(doc)
    shipped = all(str(c["source"]).startswith("embedded:") for c in doc["config"])  # the paper's own scenarios
    paper = _paper_figure_models(fig_results, claims_by_id) if shipped else []
    shown = {f["id"] for m in paper for f in m["figures"]}
    scenario_figs = [f for r in fig_results if "human" in r["facts"] for f in r["figures"] if f["id"] not in shown]
    return dict(
        profile=doc["profile"], generated_at=doc["generated_at"], scenarios=[s["name"] for s in doc["scenarios"]],
        verdict_order=VERDICT_ORDER, counts=doc["counts"], gate=doc["gate"],
        findings=_finding_models(doc, entries), skipped=skipped, baselines=baselines,
        groups=_group_models(doc["groups"], list(entries.values())), paper_figures=paper,
        scenario_figures=scenario_figs, claim_figures=claim_figures(doc), ledger_html=ledger_html(),
        repro=_repro_rows(doc), n_claims=len(claims), scenario_rows=_scenario_rows(doc))
