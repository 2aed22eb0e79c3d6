"""Benchmark: ``thm1.autonomy.continuous`` and the dwell ladder's hold timing, old path against new, side by side.

Usage::

    nice -n 10 python benchmarks/continuous_claims_ab.py                 # standard, 3 interleaved rounds
    nice -n 10 python benchmarks/continuous_claims_ab.py --rounds 1 --parts thm1

Parts (one process, rounds interleaved old-new-old-new..., medians reported, one warm-up call of each
new path first so that numba's cache load is not in a round):

* ``thm1``: the claim's check :func:`usv_verify.claims.continuous_claims.thm1_continuous` at the
  profile's budget, with ``simulate_continuous`` on ``solve_ivp`` (old: the right-hand side and the
  event called back in Python, ``preferred_integrator("solve_ivp")``) and on the compiled DOP853 (new).
  Each round's verdict and summary are compared, and the evidence numbers of the per-case records
  (largest relative difference);
* ``dwell``: :func:`usv_verify.analyses.handover.dwell_ladder` of P_a1's campaign with the old
  Python loop of ``hold_durations`` (kept below as the reference) and the new vectorised one; the
  ladder's holds must be equal, number for number.

Prints one table (markdown) and, with ``--json FILE``, the figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path


def _old_hold_durations(k, t):
    """``hold_durations`` as it was (a Python loop over the series)."""
    import numpy as np

    on = np.asarray(k) == 0.0
    done, cens = [], []
    start = None
    for j, o in enumerate(on):
        if o and start is None:
            start = j
        elif not o and start is not None:
            done.append(float(t[j] - t[start]))
            start = None
    if start is not None:
        cens.append(float(t[-1] - t[start]))
    return done, cens


def _numbers(per_case):
    keys = ("continuous_t_stop", "continuous_max_z_over_k", "continuous_max_abs_z_eta", "continuous_max_abs_z_V",
            "continuous_max_abs_error_after_T")
    return [[float(p[k]) for k in keys] for p in per_case]


def _rel(a, b):
    import math
    worst = 0.0
    for ra, rb in zip(a, b):
        for x, y in zip(ra, rb):
            if math.isnan(x) and math.isnan(y):
                continue
            worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1e-300))
    return worst


def part_thm1(profile: str, rounds: int) -> dict:
    from usv_verify.claims.continuous_claims import thm1_continuous
    from usv_verify.profiles import get_budget
    from usv_verify.sim.compiled_holds import preferred_integrator

    budget = get_budget(profile)

    def run(which):
        with preferred_integrator(which):
            t0 = time.perf_counter()
            r = thm1_continuous(budget)
            return time.perf_counter() - t0, r

    run("compiled")  # warm-up: numba's cache load (or first compile) is not in a round
    times = {"solve_ivp": [], "compiled": []}
    results = {}
    for _ in range(rounds):
        for which in ("solve_ivp", "compiled"):
            dt, r = run(which)
            times[which].append(dt)
            results.setdefault(which, []).append(r)
    old, new = results["solve_ivp"][0], results["compiled"][0]
    same_verdicts = all(r.verdict == old.verdict and r.summary == old.summary for rs in results.values() for r in rs)
    integrators = sorted({p["continuous_integrator"] for rs in results.values() for r in rs
                          for p in r.evidence.get("per_case", [])})
    return {"old_s": times["solve_ivp"], "new_s": times["compiled"],
            "old_median": statistics.median(times["solve_ivp"]), "new_median": statistics.median(times["compiled"]),
            "verdict": new.verdict.value, "same_verdict_and_summary": same_verdicts, "integrators": integrators,
            "n_cases": new.evidence.get("n_cases"),
            "max_rel_diff_evidence": _rel(_numbers(old.evidence["per_case"]), _numbers(new.evidence["per_case"])),
            "nfev_old": [p["nfev"] for p in old.evidence["per_case"]],
            "nfev_new": [p["nfev"] for p in new.evidence["per_case"]]}


def part_dwell(rounds: int) -> dict:
    from usv_verify.analyses import handover as H
    from usv_verify.claims.handover_claims import analysis_for
    from usv_verify.profiles import get_budget
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS

    sc = PAPER_SCENARIOS["paper-fig3-pa1"]
    an = analysis_for(sc, get_budget("standard"))
    new_fn = H.hold_durations

    def run(fn):
        H.hold_durations = fn
        try:
            t0 = time.perf_counter()
            rungs = H.dwell_ladder(sc, an.camp, an.hb.ladder)
            return time.perf_counter() - t0, [(r["holds"], r["censored"]) for r in rungs]
        finally:
            H.hold_durations = new_fn

    run(new_fn)
    times = {"old": [], "new": []}
    outs = {"old": [], "new": []}
    for _ in range(rounds):
        for name, fn in (("old", _old_hold_durations), ("new", new_fn)):
            dt, o = run(fn)
            times[name].append(dt)
            outs[name].append(o)
    equal = all(o == outs["old"][0] for os_ in outs.values() for o in os_)
    return {"old_s": times["old"], "new_s": times["new"], "old_median": statistics.median(times["old"]),
            "new_median": statistics.median(times["new"]), "holds_equal": equal,
            "n_holds": sum(len(h) + len(c) for h, c in outs["new"][0])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="standard")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--parts", default="thm1,dwell")
    ap.add_argument("--json", type=Path, metavar="FILE")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    out = {}
    lines = ["| part | old (median) | new (median) | ratio | same result |", "| --- | --- | --- | --- | --- |"]
    if "thm1" in parts:
        r = out["thm1"] = part_thm1(args.profile, args.rounds)
        lines.append(f"| thm1.autonomy.continuous check ({r['n_cases']} cases, old solve_ivp / new compiled) | "
                     f"{r['old_median']:.2f} s | {r['new_median']:.3f} s | {r['old_median'] / r['new_median']:.0f}x | "
                     f"verdict {r['verdict']}, verdict+summary equal: {r['same_verdict_and_summary']}; evidence "
                     f"max rel. diff {r['max_rel_diff_evidence']:.2g}; nfev {r['nfev_old']} / {r['nfev_new']} |")
    if "dwell" in parts:
        r = out["dwell"] = part_dwell(args.rounds)
        lines.append(f"| dwell ladder of P_a1 (hold_durations: loop / vectorised) | {r['old_median']:.3f} s | "
                     f"{r['new_median']:.3f} s | {r['old_median'] / r['new_median']:.2f}x | holds equal: "
                     f"{r['holds_equal']} ({r['n_holds']} holds) |")
    print(f"profile {args.profile}, {args.rounds} interleaved rounds")
    print("\n".join(lines))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
