"""``usv-verify simulate``: one scenario (shipped or from a file) in one mode, or a table of all."""

from __future__ import annotations

import json
from pathlib import Path

from usv_verify.cli.common import UsageError, add_config, fmt, pick, positive_float, positive_int

HELP = "simulate a scenario in a mode and print what the run did"


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help=HELP)
    sim.add_argument("--scenario", default=None, metavar="NAME",
                     help="a shipped scenario (see `usv-verify scenarios`), or all (default: the --config file's)")
    add_config(sim, "a scenario file to simulate (instead of --scenario; repeatable with --out absent)")
    sim.add_argument("--mode", required=True, metavar="MODE", help="auto | human | shared | all")
    sim.add_argument("--t-final", type=positive_float("--t-final"), metavar="S",
                     help="horizon in seconds (default: the scenario's)")
    sim.add_argument("--dt", type=positive_float("--dt"), default=None, metavar="S",
                     help="plant step in seconds (default: the scenario's, 0.0025 for the paper's)")
    sim.add_argument("--control-every", type=positive_int("--control-every", 10**6), default=None, metavar="N",
                     help="plant steps per controller sample (default: the scenario's, 1)")
    sim.add_argument("--clock", default="restart", metavar="CLOCK",
                     help="envelope clock at handover: restart (default) | global (paper-literal)")
    sim.add_argument("--blend", default="consistent", metavar="LAW",
                     help="shared law: consistent (default) | printed-eq46")
    sim.add_argument("--form", default="limit-stable", metavar="FORM",
                     help="Remark 7 terms: limit-stable (default) | sigma-guard")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument("--out", type=Path, metavar="FILE",
                     help="write the summary and the time series as JSON to FILE")
    sim.add_argument("--record-every", type=positive_int("--record-every", 10**6), default=1, metavar="N",
                     help="keep every N-th control sample in --out (default 1)")
    sim.add_argument("--max-out-mb", type=positive_float("--max-out-mb"), default=200.0, metavar="MB",
                     help="refuse, before simulating, an --out series estimated above MB megabytes (default 200)")


def _readings(args):
    from usv_verify.model.controller import TermForm
    from usv_verify.model.shared import BlendLaw
    from usv_verify.sim.types import ClockMode, Mode
    modes = list(Mode) if args.mode == "all" else [pick("mode", args.mode, Mode, ("all",))]
    return (modes, pick("clock", args.clock, ClockMode), pick("blend law", args.blend, BlendLaw),
            pick("form", args.form, TermForm))


def _scenarios(args) -> list:
    """The scenarios to run: the --config files', or the shipped ones named by --scenario."""
    from usv_verify.cli.common import load_configs
    if args.config and args.scenario is not None:
        raise UsageError("give --scenario or --config, not both")
    if args.config:
        return [c.scenario for c in load_configs(args.config)]
    if args.scenario is None:
        raise UsageError("simulate needs --scenario NAME or --config FILE")
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS, get_scenario, scenario_names
    if args.scenario == "all":
        return [get_scenario(n) for n in scenario_names()]
    if args.scenario not in PAPER_SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; valid: {', '.join(scenario_names())}, all")
    return [get_scenario(args.scenario)]


def _sim_options(sc, args, **kw):
    """The scenario's horizon, step and controller period, overridden by the command line."""
    given = {k: val for k, val in (("t_final", args.t_final), ("dt", args.dt),
                                   ("control_every", args.control_every)) if val is not None}
    opts = sc.sim_options(**given, **kw)
    from usv_verify.cli.common import check_run_options
    check_run_options(opts, {f"--{k.replace('_', '-')}": v for k, v in given.items()}
                      | ({"--record-every": args.record_every} if args.record_every != 1 else {}), where=sc.name)
    return opts


def _with_form(controller, form):
    if form is controller.gains.form:
        return controller
    from dataclasses import replace
    return replace(controller, gains=replace(controller.gains, form=form))


def run(args) -> int:
    if args.out is not None:
        from usv_verify.cli.common import check_out_file
        check_out_file(args.out)
    modes, clock, law, form = _readings(args)
    scenarios = _scenarios(args)
    if len(scenarios) > 1 or len(modes) > 1:
        if args.out is not None:
            raise UsageError("--out needs one scenario and one --mode (not 'all')")
        return _table(scenarios, modes, clock, law, form, args)
    return _one(scenarios[0], modes[0], clock, law, form, args)


def _table(scenarios, modes, clock, law, form, args) -> int:
    """Every requested scenario x mode, one line (or one JSON object) each."""
    from usv_verify.sim.simulator import simulate
    if not args.json:
        print(f"{'scenario':16s} {'mode':6s} {'status':20s} {'max|e| after T':>14s} "
              f"{'min margin':>11s} {'handovers':>9s} {'peak |tau| (N, N, N m)':>26s}")
    for sc in scenarios:
        controller = _with_form(sc.controller, form)
        for mode in modes:
            opts = _sim_options(sc, args, clock=clock, blend=law, keep_series=False)
            s = simulate(sc.problem(controller=controller), mode, opts).scenario_summary(0)
            s["form"] = form.value
            if args.json:
                print(json.dumps(s), flush=True)
                continue
            peak = ", ".join(fmt(x, "", 3) for x in s["peak_tau"])
            print(f"{sc.name:16s} {mode.value:6s} {s['status']:20s} "
                  f"{fmt(s['max_abs_error_after_settling']):>14s} "
                  f"{fmt(s['min_constraint_margin']):>11s} {s['handovers']:>9d} {peak:>26s}", flush=True)
    return 0


def _series_json(result) -> dict:
    """The first row's series, rounded to 10 digits; non-finite values as the results' one encoding
    (the strings "nan", "inf", "-inf": :func:`usv_verify.claims.runner.jsonable`)."""
    from usv_verify.claims.runner import jsonable
    se = result.series
    names = ("t", "eta", "V", "eta_d", "tau", "u_h", "u_s", "k", "psi_eta", "psi_V",
             "e_eta", "e_V", "z_eta", "z_V", "margin")
    return {n: jsonable((getattr(se, n) if n == "t" else getattr(se, n)[:, 0]).astype(float).round(10))
            for n in names}


#: floats per recorded sample in the --out series (t, 3 x eta, V, eta_d, tau, u_h, u_s, psi_eta, psi_V, e_eta,
#: e_V, z_eta, z_V, k, margin) and bytes per float in its JSON (sign, 10 decimals, exponent, separator)
SERIES_FLOATS, JSON_BYTES_PER_FLOAT = 1 + 3 * 12 + 2, 20


def series_megabytes(opts) -> float:
    """The estimated size of the --out JSON of a run with ``opts`` (recorded samples x floats x bytes)."""
    samples = opts.n_steps // opts.control_every // opts.record_every + 1
    return samples * SERIES_FLOATS * JSON_BYTES_PER_FLOAT / 1e6


def _one(sc, mode, clock, law, form, args) -> int:
    from usv_verify.output.atomic import write_atomic
    from usv_verify.sim.simulator import simulate
    controller = _with_form(sc.controller, form)
    opts = _sim_options(sc, args, clock=clock, blend=law, keep_series=args.out is not None,
                        record_every=args.record_every)
    if args.out is not None and series_megabytes(opts) > args.max_out_mb:
        raise UsageError(f"--out: the series would be about {series_megabytes(opts):.0f} MB (limit "
                         f"--max-out-mb {args.max_out_mb:g}); raise --record-every or --max-out-mb, or shorten --t-final")
    result = simulate(sc.problem(controller=controller), mode, opts)
    summary = result.scenario_summary(0)
    summary["form"] = form.value
    if args.out is not None:
        write_atomic(args.out, json.dumps({"summary": summary, "series": _series_json(result)}, allow_nan=False))
    if args.json:
        print(json.dumps(summary))
        return 0
    for line in describe(summary, sc, mode.value):
        print(line)
    if args.out is not None:
        print(f"  series written to {args.out}")
    return 0


def describe(s: dict, sc, mode: str) -> list[str]:
    """What the run did, in words: the set (left or not, when), the envelope (only where one is in use),
    the hand-overs, the effort."""
    lines = [f"{s['scenario']} [{mode}] status: {s['status']} ({s['message']})",
             f"  horizon {s['t_final']:g} s, dt {s['dt']:g} s, control period {s['control_period']:g} s, "
             f"clock {s['clock']}, blend {s['blend']}, form {s['form']}"]
    left = s["first_exit_time"] is not None
    stopped = s["status"] != "ok"
    until = f" until the run stopped at t = {fmt(s.get('t_stop'), ' s')}" if stopped else ""
    where = (f"left {sc.polytope.name} at t = {fmt(s['first_exit_time'], ' s')}" if left
             else f"stayed in {sc.polytope.name}{until}")
    lines.append(f"  {where}; min signed margin = {fmt(s['min_constraint_margin'], ' m/rad')}")
    if mode != "human":
        lines.append(f"  envelope: settling time T = {fmt(s['settling_time'], ' s')}; "
                     f"max |e| after T = {fmt(s['max_abs_error_after_settling'], ' m/rad')}; "
                     f"funnel violations (control samples with |e| >= psi): {s['funnel_violations']}")
    if mode == "shared":
        lines.append(f"  hand-overs (switch changes): {s['handovers']}, "
                     f"time under autonomy {fmt(s['autonomy_time'], ' s')}")
    lines.append(f"  peak |tau| = ({', '.join(fmt(x, '', 4) for x in s['peak_tau'])}) N, N, N m")
    return lines
