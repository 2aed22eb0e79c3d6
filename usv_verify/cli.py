"""Command-line interface: ``usv-verify scenarios | simulate | claims | replay | report | check``.

Exit codes: 0 success, 2 bad input or usage (one line on stderr naming the
value and what is allowed), 1 an internal error (one line; set
``USV_VERIFY_DEBUG=1`` for the traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from usv_verify import __version__
from usv_verify.model.controller import TermForm
from usv_verify.output.atomic import write_atomic
from usv_verify.errors import InvalidParameter, UsvVerifyError
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, get_scenario, scenario_names
from usv_verify.model.shared import BlendLaw
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions, simulate

__all__ = ["main"]


class UsageError(UsvVerifyError, ValueError):
    """Bad command-line usage (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        where = self.prog.removeprefix("usv-verify").strip()
        raise UsageError(f"{where}: {message}" if where else message)


def _choices(enum_cls) -> list[str]:
    return [m.value for m in enum_cls]


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is not a number") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name}={text!r} must be a finite number > 0")
        return value
    return parse


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r} is not an integer") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name}={text!r} must be an integer >= 1")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="usv-verify", description="Verification suite for FTPPC shared control of USVs.")
    p.add_argument("--version", action="version", version=f"usv-verify {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    sc = sub.add_parser("scenarios", help="list the shipped scenarios")
    sc.add_argument("--json", action="store_true", help="one JSON object per scenario")
    sc.add_argument("--show", metavar="NAME", help="print the scenario file of NAME (a starting point)")

    sim = sub.add_parser("simulate", help="simulate one scenario in one mode")
    sim.add_argument("--scenario", required=True, metavar="NAME", help="see `usv-verify scenarios`, or all")
    sim.add_argument("--mode", required=True, metavar="MODE", help="auto | human | shared | all")
    sim.add_argument("--t-final", type=_positive_float("--t-final"), metavar="S",
                     help="horizon in seconds (default: the scenario's)")
    sim.add_argument("--dt", type=_positive_float("--dt"), default=None, metavar="S",
                     help="plant step in seconds (default: the scenario's, 0.0025 for the paper's)")
    sim.add_argument("--control-every", type=_positive_int("--control-every"), default=None, metavar="N",
                     help="plant steps per controller sample (default: the scenario's, 1)")
    sim.add_argument("--clock", default=ClockMode.RESTART.value, metavar="CLOCK",
                     help="envelope clock at handover: restart (default) | global (paper-literal)")
    sim.add_argument("--blend", default=BlendLaw.CONSISTENT.value, metavar="LAW",
                     help="shared law: consistent (default) | printed-eq46")
    sim.add_argument("--form", default=TermForm.LIMIT_STABLE.value, metavar="FORM",
                     help="Remark 7 terms: limit-stable (default) | sigma-guard")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument("--out", type=Path, metavar="FILE",
                     help="write the summary and the time series as JSON to FILE")
    sim.add_argument("--record-every", type=_positive_int("--record-every"), default=1, metavar="N",
                     help="keep every N-th control sample in --out (default 1)")
    cl = sub.add_parser("claims", help="run the claims registry and print a verdict table")
    cl.add_argument("--profile", default=None, metavar="P",
                    help="ci (default, or $HYPOTHESIS_PROFILE) | dev | thorough")
    cl.add_argument("--only", default=None, metavar="PREFIX",
                    help="only claims whose id starts with PREFIX (comma-separated list allowed)")
    cl.add_argument("--json", action="store_true", help="one JSON document with every claim")
    cl.add_argument("--witness-dir", type=Path, metavar="DIR",
                    help="write each falsifying witness to DIR/<claim id>.json")
    cl.add_argument("--list", action="store_true", help="list the claims without running them")
    cl.add_argument("--scheduler", default=None, metavar="SPEC",
                    help="where campaign simulations run: serial | processes[:N] | local (Dask) | tcp://HOST:PORT")

    rp = sub.add_parser("replay", help="replay a witness file written by `claims --witness-dir`")
    rp.add_argument("file", type=Path, metavar="FILE")

    ce = sub.add_parser("certify", help="re-run an invariance witness under validated numerics (arb balls): "
                                        "a rigorous interval for its smallest margin to P_a over continuous time")
    ce.add_argument("file", type=Path, metavar="FILE")
    ce.add_argument("--json", action="store_true", help="print the certificate as one JSON object")

    for cmd, helptext in (("report", "run the claims and write safety-report.html and results.json"),
                          ("check", "the CI gate: run the gated claims, exit 1 on any unexpected verdict")):
        r = sub.add_parser(cmd, help=helptext)
        r.add_argument("--config", type=Path, action="append", default=[], metavar="FILE",
                       help="a scenario file (repeatable; default: the paper's four scenarios)")
        r.add_argument("--profile", default="quick" if cmd == "report" else "ci", metavar="P",
                       help="quick | standard | thorough (or ci | dev)")
        r.add_argument("--scheduler", default=None, metavar="SPEC",
                       help="where campaign simulations run: serial | processes[:N] | local (Dask) | tcp://HOST:PORT "
                            "(default: claims on two local processes)")
        if cmd == "report":
            r.add_argument("--out", type=Path, default=Path("reports"), metavar="DIR",
                           help="output folder (default: reports/)")
        else:
            r.add_argument("--json", action="store_true", help="print the gate result as JSON")
    return p


def _pick(kind: str, value: str, enum_cls, extra: tuple[str, ...] = ()):
    try:
        return enum_cls(value)
    except ValueError:
        valid = ", ".join(_choices(enum_cls) + list(extra))
        raise UsageError(f"unknown {kind} {value!r}; valid: {valid}") from None


def _simulate_table(args) -> int:
    """Every requested scenario x mode, one line (or one JSON object) each."""
    if args.out is not None:
        raise UsageError("--out needs one --scenario and one --mode (not 'all')")
    names = scenario_names() if args.scenario == "all" else [args.scenario]
    modes = list(Mode) if args.mode == "all" else [_pick("mode", args.mode, Mode, ("all",))]
    clock = _pick("clock", args.clock, ClockMode)
    law = _pick("blend law", args.blend, BlendLaw)
    form = _pick("form", args.form, TermForm)
    if not args.json:
        print(f"{'scenario':16s} {'mode':6s} {'status':20s} {'max|e| after T':>14s} "
              f"{'min margin':>11s} {'handovers':>9s} {'peak |tau| (N, N, N m)':>26s}")
    for name in names:
        sc = get_scenario(name)
        controller = _with_form(sc.controller, form)
        for mode in modes:
            opts = _sim_options(sc, args, clock=clock, blend=law, keep_series=False)
            s = simulate(sc.problem(controller=controller), mode, opts).scenario_summary(0)
            s["form"] = form.value
            if args.json:
                print(json.dumps(s), flush=True)
                continue
            peak = ", ".join(_fmt(x, "", 3) for x in s["peak_tau"])
            print(f"{name:16s} {mode.value:6s} {s['status']:20s} "
                  f"{_fmt(s['max_abs_error_after_settling']):>14s} "
                  f"{_fmt(s['min_constraint_margin']):>11s} {s['handovers']:>9d} {peak:>26s}",
                  flush=True)
    return 0


def _sim_options(sc, args, **kw) -> SimOptions:
    """The scenario's horizon, step and controller period, overridden by the command line."""
    given = {k: val for k, val in (("t_final", args.t_final), ("dt", args.dt),
                                   ("control_every", args.control_every)) if val is not None}
    return sc.sim_options(**given, **kw)


def _with_form(controller, form: TermForm):
    if form is controller.gains.form:
        return controller
    from dataclasses import replace
    return replace(controller, gains=replace(controller.gains, form=form))


def _cmd_scenarios(args) -> int:
    if args.show is not None:
        from usv_verify.scenarios.shipped import scenario_text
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


def _series_json(result) -> dict:
    se = result.series
    def arr(a):
        return np.where(np.isfinite(a), a, np.nan).astype(float).round(10).tolist()
    names = ("t", "eta", "V", "eta_d", "tau", "u_h", "u_s", "k", "psi_eta", "psi_V",
             "e_eta", "e_V", "z_eta", "z_V", "margin")
    out = {}
    for n in names:
        a = getattr(se, n)
        out[n] = arr(a if n == "t" else a[:, 0])
    return out


def _fmt(x, unit="", digits=4):
    return "n/a" if x is None else f"{x:.{digits}g}{unit}"


def _cmd_simulate(args) -> int:
    if args.scenario != "all" and args.scenario not in PAPER_SCENARIOS:
        raise UsageError(
            f"unknown scenario {args.scenario!r}; valid: {', '.join(scenario_names())}, all"
        )
    if args.mode != "all":
        _pick("mode", args.mode, Mode)
    if args.scenario == "all" or args.mode == "all":
        return _simulate_table(args)
    mode = _pick("mode", args.mode, Mode)
    clock = _pick("clock", args.clock, ClockMode)
    law = _pick("blend law", args.blend, BlendLaw)
    form = _pick("form", args.form, TermForm)
    sc = get_scenario(args.scenario)
    controller = _with_form(sc.controller, form)
    opts = _sim_options(sc, args, clock=clock, blend=law, keep_series=args.out is not None,
                        record_every=args.record_every)
    result = simulate(sc.problem(controller=controller), mode, opts)
    summary = result.scenario_summary(0)
    summary["form"] = form.value
    if args.out is not None:
        write_atomic(args.out, json.dumps({"summary": summary, "series": _series_json(result)}))
    if args.json:
        print(json.dumps(summary))
        return 0
    s = summary
    print(f"{s['scenario']} [{s['mode']}] status: {s['status']} ({s['message']})")
    print(f"  horizon {s['t_final']:g} s, dt {s['dt']:g} s, control period {s['control_period']:g} s, "
          f"clock {s['clock']}, blend {s['blend']}, form {s['form']}")
    print(f"  settling time T = {_fmt(s['settling_time'], ' s')}; "
          f"max |e| after T = {_fmt(s['max_abs_error_after_settling'], ' m/rad')}; "
          f"funnel violations: {s['funnel_violations']}")
    print(f"  min signed margin to {sc.polytope.name} = {_fmt(s['min_constraint_margin'], ' m/rad')} "
          f"(first exit: {_fmt(s['first_exit_time'], ' s')})")
    print(f"  handovers: {s['handovers']}, time under autonomy {_fmt(s['autonomy_time'], ' s')}")
    print(f"  peak |tau| = ({', '.join(_fmt(x, '', 4) for x in s['peak_tau'])}) N, N, N m")
    if args.out is not None:
        print(f"  series written to {args.out}")
    return 0


def _select_claims(only: str | None) -> list[str]:
    from usv_verify.claims import claim_ids
    ids = claim_ids()
    if only is None:
        return ids
    prefixes = [p.strip() for p in only.split(",") if p.strip()]
    chosen = [i for i in ids if any(i.startswith(p) for p in prefixes)]
    if not chosen:
        raise UsageError(f"--only {only!r} matches no claim; ids start with: "
                         f"{', '.join(sorted({i.split('.')[0] for i in ids}))}")
    return chosen


def _progress(k: int, n: int, cid: str) -> None:
    if sys.stderr.isatty():
        end = "\n" if k == n else ""
        print(f"\r[{k}/{n}] {cid:<60s}", end=end, file=sys.stderr, flush=True)


def _cmd_claims(args) -> int:
    from usv_verify.claims import get_claim, run_claims
    from usv_verify.profiles import get_budget
    ids = _select_claims(args.only)
    if args.list:
        for cid in ids:
            c = get_claim(cid)
            print(f"{cid:44s} {c.method.value:16s} {c.source:28s} {c.statement}")
        return 0
    budget = get_budget(args.profile)
    runs = run_claims(ids, budget, progress=None if args.json else _progress)
    if args.witness_dir is not None:
        for r in runs:
            if r.result.witness is not None:
                from usv_verify.output.report import witness_file_name
                write_atomic(args.witness_dir / witness_file_name(r.claim.id),
                              json.dumps({"claim_id": r.claim.id, "witness": r.result.witness}, indent=2))
    if args.json:
        counts: dict[str, int] = {}
        for r in runs:
            counts[r.result.verdict.value] = counts.get(r.result.verdict.value, 0) + 1
        print(json.dumps({"schema": "usv-verify.claims/1", "profile": budget.name, "counts": counts,
                          "claims": [r.to_json() for r in runs]}))
        return 0
    print(f"{'claim':44s} {'verdict':13s} {'strength':10s} {'expected':13s} summary")
    for r in runs:
        mark = "" if r.matches_expected else "  <- differs from expected"
        strength = r.result.strength.value if r.result.strength is not None else "-"
        print(f"{r.claim.id:44s} {r.result.verdict.value:13s} {strength:10s} {r.claim.expected.value:13s} "
              f"{r.result.summary}{mark}")
    counts = {}
    for r in runs:
        counts[r.result.verdict.value] = counts.get(r.result.verdict.value, 0) + 1
    print(f"profile {budget.name}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0


def _read_witness(path: Path):
    """The JSON content of a witness file (exit 2 naming the file when it cannot be read or parsed)."""
    try:
        return json.loads(path.read_text())
    except OSError as err:
        raise UsageError(f"cannot read witness file {str(path)!r}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise UsageError(f"witness file {str(path)!r} is not JSON: {err.msg} at line {err.lineno}") from None


def _cmd_replay(args) -> int:
    """Validate the witness (exit 2 naming the field and the rule), then replay it: exit 0 when it
    reproduces the falsification, 1 when a well-formed witness does not reproduce."""
    from usv_verify.claims.witness import validate_witness
    c, witness = validate_witness(_read_witness(args.file))
    if c.replay is None:
        raise UsageError(f"claim {c.id!r} has no replay (its witness is the evidence itself)")
    try:
        result = c.replay(witness)
    except (KeyError, TypeError, ValueError) as err:
        raise UsageError(f"witness for {c.id!r} is malformed: {type(err).__name__}: {err}") from None
    from usv_verify.claims.registry import default_strength
    strength = result.strength or default_strength(c.method, result.verdict)
    print(f"{c.id}: {result.verdict.value} [{strength.value}]: {result.summary}")
    return 0 if result.verdict.value == "falsified" else 1


def _cmd_certify(args) -> int:
    """Validate the witness (exit 2), then certify its trajectory: exit 0 when the enclosure decides
    the question (an exit, or no exit, or a certain barrier stop), 1 when it cannot."""
    from usv_verify.claims.invariance_claims import CLAIM_READINGS, certify_claim_witness
    from usv_verify.claims.witness import validate_witness
    c, witness = validate_witness(_read_witness(args.file))
    if c.id not in CLAIM_READINGS:
        raise UsageError(f"claim {c.id!r}: certify re-runs invariance witnesses (thm3.invariance*) only")
    cert = certify_claim_witness(c.id, witness)
    if args.json:
        print(json.dumps({"claim_id": c.id, **cert}, allow_nan=False, default=str))
    else:
        print(f"{c.id}: certified: {str(cert['certified']).lower()} ({cert['status']}); smallest margin to P_a over "
              f"continuous time in [{cert['min_margin_lower']:.9g}, {cert['min_margin_upper']:.9g}] m; "
              f"enclosure width <= {cert['enclosure_width_max']:.3g} m; {cert['seconds']:.1f} s")
    return 0 if cert["certified"] else 1


def _load_configs(paths: list[Path]):
    from usv_verify.scenarios.config import load_scenario
    configs = [load_scenario(p) for p in paths]
    names = [c.scenario.name for c in configs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"--config: scenario name(s) {', '.join(map(repr, dup))} appear more than once")
    return configs


def _bar(k: int, n: int, cid: str) -> None:
    """A progress bar on stderr (only on a terminal, so logs stay clean)."""
    if not sys.stderr.isatty():
        return
    width = 30
    done = int(width * k / max(n, 1))
    end = "\n" if k == n else ""
    print(f"\r[{'#' * done}{'.' * (width - done)}] {k}/{n} {cid[:48]:<48s}", end=end, file=sys.stderr,
          flush=True)


def _cmd_report(args) -> int:
    from usv_verify.profiles import get_budget
    from usv_verify.output.report import build_report
    configs = _load_configs(args.config)
    get_budget(args.profile)  # validate before any work
    out = build_report(configs, args.profile, args.out, progress=_bar,
                       workers=1 if args.scheduler is not None else None)
    c = out.counts
    print(f"wrote {out.html_path} and {out.json_path} in {out.wall_time:.1f} s")
    print("verdicts: " + ", ".join(f"{c.get(v, 0)} {v}" for v in
                                   ("proved", "not-refuted", "falsified", "inconclusive", "error")))
    word = {"pass": "pass", "fail": "FAIL", "undecided": "UNDECIDED"}[out.gate.status]
    print(f"gate: {word} ({out.gate.checked} gated claims, {len(out.gate.mismatches)} mismatches, "
          f"{len(out.gate.undecided)} undecided at the {out.results['profile']} profile's budget)")
    for m in out.gate.undecided:
        print(f"  undecided {m['id']}: {m['why']}")
    return 0


def _cmd_check(args) -> int:
    from usv_verify.claims import REGISTRY
    from usv_verify.claims.registry import run_claims
    from usv_verify.profiles import get_budget
    from usv_verify.output.report import gate_outcome, user_claims
    configs = _load_configs(args.config)
    budget = get_budget(args.profile)
    if configs:
        claims = [c for c in user_claims(configs) if c.gated]
    else:
        claims = [c for c in REGISTRY.values() if c.gated]
    runs = run_claims(claims, budget, progress=None if args.json else _bar)
    gate = gate_outcome(runs, budget)
    if args.json:
        print(json.dumps({"schema": "usv-verify.gate/1", "profile": budget.name, **gate.to_json(),
                          "claims": [{"id": r.claim.id, "expected": r.claim.expected.value,
                                      "verdict": r.result.verdict.value,
                                      "strength": None if r.result.strength is None else r.result.strength.value,
                                      "summary": r.result.summary}
                                     for r in runs]}))
    else:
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
    return 0 if gate.passed else 1


def _scheduled(spec: str | None):
    """A context in which the invariance campaigns' simulations run on ``spec`` (None: as usual)."""
    import contextlib
    if spec is None:
        return contextlib.nullcontext(None)
    from usv_verify.sim.executor import get_executor
    from usv_verify.analyses.invariance import use_executor
    stack = contextlib.ExitStack()
    ex = stack.enter_context(get_executor(spec))
    stack.enter_context(use_executor(ex))
    return stack


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "scenarios":
            return _cmd_scenarios(args)
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command in ("claims", "report", "check"):
            with _scheduled(getattr(args, "scheduler", None)):
                return {"claims": _cmd_claims, "report": _cmd_report, "check": _cmd_check}[args.command](args)
        if args.command == "replay":
            return _cmd_replay(args)
        if args.command == "certify":
            return _cmd_certify(args)
        raise UsageError(f"unknown command {args.command!r}")
    except (UsageError, InvalidParameter, UsvVerifyError) as err:
        print(f"usv-verify: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("usv-verify: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # never a traceback for users; USV_VERIFY_DEBUG shows it
        if os.environ.get("USV_VERIFY_DEBUG"):
            raise
        print(f"usv-verify: internal error: {type(err).__name__}: {err} "
              f"(set USV_VERIFY_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
