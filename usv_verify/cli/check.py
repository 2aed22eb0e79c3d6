"""``usv-verify check``: the CI gate. Runs the gated claims; exit 1 on any unexpected verdict.

CI conventions: ``--junit FILE`` (one testcase per gated claim), ``--summary FILE`` (Markdown), and under
``GITHUB_ACTIONS=true`` one ``::error`` annotation per mismatch and the summary appended to
``$GITHUB_STEP_SUMMARY``. Progress goes to stderr: a bar on a terminal, one line per claim elsewhere.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from usv_verify.cli.common import add_config, add_plugin, add_profile, add_scheduler

HELP = "the CI gate: run the gated claims, exit 1 on any unexpected verdict"


def add_parser(sub) -> None:
    r = sub.add_parser("check", help=HELP)
    add_config(r, "a scenario file (repeatable; default: the paper's four scenarios)")
    add_profile(r)
    add_scheduler(r)
    r.add_argument("--json", action="store_true", help="print the gate result as JSON")
    r.add_argument("--junit", type=Path, metavar="FILE", help="write the gated claims as JUnit XML to FILE")
    r.add_argument("--summary", type=Path, metavar="FILE", help="write a Markdown summary to FILE")
    add_plugin(r)


def gated_claims(configs) -> list:
    if configs:
        from usv_verify.cli.common import user_claims
        return [c for c in user_claims(configs) if c.gated]
    from usv_verify.claims import REGISTRY
    return [c for c in REGISTRY.values() if c.gated]


def run(args) -> int:
    from usv_verify.cli.common import (Progress, budget_for, check_out_file, load_configs, load_plugins, print_unexpected,
                                       run_context)
    configs = load_configs(args.config)
    budget = budget_for(args.profile)
    for opt, path in (("--junit", args.junit), ("--summary", args.summary)):
        if path is not None:
            check_out_file(path, opt)
    load_plugins(args)
    from usv_verify.cli.common import run_claims_here
    from usv_verify.claims.session import gate_outcome
    runs = run_claims_here(gated_claims(configs), run_context(args, budget, progress=Progress()), args)
    gate = gate_outcome(runs, budget, configs)
    publish(runs, gate, budget, junit=args.junit, summary=args.summary)
    if args.json:
        print(json.dumps({"schema": "usv-verify.gate/1", "profile": budget.name, **gate.to_json(),
                          "claims": [{"id": r.claim.id, "expected": r.claim.expected.value,
                                      "verdict": r.result.verdict.value,
                                      "strength": None if r.result.strength is None else r.result.strength.value,
                                      "summary": r.result.summary} for r in runs]}))
    else:
        print_unexpected(runs, budget=budget)
        _print_table(runs, gate, budget)
    return 0 if gate.passed else 1


def _print_table(runs, gate, budget) -> None:
    undecided = {m["id"] for m in gate.undecided}
    for r in runs:
        mark = "ok      " if r.matches_expected else ("UNDECIDED" if r.claim.id in undecided else "MISMATCH")
        print(f"{mark} {r.claim.id:44s} expected {r.claim.expected.value:12s} got "
              f"{r.result.verdict.value:12s} {r.result.summary}")
    for m in gate.mismatches:
        print(f"  replay {m['id']}: {m['command']}")
    for m in gate.undecided:
        print(f"  undecided {m['id']}: {m['why']}")
    word = {"pass": "pass", "fail": "FAIL", "undecided": "UNDECIDED"}[gate.status]
    print(f"gate: {word}: {gate.checked} gated claims, {len(gate.mismatches)} mismatches, "
          f"{len(gate.undecided)} undecided (profile {budget.name})")


def publish(runs, gate, budget, *, junit: Path | None = None, summary: Path | None = None,
            environ=None, stream=None) -> None:
    """JUnit XML, the Markdown summary and, on GitHub Actions, the annotations and the step summary."""
    from usv_verify.output import ci
    from usv_verify.output.atomic import write_atomic
    env = os.environ if environ is None else environ
    gated = [r for r in runs if r.claim.gated]
    if junit is not None:
        write_atomic(junit, ci.junit_xml(gated, gate, budget.name))
    markdown = ci.markdown_summary(runs, gate, budget.name)
    if summary is not None:
        write_atomic(summary, markdown)
    if env.get("GITHUB_ACTIONS") == "true":
        out = stream if stream is not None else sys.stdout
        for line in ci.github_annotations(gate):
            print(line, file=out)
        step = env.get("GITHUB_STEP_SUMMARY")
        if step:
            with open(step, "a", encoding="utf-8") as fh:
                fh.write(markdown + "\n")
