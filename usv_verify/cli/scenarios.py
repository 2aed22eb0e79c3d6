"""``usv-verify scenarios``: list the shipped scenarios, or print one as a starting point for a file."""

from __future__ import annotations

import json

from usv_verify.cli.common import UsageError

HELP = "list the shipped scenarios (or print one as a scenario file to edit)"


def add_parser(sub) -> None:
    sc = sub.add_parser("scenarios", help=HELP)
    sc.add_argument("--json", action="store_true", help="one JSON object per scenario")
    sc.add_argument("--show", metavar="NAME", help="print the scenario file of NAME (a starting point)")


def run(args) -> int:
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS, scenario_names, scenario_text
    if args.show is not None:
        if args.show not in PAPER_SCENARIOS:
            raise UsageError(f"unknown scenario {args.show!r}; valid: {', '.join(scenario_names())}")
        print(scenario_text(args.show), end="")
        return 0
    for name, s in PAPER_SCENARIOS.items():
        if args.json:
            print(json.dumps({"name": name, "figure": s.figure, "set": s.polytope.name,
                              "t_final": s.t_final, "description": s.description}))
        else:
            print(f"{name:16s} {s.figure:7s} {s.polytope.name:6s} {s.description}")
    return 0
