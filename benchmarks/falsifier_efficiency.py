"""Benchmark: simulated trajectories until the falsifier's first counterexample, against uniform random search.

Usage::

    python benchmarks/falsifier_efficiency.py            # 20 seeds, budget 64; about 7 min (numpy-engine fault)
    python benchmarks/falsifier_efficiency.py --quick    # smoke run, under 30 s

Options: ``--seeds N`` (20), ``--budget N`` (64), ``--batch N`` (16), ``--horizon S`` (8),
``--probe N`` (2000), ``--workers N`` (1; the counts do not depend on it), ``--out FILE``
(``benchmarks/falsifier_results.json``; a ``--quick`` run -- 1 seed, budget 32, probe 64 --
writes JSON only when ``--out`` is given, so a smoke run never overwrites the measured file).

The default adversary domain (15 s, initial speeds up to 0.05) makes counterexamples so common
(about 89 % of uniform cases on both targets) that every method finds one at its first
trajectory. This benchmark therefore uses a harder domain on ``paper-fig3-pa1``,
``AdversaryDomain(horizon=8, init_speed=(0.02, 0.02, 0.02))`` (5 joystick segments of 1.6 s,
``|delta| <= 0.1``), and two targets on which uniform random cases are counterexamples only a
few percent of the time:

- ``human-only, lever x0.25``: the human-only baseline (``Variant(mode=Mode.HUMAN)``) with the
  joystick gain scaled by 0.25 through ``Variant.patch``, i.e. lever amplitude 0.25 instead of 1;
- ``switch ignores y >= -2.5``: the consistent shared law (``Variant()``) with a planted fault
  in the switch: constraint row 3 of P_a1 (the south face, ``y >= -2.5``) is always read as safe
  and never as dangerous, so the autonomy is not called when the human drives the vessel
  astern out of the box. It is planted as the faults of ``tests/test_planted_faults_switch.py``
  are, by replacing ``simulator.switch_update_rows``.

A third target, ``no fault (control)``, is the consistent shared law itself on the same domain,
searched the same way: it must not be refuted, so that a counterexample on the fault target is
the fault's and not the domain's.

The methods, each with the same budget of simulated trajectories per seed:

- ``falsifier``: :func:`usv_verify.analyses.invariance.falsify` as the claims run it (the ``ci`` profile's
  phase shape at batch ``--batch``): the paper's own case, ``batch`` uniform random cases, one
  Hypothesis-targeted batch, differential evolution for one generation (scipy's population is
  ``popsize * D`` = 21 whatever the batch: 21 initial + 21 per generation);
- ``Hypothesis alone``: ``falsify(n_random=0, hypothesis_batches=budget/batch, de_generations=0)``;
- ``DE alone``: ``falsify(n_random=0, hypothesis_batches=0, de_generations=budget/21 - 1)``;
- ``uniform random``: ``sample_candidates`` + ``evaluate`` in batches of ``batch``. The draws do
  not depend on the outcomes, so every seed's whole budget is simulated in one batched simulation
  (``seeds x budget`` rows) and the first refuted row of each seed is read off: the same count as
  a search that runs its batches one after the other and stops at the first counterexample.
  Its wall time is that one simulation, for all seeds.

The falsify-based methods start with the paper's own case (1 trajectory, counted); on these
targets it is not a counterexample. The count for a seed is ``SearchReport.first_violation_at``
(trajectories are counted in row order within a batch, for every method alike). A seed with no
counterexample within the budget is *censored*: it counts as "> budget" in the median and
quartiles (type-7 quantiles; a quantile that touches a censored seed is reported as
"> budget"). Candidates rejected because their initial state is outside R_s are not simulated
and not counted, for every method.

The random hit rate of each target is measured on a separate uniform sample of ``--probe``
cases (seed 10000), with a Wilson 95 % interval, and gives the expected median of uniform random
search if it were a geometric draw. The probe's counterexamples are re-simulated with the plant
step halved (as the falsifier's verdicts are confirmed) and their depth is reported.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import multiprocessing as mp
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import scipy

from usv_verify.model import shared
from usv_verify.sim import simulator
from usv_verify.analyses.invariance import (AdversaryDomain, Candidates, SearchReport, Variant, evaluate, falsify, paper_case,
                                   sample_candidates)
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import Mode

SCENARIO = "paper-fig3-pa1"
LEVER_SCALE = 0.25
IGNORED_ROW = 3  # P_a1 rows: x <= -1, x >= -2, y <= 0.5, y >= -2.5, phi <= 1.57, phi >= -1.57
PROBE_SEED = 10_000
DE_POPULATION = 21  # scipy: popsize * D with popsize = max(1, batch // D) = 1 and D = 3 * 5 + 6


def _ignore_row(k_prev, row_safe, row_dangerous, rows):
    """Planted fault: the switch reads constraint row ``IGNORED_ROW`` as always safe, never dangerous."""
    row_safe = row_safe.copy()
    row_dangerous = row_dangerous.copy()
    row_safe[:, IGNORED_ROW] = True
    row_dangerous[:, IGNORED_ROW] = False
    return shared.switch_update_rows(k_prev, row_safe, row_dangerous, rows)


@contextlib.contextmanager
def row_fault():
    saved = simulator.switch_update_rows
    simulator.switch_update_rows = _ignore_row
    try:
        yield
    finally:
        simulator.switch_update_rows = saved


def _scaled_levers(sc):
    return dataclasses.replace(sc, joystick_gain=sc.joystick_gain * LEVER_SCALE)


TARGETS = [
    ("human-only, lever x0.25", Variant(name="human-only", mode=Mode.HUMAN, patch=_scaled_levers),
     contextlib.nullcontext,
     f"human-only baseline, joystick gain x{LEVER_SCALE} (Variant.patch)"),
    ("switch ignores y >= -2.5", Variant(), row_fault,
     f"consistent shared law, switch_update_rows reads row {IGNORED_ROW} (y >= -2.5) as always safe"),
    ("no fault (control)", Variant(), contextlib.nullcontext, "consistent shared law, no fault"),
]


def _falsify(n_random, hyp, de):
    def run(sc, domain, variant, seed, args):
        return falsify(sc, domain, variant, n_random=n_random(args), batch=args.batch,
                       hypothesis_batches=hyp(args), de_generations=de(args), seed=seed)
    return run


def uniform_candidates(sc, domain, seed, args):
    """The cases a uniform random search of seed ``seed`` simulates, in order: ``sample_candidates`` in
    batches of ``batch`` until the budget (the draws do not depend on the outcomes)."""
    rng = np.random.default_rng(seed)
    chunks, n = [], 0
    while n < args.budget:
        chunks.append(sample_candidates(sc, domain, min(args.batch, args.budget - n), rng))
        n += chunks[-1].batch
    return Candidates(*(np.concatenate([getattr(c, f) for c in chunks]) for f in ("eta0", "V0", "levers")))


def run_uniform_all(sc, domain, variant, args):
    """Uniform random search for every seed, in one batched simulation of ``seeds x budget`` rows.

    Rows are independent, so the index of the first refuted row of seed ``s`` is what a search of
    seed ``s`` that simulates its batches one after the other and stops at the first batch with a
    counterexample reports as ``first_violation_at``; it only simulates more rows after it."""
    cands = [uniform_candidates(sc, domain, seed, args) for seed in range(args.seeds)]
    big = Candidates(*(np.concatenate([getattr(c, f) for c in cands]) for f in ("eta0", "V0", "levers")))
    t = time.perf_counter()
    refuted = evaluate(sc, domain, variant, big).refuted.reshape(args.seeds, args.budget)
    sec = time.perf_counter() - t
    counts = [int(np.argmax(r)) + 1 if r.any() else None for r in refuted]
    return counts, sec


def methods(args):
    return [
        ("falsifier", _falsify(lambda a: a.batch, lambda a: 1, lambda a: 1),
         f"paper case + {args.batch} random + 1 Hypothesis batch of {args.batch} + DE 1 generation "
         f"({DE_POPULATION} + {DE_POPULATION})"),
        ("Hypothesis alone", _falsify(lambda a: 0, lambda a: a.budget // a.batch, lambda a: 0),
         f"paper case + {args.budget // args.batch} Hypothesis batches of {args.batch}"),
        ("DE alone", _falsify(lambda a: 0, lambda a: 0, lambda a: max(0, a.budget // DE_POPULATION - 1)),
         f"paper case + DE {max(0, args.budget // DE_POPULATION - 1)} generation(s) of {DE_POPULATION} "
         f"after {DE_POPULATION} initial"),
    ]


def quantile_censored(counts, p, budget):
    """Type-7 quantile of ``counts`` (None = censored, i.e. > budget); None if it touches a censored seed."""
    xs = sorted(math.inf if c is None else c for c in counts)
    h = (len(xs) - 1) * p
    lo, hi = math.floor(h), math.ceil(h)
    if xs[hi] > budget:
        return None
    return xs[lo] + (h - lo) * (xs[hi] - xs[lo])


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def geometric_median(p):
    """Median number of i.i.d. draws until the first success with probability ``p``."""
    return math.inf if p <= 0 else max(1, math.ceil(math.log(0.5) / math.log1p(-p)))


def _engine(sc, domain, variant):
    try:
        from usv_verify.sim.compiled import choose_engine
    except ImportError:
        return "numpy"
    cand = paper_case(sc, domain)
    from usv_verify.model.human import Joystick
    problem = variant.scenario(sc).problem(eta0=cand.eta0, V0=cand.V0, joystick=Joystick(
        kind="piecewise", times=domain.times, values=cand.levers))
    return choose_engine(problem, variant.options(domain.horizon))[0]


def probe(sc, domain, variant, n):
    """Hit rate on one uniform sample; the counterexamples re-run with the plant step halved."""
    cand = sample_candidates(sc, domain, n, np.random.default_rng(PROBE_SEED))
    out = evaluate(sc, domain, variant, cand)
    bad = np.flatnonzero(out.refuted)
    k = int(bad.size)
    res = {"n": n, "counterexamples": k, "rate": k / n, "wilson95": list(wilson(k, n)),
           "closest_approach_m": float(np.min(out.min_margin)),
           "paper_case_refuted": bool(evaluate(sc, domain, variant, paper_case(sc, domain)).refuted[0])}
    if k:
        fine = evaluate(sc, domain, variant, cand.take(bad), refine=2)
        res.update(depth_median_m=float(-np.median(out.min_margin[bad])),
                   depth_max_m=float(-np.min(out.min_margin[bad])),
                   survive_step_halving=int(fine.refuted.sum()),
                   non_ok_status=int(sum(s is not simulator.Status.OK for s in (out.status[i] for i in bad))))
    return res


def first_phase(rep: SearchReport):
    """The phase of the first counterexample (phases are absorbed in order)."""
    if rep.first_violation_at is None:
        return None
    seen = 0
    for phase, n in rep.phases.items():
        seen += n
        if rep.first_violation_at <= seen:
            return phase
    return None


def _fmt(q, budget):
    return f">{budget}" if q is None else f"{q:g}"


def _domain(args):
    return AdversaryDomain(horizon=args.horizon, init_speed=(0.02, 0.02, 0.02))


def _probe_job(ti, args):
    """The hit-rate probe of target ``ti`` (run in a worker)."""
    tname, variant, ctx, _ = TARGETS[ti]
    sc, domain = get_scenario(SCENARIO), _domain(args)
    with ctx():
        engine = _engine(sc, domain, variant)
        t0 = time.perf_counter()
        pr = probe(sc, domain, variant, args.probe)
    pr["seconds"] = time.perf_counter() - t0
    return ti, engine, pr


def _seed_job(ti, seed, args):
    """Every method on target ``ti`` for one seed, interleaved (run in a worker)."""
    _, variant, ctx, _ = TARGETS[ti]
    sc, domain = get_scenario(SCENARIO), _domain(args)
    out = []
    with ctx():
        for mname, fn, _ in methods(args):
            t = time.perf_counter()
            rep = fn(sc, domain, variant, seed, args)
            sec = time.perf_counter() - t
            k = rep.first_violation_at
            ok = k is not None and k <= args.budget
            out.append((mname, k if ok else None, first_phase(rep) if ok else None, rep.n_trajectories, sec))
    return ti, seed, out


def _uniform_job(ti, args):
    """Uniform random search on target ``ti``, every seed (run in a worker)."""
    _, variant, ctx, _ = TARGETS[ti]
    sc, domain = get_scenario(SCENARIO), _domain(args)
    with ctx():
        counts, sec = run_uniform_all(sc, domain, variant, args)
    return ti, counts, sec


UNIFORM = "uniform random"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 1 seed, budget 32, probe 64")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--budget", type=int, default=None)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--horizon", type=float, default=8.0)
    ap.add_argument("--probe", type=int, default=None)
    ap.add_argument("--workers", type=int, default=1,
                    help="processes; (target, seed) jobs are dealt to them, the counts do not depend on it (1)")
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON output (default benchmarks/falsifier_results.json; --quick writes only with --out)")
    args = ap.parse_args(argv)
    args.seeds = args.seeds or (1 if args.quick else 20)
    args.budget = args.budget or (32 if args.quick else 64)
    args.probe = args.probe or (64 if args.quick else 2000)
    if args.budget < args.batch:
        ap.error("--budget must be >= --batch")

    t_all = time.perf_counter()
    domain = _domain(args)
    meths = methods(args)
    print(f"{SCENARIO}; domain: {domain.describe()}", flush=True)
    print(f"budget {args.budget} trajectories per seed, seeds 0..{args.seeds - 1}, batch {args.batch}, "
          f"{args.workers} worker(s); censored seeds count as > budget", flush=True)

    # the numpy-engine target (the planted fault) costs most: its jobs go first
    order = sorted(range(len(TARGETS)), key=lambda ti: TARGETS[ti][2] is contextlib.nullcontext)
    names = [m for m, _, _ in meths] + [UNIFORM]
    probes, per = {}, {ti: {m: {"counts": [None] * args.seeds, "phases": [None] * args.seeds, "all": 0,
                                "seconds": 0.0} for m in names} for ti in range(len(TARGETS))}

    def collect_probe(res):
        ti, engine, pr = res
        probes[ti] = (engine, pr)
        print(f"{TARGETS[ti][0]}: {pr['counterexamples']}/{pr['n']} uniform cases refuted ({pr['rate']:.1%}), "
              f"engine {engine}, {pr['seconds']:.1f} s", file=sys.stderr, flush=True)

    def collect_seed(res):
        ti, seed, out = res
        for mname, k, phase, n, sec in out:
            d = per[ti][mname]
            d["counts"][seed], d["phases"][seed] = k, phase
            d["all"] += n
            d["seconds"] += sec

    def collect_uniform(res):
        ti, counts, sec = res
        d = per[ti][UNIFORM]
        d["counts"], d["seconds"], d["all"] = counts, sec, args.seeds * args.budget
        d["phases"] = ["random" if c is not None else None for c in counts]

    collect = {_probe_job: collect_probe, _seed_job: collect_seed, _uniform_job: collect_uniform}
    jobs = ([(_probe_job, (ti, args)) for ti in order] + [(_uniform_job, (ti, args)) for ti in order]
            + [(_seed_job, (ti, seed, args)) for ti in order for seed in range(args.seeds)])
    if args.workers <= 1:
        for fn, a in jobs:
            collect[fn](fn(*a))
    else:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx) as pool:
            futs = {pool.submit(fn, *a): fn for fn, a in jobs}
            for fut in as_completed(futs):
                collect[futs[fut]](fut.result())

    results = []
    for ti, (tname, variant, _, tdesc) in enumerate(TARGETS):
        engine, pr = probes[ti]
        rows = []
        descs = [(m, d) for m, _, d in meths] + [(UNIFORM, f"sample_candidates + evaluate, batches of "
                                                           f"{args.batch}; every seed in one batched simulation")]
        for mname, mdesc in descs:
            d = per[ti][mname]
            found = sum(c is not None for c in d["counts"])
            q1, med, q3 = (quantile_censored(d["counts"], p, args.budget) for p in (0.25, 0.5, 0.75))
            phases = {}
            for ph in d["phases"]:
                if ph is not None:
                    phases[ph] = phases.get(ph, 0) + 1
            rows.append({"method": mname, "description": mdesc, "found": found, "seeds": args.seeds,
                         "median": med, "q1": q1, "q3": q3, "counts": d["counts"],
                         "found_by_phase": phases,
                         "trajectories_to_first_or_budget": sum(args.budget if c is None else c
                                                                for c in d["counts"]),
                         "trajectories_simulated": d["all"], "seconds": d["seconds"]})
            print(f"  {tname} | {mname}: {found}/{args.seeds}, median {_fmt(med, args.budget)}, "
                  f"{d['seconds']:.1f} s", file=sys.stderr, flush=True)
        results.append({"target": tname, "description": tdesc, "variant": variant.name,
                        "mode": variant.mode.value, "engine": engine, "probe": pr,
                        "uniform_expected_median": geometric_median(pr["rate"]) if pr["rate"] > 0 else None,
                        "uniform_expected_found": 1 - (1 - pr["rate"]) ** args.budget, "methods": rows})
    total = time.perf_counter() - t_all

    print()
    print("| target | random hit rate (95 % CI) | method | found in | median | IQR (25 % / 75 %) | wall (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        lo, hi = r["probe"]["wilson95"]
        rate = f"{r['probe']['rate']:.1%} ({lo:.1%}-{hi:.1%}), n = {r['probe']['n']}"
        for m in r["methods"]:
            print(f"| {r['target']} | {rate} | {m['method']} | {m['found']}/{m['seeds']} | "
                  f"{_fmt(m['median'], args.budget)} | {_fmt(m['q1'], args.budget)} / "
                  f"{_fmt(m['q3'], args.budget)} | {m['seconds']:.1f} |")
    print()
    for r in results:
        p = r["probe"]
        extra = ""
        if p["counterexamples"]:
            extra = (f"; depth median {p['depth_median_m'] * 1000:.1f} mm, max {p['depth_max_m'] * 1000:.1f} mm; "
                     f"{p['survive_step_halving']}/{p['counterexamples']} survive step halving")
        exp = r["uniform_expected_median"]
        print(f"{r['target']}: closest approach {p['closest_approach_m'] * 1000:.2f} mm, paper case refuted: "
              f"{p['paper_case_refuted']}{extra}; geometric expectation for uniform random: median "
              f"{exp if exp is not None else '-'}, found within {args.budget} with p = "
              f"{r['uniform_expected_found']:.2f}; engine {r['engine']}")
    print(f"\ntotal {total:.0f} s")

    doc = {
        "schema": "usv-verify.falsifier-efficiency/1",
        "command": "python benchmarks/falsifier_efficiency.py" + (" --quick" if args.quick else ""),
        "argv": sys.argv[1:] if argv is None else list(argv),
        "quick": args.quick,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
                    "scipy": scipy.__version__, "platform": platform.platform()},
        "scenario": SCENARIO,
        "domain": {"horizon_s": domain.horizon, "n_segments": domain.n_segments,
                   "init_offset": list(domain.init_offset), "init_speed": list(domain.init_speed),
                   "describe": domain.describe()},
        "budget": args.budget, "batch": args.batch, "seeds": list(range(args.seeds)), "workers": args.workers,
        "probe_seed": PROBE_SEED,
        "censoring": "a seed without a counterexample within the budget is null in counts and counts as "
                     "> budget; a type-7 quantile that touches a censored seed is null",
        "targets": results,
        "total_seconds": total,
    }
    out = args.out or (None if args.quick else Path(__file__).with_name("falsifier_results.json"))
    if out is None:
        print("quick run: no JSON written (pass --out FILE to keep it)")
    else:
        out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
