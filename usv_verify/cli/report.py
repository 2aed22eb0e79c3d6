"""``usv-verify report``: run the claims, write safety-report.html and results.json (and witnesses)."""

from __future__ import annotations

from pathlib import Path

from usv_verify.cli.common import add_config, add_profile, add_scheduler

HELP = "run the claims and write safety-report.html and results.json"


def add_parser(sub) -> None:
    r = sub.add_parser("report", help=HELP)
    add_config(r, "a scenario file (repeatable; default: the paper's four scenarios)")
    add_profile(r)
    add_scheduler(r)
    r.add_argument("--out", type=Path, default=Path("reports"), metavar="DIR", help="output folder (default: reports/)")
    r.add_argument("--fail-on-gate", action="store_true",
                   help="exit 1 when the gate fails or is undecided (default: 0 once the report is written)")
    r.add_argument("--junit", type=Path, metavar="FILE", help="also write the gated claims as JUnit XML to FILE")
    r.add_argument("--summary", type=Path, metavar="FILE", help="also write a Markdown summary to FILE")


def run(args) -> int:
    from usv_verify.cli.common import Progress, budget_for, check_out_dir, check_out_file, load_configs, run_context
    configs = load_configs(args.config)
    budget = budget_for(args.profile)
    check_out_dir(args.out)
    for opt, path in (("--junit", args.junit), ("--summary", args.summary)):
        if path is not None:
            check_out_file(path, opt)
    from usv_verify.output.report import build_report
    out = build_report(configs, run_context(args, budget, progress=Progress()), args.out,
                       workers=1 if args.scheduler is not None else None)
    from usv_verify.cli.check import publish
    runs = out.runs or None
    c = out.counts
    print(f"wrote {out.html_path} and {out.json_path} in {out.wall_time:.1f} s")
    print("verdicts: " + ", ".join(f"{c.get(v, 0)} {v}" for v in
                                   ("proved", "not-refuted", "falsified", "inconclusive", "error")))
    if runs is not None:
        from usv_verify.cli.common import print_unexpected
        print_unexpected(runs, budget=budget)
        publish(runs, out.gate, budget, junit=args.junit, summary=args.summary)
    word = {"pass": "pass", "fail": "FAIL", "undecided": "UNDECIDED"}[out.gate.status]
    print(f"gate: {word} ({out.gate.checked} gated claims, {len(out.gate.mismatches)} mismatches, "
          f"{len(out.gate.undecided)} undecided at the {out.results['profile']} profile's budget)")
    for m in out.gate.undecided:
        print(f"  undecided {m['id']}: {m['why']}")
    return 1 if args.fail_on_gate and not out.gate.passed else 0
