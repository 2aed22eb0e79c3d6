"""``usv-verify report``: run the claims, write results.json (and witnesses), then safety-report.html from it.

:func:`build_report` runs a claims session (:func:`usv_verify.claims.session.run_session`: the claims, the
gate, the figures' data, into one results document) and writes the report folder from that document alone
(:func:`usv_verify.output.report.write_report`: witnesses, ``results.json`` and the page rendered from the
text written, replaced together); ``usv-verify render results.json`` redraws the same page later.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from usv_verify.cli.common import add_config, add_plugin, add_profile, add_scheduler, load_plugins

HELP = "run the claims and write safety-report.html and results.json"


@dataclass(frozen=True)
class ReportOutcome:
    html_path: Path
    json_path: Path
    gate: object  # usv_verify.claims.session.GateOutcome
    counts: dict[str, int]
    wall_time: float
    results: dict = field(repr=False)
    #: the claim runs the results were built from
    runs: tuple = field(default=(), repr=False)
    #: claim id -> the witness file written beside results.json (falsified claims with a witness)
    witnesses: dict[str, Path] = field(default_factory=dict, repr=False)


def build_report(configs=None, run=None, out_dir: Path | str = "reports",
                 progress: Callable[[int, int, str], None] | None = None,
                 workers: int | None = None) -> ReportOutcome:
    """Run the claims (the registry for the paper scenarios, or the scenario files' own claims) in the
    context ``run`` (a :class:`~usv_verify.claims.context.RunContext`, or a budget or profile name), with the
    figures' computations, and write into ``out_dir``: each falsified claim's witness under ``witnesses/``,
    ``results.json`` and ``safety-report.html`` drawn from it."""
    from usv_verify.claims.session import run_session
    from usv_verify.output import render  # noqa: F401  (loaded before the claims run: see below)
    from usv_verify.output.report import write_report

    # Hypothesis draws constants from the package modules loaded when a property runs, so a property claim's
    # cases depend on which modules are imported by then: the page's modules are loaded before the session,
    # so every report of a process (and of every process) runs its claims with the same modules loaded.
    t0 = time.perf_counter()
    session = run_session(configs, run, progress=progress, workers=workers)
    files = write_report(session.document, out_dir)
    return ReportOutcome(html_path=files.html_path, json_path=files.json_path, gate=session.gate,
                         counts=session.document["counts"], wall_time=time.perf_counter() - t0,
                         results=session.document, runs=session.runs, witnesses=files.witnesses)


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
    add_plugin(r)


def run(args) -> int:
    load_plugins(args)  # the installed entry points and --plugin, before any claim is read
    from usv_verify.cli.common import Progress, budget_for, check_out_dir, check_out_file, load_configs, run_context
    configs = load_configs(args.config)
    budget = budget_for(args.profile)
    check_out_dir(args.out)
    for opt, path in (("--junit", args.junit), ("--summary", args.summary)):
        if path is not None:
            check_out_file(path, opt)
    out = build_report(configs, run_context(args, budget, progress=Progress()), args.out,
                       workers=1 if args.scheduler is not None else None)
    from usv_verify.cli.check import publish
    runs = out.runs or None
    c = out.counts
    print(f"wrote {out.html_path} and {out.json_path} in {out.wall_time:.1f} s")
    if runs is not None and (rate := campaign_throughput(runs)) is not None:
        print(rate)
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


def campaign_throughput(runs) -> str | None:
    """The invariance campaigns' throughput (the claims whose evidence has ``trajectories_per_second``):
    trajectories, campaign time summed over the claims (each in one process) and their ratio, or None."""
    n, seconds, k = 0, 0.0, 0
    for r in runs:
        ev = r.result.evidence or {}
        if ev.get("trajectories_per_second") is not None and ev.get("seconds"):
            n, seconds, k = n + int(ev["n_trajectories"]), seconds + float(ev["seconds"]), k + 1
    if not k:
        return None
    return (f"campaigns: {n:,} trajectories in {seconds:.1f} s of campaign time over {k} claims "
            f"({n / seconds:,.0f} trajectories/s per process)")
