"""What CI systems read: JUnit XML, GitHub Actions annotations, a Markdown summary of the gate.

Pure functions of the claim runs and the gate outcome (:func:`usv_verify.claims.session.gate_outcome`);
the CLI decides where they go.

JUnit: one ``testsuite`` (``usv-verify gate``) with one ``testcase`` per gated claim, ``classname`` the
claim family (the id before ``/``, or the whole id), ``name`` the claim id; a mismatch is a ``failure``
(expected vs got, the summary and the replay command), an ``error`` verdict an ``error``, an undecided
claim (inconclusive below the budget its expectation was measured with) a ``skipped`` with the reason.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

__all__ = ["junit_xml", "github_annotations", "markdown_summary", "family"]


def family(claim) -> str:
    """The claim's family (its ``family:`` tag; :attr:`usv_verify.claims.registry.Claim.family`)."""
    return claim.family


def _rows_by_id(rows) -> dict[str, dict]:
    return {m["id"]: m for m in rows}


def junit_xml(runs, gate, profile: str) -> str:
    """JUnit XML of the gated runs (the common Jenkins/Surefire subset every CI parser reads)."""
    mism, undecided = _rows_by_id(gate.mismatches), _rows_by_id(gate.undecided)
    errors = sum(1 for r in runs if r.result.verdict.value == "error")
    failures = sum(1 for r in runs if r.claim.id in mism and r.result.verdict.value != "error")
    suite = ET.Element("testsuite", name="usv-verify gate", tests=str(len(runs)), failures=str(failures),
                       errors=str(errors), skipped=str(len(undecided)),
                       time=f"{sum(r.seconds for r in runs):.3f}")
    props = ET.SubElement(suite, "properties")
    ET.SubElement(props, "property", name="profile", value=profile)
    ET.SubElement(props, "property", name="gate", value=gate.status)
    for r in runs:
        case = ET.SubElement(suite, "testcase", classname=family(r.claim), name=r.claim.id,
                             time=f"{r.seconds:.3f}")
        expected, got = r.claim.expected.value, r.result.verdict.value
        if got == "error":
            el = ET.SubElement(case, "error", type="error", message=f"the check failed: {r.result.summary}")
            el.text = r.result.summary
        elif r.claim.id in mism:
            m = mism[r.claim.id]
            el = ET.SubElement(case, "failure", type="verdict-mismatch",
                               message=f"expected {expected}, got {got}")
            el.text = f"expected {expected}, got {got}: {r.result.summary}\nreplay: {m['command']}"
        elif r.claim.id in undecided:
            ET.SubElement(case, "skipped", message=undecided[r.claim.id]["why"])
        out = ET.SubElement(case, "system-out")
        out.text = f"verdict {got} (expected {expected}): {r.result.summary}"
    ET.indent(suite)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(suite, encoding="unicode") + "\n"


def _escape_data(text: str) -> str:
    """GitHub's workflow-command escaping of a message (``%``, CR, LF)."""
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _escape_property(text: str) -> str:
    return _escape_data(text).replace(":", "%3A").replace(",", "%2C")


def github_annotations(gate) -> list[str]:
    """One ``::error title=...::`` line per mismatch (and a ``::warning`` per undecided claim)."""
    lines = []
    for m in gate.mismatches:
        title = _escape_property(f"usv-verify gate: {m['id']}")
        msg = _escape_data(f"expected {m['expected']}, got {m['verdict']}: {m['summary']}. Replay: {m['command']}")
        lines.append(f"::error title={title}::{msg}")
    for m in gate.undecided:
        title = _escape_property(f"usv-verify gate undecided: {m['id']}")
        lines.append(f"::warning title={title}::{_escape_data(m['why'])}")
    return lines


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_summary(runs, gate, profile: str) -> str:
    """The gate in Markdown: the outcome, the unexpected verdicts first, then every gated claim."""
    word = {"pass": "passed", "fail": "FAILED", "undecided": "UNDECIDED"}[gate.status]
    gated = [r for r in runs if r.claim.gated]
    lines = [f"## usv-verify gate {word}", "",
             f"{gate.checked} gated claims, {len(gate.mismatches)} mismatches, {len(gate.undecided)} undecided "
             f"(profile `{profile}`).", ""]
    odd = [r for r in runs if not r.matches_expected]
    if odd:
        lines += ["### Unexpected verdicts", ""]
        lines += [f"- `{r.claim.id}`: expected **{r.claim.expected.value}**, got **{r.result.verdict.value}**"
                  f"{'' if r.claim.gated else ' (not gated)'}: {_cell(r.result.summary)}" for r in odd]
        lines.append("")
    lines += ["| claim | expected | got | summary |", "|---|---|---|---|"]
    lines += [f"| `{r.claim.id}` | {r.claim.expected.value} | {r.result.verdict.value} | {_cell(r.result.summary)} |"
              for r in gated]
    if gate.mismatches:
        lines += ["", "Replay a mismatch:", ""] + [f"- `{m['command']}`" for m in gate.mismatches]
    return "\n".join(lines) + "\n"
