"""The report's findings: which claims the Findings section lists, what kind of finding each is, in words.

Functions of a results document's claim records (``claims[*]`` of ``results.json``: verdict, expected,
tags, method, source, strength, summary, evidence, witness).
"""

from __future__ import annotations

import re

__all__ = ["is_baseline", "is_skipped", "headline", "finding_category", "report_findings", "deepest_line"]


def is_baseline(claim: dict) -> bool:
    """A claim whose falsification confirms the paper rather than contradicting it: the human-only runs the
    paper's Fig. 3-4 show leaving the set (red line)."""
    return "reading:human-only" in claim.get("tags", ())


def is_skipped(claim: dict) -> bool:
    """A claim the profile did not run (reported inconclusive)."""
    return "skipped_by_profile" in (claim.get("evidence") or {})


def _matches(claim: dict) -> bool:
    return claim["verdict"] == claim["expected"]


def headline(summary: str) -> str:
    """The first clause of a summary (what was found, with its key number): the text before the first
    ';' or ' (found by' outside brackets that has a digit in it; the whole summary when there is none."""
    depth = 0
    for i, ch in enumerate(summary):
        if depth == 0 and (ch == ";" or summary.startswith(" (found by", i)) and re.search(r"\d", summary[:i]):
            return summary[:i].rstrip(" ,:")
        depth += ch in "([{"
        depth -= ch in ")]}"
    return summary


def finding_category(claim: dict) -> str:
    """What kind of finding a claim is, in words: ``left the set`` (with whether its controller-period
    ladder shows a design finding or a sampling effect, and whether it was certified), ``precondition
    failed`` (Remark 6 at a hand-over: not a set exit), ``barrier breached``, ``printed typo`` (a printed
    equation falsified symbolically), ``numerical: stated bound not met`` (a number the paper states, e.g.
    an error bound, missed by the measured value its witness carries), ``numerical evidence`` (falsified by
    a floating-point computation whose error is estimated, not bounded), ``not in the paper: ...`` (a check
    beyond the paper's statements), else
    ``counterexample (<strength>)``; a verdict other than the expected one that is not a falsification is
    ``unexpected verdict``."""
    if claim["verdict"] != "falsified":
        return "unexpected verdict"
    w = claim.get("witness") if isinstance(claim.get("witness"), dict) else {}
    case = w.get("case") if isinstance(w.get("case"), dict) else {}
    status = f"{case.get('status', '')} {claim['summary']}"
    source = claim["source"].lower()
    beyond = "not in the paper" in source or "beyond the paper" in source
    strength = claim.get("strength")
    if "precondition_failed" in status:
        kind = "precondition failed"
    elif "barrier_breached" in status:
        kind = "barrier breached"
    elif "study:invariance" in claim.get("tags", ()):
        ladder = ((claim.get("evidence") or {}).get("period_ladder") or {}).get("finding")
        how = {"persists": "design finding", "vanishes": "sampling effect"}.get(ladder, "ladder not run")
        kind = f"left the set ({how}{', certified' if w.get('certified') else ''})"
    elif claim.get("method") == "symbolic":
        kind = "printed typo"
    elif isinstance(w.get("bound"), (int, float)) and "measured" in w:
        kind = "numerical: stated bound not met"
    elif strength == "numerical":
        kind = "numerical evidence"
    else:
        kind = "counterexample" if strength is None else f"counterexample ({strength})"
    return f"not in the paper: {kind}" if beyond else kind


def report_findings(doc: dict) -> list[dict]:
    """The claims the Findings section lists, in the report's group order (``doc["groups"]``): every falsified
    claim that is not a baseline (:func:`is_baseline`) and every claim whose verdict differs from its
    expectation, except those the profile did not run (listed apart)."""
    order = {g["key"]: i for i, g in enumerate(doc["groups"])}
    picked = [c for c in doc["claims"] if (c["verdict"] == "falsified" and not is_baseline(c))
              or (not _matches(c) and not is_skipped(c))]
    return sorted(picked, key=lambda c: order.get(c["group"], len(order)))


def _exit_text(d: dict) -> str:
    """One exit of an invariance campaign's evidence (``deepest`` or ``deepest_defined``) in words, with
    its controller-period ladder."""
    margin, t = d.get("margin"), d.get("t")
    if d.get("loop_broke"):
        what = f"the closed loop breaks ({d.get('status')}) at t = {t:.4g} s"
    elif isinstance(margin, (int, float)) and margin < 0:
        face = (d.get("face") or {}).get("constraint", "")
        what = f"out by {-margin * 1e3:.3g} mm at t = {t:.4g} s on {face}"
    else:
        return f"closest approach {margin * 1e3:.3g} mm (no exit)" if isinstance(margin, (int, float)) else ""
    lad = d.get("period_ladder") or {}
    return f"{what} (period ladder: {lad.get('finding', 'not run')})"


def deepest_line(evidence: dict) -> str:
    """The deepest exit an invariance campaign found, and the deepest with the closed loop defined when
    that differs (empty for other claims)."""
    d = evidence.get("deepest")
    if not isinstance(d, dict):
        return ""
    line = f"deepest: {_exit_text(d)}"
    dd = evidence.get("deepest_defined")
    if isinstance(dd, dict) and dd is not d and dd.get("simulations") != d.get("simulations"):
        line += f". Deepest with the loop defined: {_exit_text(dd)}"
    return line
