"""Benchmark: simulations to the first counterexample of forward invariance, on hard planted targets.

Usage::

    nice -n 10 python benchmarks/falsification.py                 # full run (20 seeds, budget 3000)
    python benchmarks/falsification.py --quick                    # smoke run, under a minute, writes nothing
    # the full run split over processes, then merged:
    python benchmarks/falsification.py --methods uniform usv-verify --part /tmp/a.json
    python benchmarks/falsification.py --methods psy-taliro-uniform --part /tmp/b.json
    python benchmarks/falsification.py --merge /tmp/a.json /tmp/b.json ...

Targets (``TARGETS``): shipped paper scenarios with planted weaknesses of graded subtlety, and the
paper's own P_a3 case; each with one adversary family (:mod:`usv_verify.analyses.adversaries`) on a
10 s horizon, and the same robustness for every method (:class:`usv_verify.analyses.falsify.Objective`:
min over time of the signed margin to P_a, ``<= -1`` for a broken closed loop; an inadmissible
initial state is repaired before it is simulated). Each target's uniform-random hit rate is measured
on ``--hit-n`` (100,000) uniform points of its box (seed 12345).

Methods, each per seed with the same budget of simulations (``--budget``, 3000; success at 300 is
read from the first-hit index where the method does not depend on its budget):

* ``uniform``: ``falsify(methods=("uniform",))`` -- ours, batches of 64;
* ``psy-taliro-uniform``: PSY-TaLiRo 3.2 ``UniformRandom(min_cost=0)`` over the same box (a
  ``staliro.costfunc`` wrapping the same objective, one simulation per sample, as PSY-TaLiRo evaluates);
* ``psy-taliro-dual-annealing``: PSY-TaLiRo's ``DualAnnealing(min_cost=0)`` (scipy's dual annealing,
  no local search) on the same cost function;
* ``usv-verify``: :func:`usv_verify.analyses.falsify.falsify` with its default portfolio, run
  separately at budget 300 and 3000 (its phase shares depend on the budget).

A seed without a counterexample within the budget counts as the budget in the median.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from usv_verify.analyses.adversaries import InitialDomain, PiecewiseFamily, PolicyFamily
from usv_verify.analyses.falsify import Objective, falsify
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import get_scenario

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "falsification_results.json"
ARCH = HERE / "falsification_arch.csv"
HORIZON = 10.0
HIT_SEED = 12345
METHODS = ("uniform", "psy-taliro-uniform", "psy-taliro-dual-annealing", "usv-verify")
SMALL_INIT = InitialDomain(init_offset=(0.02, 0.02, 0.02), init_speed=(0.01, 0.01, 0.01))


def thresholds(scale):
    """Switch thresholds b1, b2 scaled by ``scale`` (too small: the autonomy is called too late)."""
    def patch(sc):
        return dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * scale,
                                                                  b2=sc.switch.b2 * scale))
    return patch


def lever_gain(g):
    """A stronger lever: joystick gain times ``g`` (the human can out-push the autonomy's margin)."""
    def patch(sc):
        return dataclasses.replace(sc, joystick_gain=sc.joystick_gain * g)
    return patch


@dataclasses.dataclass(frozen=True)
class Target:
    name: str
    description: str
    scenario: str
    family: object
    variant: Variant


def _targets():
    pw = PiecewiseFamily(horizon=HORIZON)
    pol = PolicyFamily(horizon=HORIZON)
    return [
        Target("pa1-thresholds-x0.35", "P_a1, switch b1/b2 x0.35 (0.105/0.1575), piecewise levers", "paper-fig3-pa1",
               pw, Variant(name="thresholds-x0.35", patch=thresholds(0.35))),
        Target("pa1-lever-x3", "P_a1, joystick gain x3, piecewise levers", "paper-fig3-pa1", pw,
               Variant(name="lever-x3", patch=lever_gain(3.0))),
        Target("pa1-period-x16", "P_a1, controller/switch period 16 x 2.5 ms = 40 ms, piecewise levers",
               "paper-fig3-pa1", pw, Variant(name="period-x16", control_every=16)),
        Target("pa1-thresholds-x0.4-policy", "P_a1, switch b1/b2 x0.4, closed-loop policy", "paper-fig3-pa1", pol,
               Variant(name="thresholds-x0.4", patch=thresholds(0.4))),
        Target("pa1-lever-x2-policy", "P_a1, joystick gain x2, closed-loop policy", "paper-fig3-pa1", pol,
               Variant(name="lever-x2", patch=lever_gain(2.0))),
        Target("pa4-lever-x3-policy", "P_a4 (quadrant), joystick gain x3, closed-loop policy", "paper-fig4-pa4", pol,
               Variant(name="lever-x3", patch=lever_gain(3.0))),
        Target("pa3-paper-lever-x0.3", "P_a3 as shipped (the paper's case, falsified by the consistent reading), "
               "joystick gain x0.3, initial offsets <= 0.02, speeds <= 0.01, piecewise levers", "paper-fig4-pa3",
               PiecewiseFamily(horizon=HORIZON, init=SMALL_INIT), Variant(name="lever-x0.3", patch=lever_gain(0.3))),
    ]


CONTROL = Target("pa1-control", "P_a1 as shipped, no fault (must not be falsified), piecewise levers",
                 "paper-fig3-pa1", PiecewiseFamily(horizon=HORIZON), Variant(name="consistent"))


def _objective(t: Target, per_face=False):
    return Objective(sc=get_scenario(t.scenario), family=t.family, variant=t.variant, per_face=per_face)


def uniform_runs(t: Target, seeds, per_seed: int, budget: int, batch: int = 64, chunk: int = 2048):
    """Our uniform search for every seed, and the hit rate from the same samples.

    Seed ``s`` draws ``per_seed`` points from ``np.random.default_rng(s)`` in blocks of ``batch`` -- the
    stream :func:`falsify` with ``methods=("uniform",)`` draws -- and they are simulated in chunks of
    ``chunk`` (the draws do not depend on the outcomes). The first counterexample within ``budget`` is
    the seed's count; every counterexample of all ``len(seeds) * per_seed`` points counts for the hit rate.
    """
    ob = _objective(t)
    D = t.family.dimension
    runs, hits, n = [], 0, 0
    for s in seeds:
        rng = np.random.default_rng(s)
        x = np.concatenate([rng.uniform(-1.0, 1.0, (batch, D)) for _ in range(-(-per_seed // batch))])[:per_seed]
        t0 = time.perf_counter()
        first, used, best, best_x, seen = None, 0, math.inf, None, 0
        for i in range(0, per_seed, chunk):
            ev = ob(x[i:i + chunk])
            sim = ev.simulated
            idx = np.cumsum(sim) + seen
            bad = sim & (ev.robustness < 0)
            hits += int(bad.sum())
            if first is None and bad.any():
                first = int(idx[np.flatnonzero(bad)[0]])
            inb = sim & (idx <= budget)
            if inb.any():
                k = int(np.argmin(np.where(inb, ev.robustness, np.inf)))
                if ev.robustness[k] < best:
                    best, best_x = float(ev.robustness[k]), ev.x[k].tolist()
            seen += int(sim.sum())
        n += seen
        secs = time.perf_counter() - t0
        f = first if first is not None and first <= budget else None
        runs.append({"first": f, "n": f if f is not None else min(seen, budget),
                     "seconds": secs * min(seen, budget) / max(seen, 1), "robustness": best,
                     "found_by": "uniform" if f else None, "x": best_x if f else None})
    return runs, {"hits": hits, "n": n, "rate": hits / max(n, 1)}


def run_usv(t: Target, seed: int, budget: int, methods=None):
    kw = {} if methods is None else {"methods": methods, "per_face": False}
    r = falsify(get_scenario(t.scenario), t.family, t.variant, budget=budget, seed=seed, **kw)
    x = r.best_case["x"] if r.falsified else None
    return {"first": r.simulations_to_first, "n": r.n_simulations, "seconds": r.seconds,
            "robustness": r.best_robustness, "found_by": r.found_by if r.falsified else None, "x": x}


def run_staliro(t: Target, seed: int, budget: int, kind: str):
    """PSY-TaLiRo 3.2 on the same objective.

    ``annealing``: ``staliro.staliro(costfunc, DualAnnealing(min_cost=0.0), TestOptions(...))`` -- one
    simulation per sample, as PSY-TaLiRo evaluates, stopping at the first negative cost.
    ``uniform``: PSY-TaLiRo's ``UniformRandom()`` optimizer driven through its ``ObjFunc`` protocol with a
    batched ``eval_samples`` (without ``min_cost`` it asks for the whole budget in one call): the same
    samples its sequential loop would draw, simulated in one batch; the first negative cost is read off.
    """
    import staliro
    from staliro.optimizers import DualAnnealing, ObjFunc, Optimizer, UniformRandom
    from staliro.signals import Interval

    ob = _objective(t)
    D = t.family.dimension
    log = {"n": 0, "first": None, "best": math.inf, "x": None}

    def absorb(ev):
        for k in range(len(ev.robustness)):
            r = float(ev.robustness[k])
            if ev.simulated[k]:
                log["n"] += 1
                if r < 0 and log["first"] is None:
                    log["first"] = log["n"]
            if r < log["best"] and (log["first"] is None or log["n"] <= log["first"]):
                log["best"], log["x"] = r, ev.x[k].tolist()
        return [float(r) for r in ev.robustness]

    t0 = time.perf_counter()
    if kind == "uniform":
        class Batched(ObjFunc):
            def eval_sample(self, sample):
                return absorb(ob(np.asarray(sample.values)[None]))[0]

            def eval_samples(self, samples):
                return absorb(ob(np.array([np.asarray(smp.values) for smp in samples])))

        UniformRandom().optimize(Batched(), Optimizer.Params(seed=seed + 1, budget=budget,
                                                              input_bounds=[Interval(-1.0, 1.0)] * D))
        secs = time.perf_counter() - t0
        n_all = log["n"]
        if log["first"] is not None:
            log["n"] = log["first"]
        secs *= log["n"] / max(n_all, 1)
    else:
        @staliro.costfunc
        def cost(inputs):
            x = np.array([inputs.static[f"x{i}"] for i in range(D)])
            return absorb(ob(x[None]))[0]

        opts = staliro.TestOptions(static_inputs={f"x{i}": (-1.0, 1.0) for i in range(D)}, iterations=budget,
                                   runs=1, seed=seed + 1)
        staliro.staliro(cost, DualAnnealing(min_cost=0.0), opts)
        secs = time.perf_counter() - t0
    return {"first": log["first"], "n": log["n"], "seconds": secs, "robustness": log["best"],
            "found_by": kind if log["first"] else None, "x": log["x"] if log["first"] else None}


def run_method(t: Target, method: str, seed: int, budget: int):
    if method == "usv-verify":
        return run_usv(t, seed, budget)
    if method == "psy-taliro-uniform":
        return run_staliro(t, seed, budget, "uniform")
    if method == "psy-taliro-dual-annealing":
        return run_staliro(t, seed, budget, "annealing")
    raise ValueError(f"unknown method {method!r}")


def summarise(runs, budgets):
    out = {}
    for b in budgets:
        firsts = [r["first"] if r["first"] is not None and r["first"] <= b else math.inf for r in runs[b]]
        counted = [min(f, b) for f in firsts]
        out[str(b)] = {"median_simulations": float(np.median(counted)),
                       "success_rate": float(np.mean([f <= b for f in firsts])),
                       "seeds": len(firsts)}
    big = runs[max(budgets)]
    sims = sum(r["n"] for r in big)
    secs = sum(r["seconds"] for r in big)
    top = out[str(max(budgets))]
    return {"median_simulations": top["median_simulations"], "success_rate": top["success_rate"],
            "budgets": out, "wall_seconds_per_simulation": secs / max(sims, 1), "simulations": sims,
            "seconds": secs, "found_by": sorted({r["found_by"] for r in big if r["found_by"]}),
            "firsts": [r["first"] for r in big]}


def run_part(targets, methods, seeds, budgets, hit_n, progress, save=None):
    """Every (target, method); ``save(part)`` after each, so that an interrupted run keeps what finished."""
    part = {"targets": {}}
    for t in targets:
        entry = part["targets"].setdefault(t.name, {"methods": {}, "raw": {}})
        for m in methods:
            t0 = time.perf_counter()
            # methods whose sample sequence does not depend on the budget: run once at the largest budget
            once = m != "usv-verify"
            runs = {}
            if m == "uniform":
                per_seed = max(budgets[-1], -(-hit_n // len(seeds))) if hit_n else budgets[-1]
                runs[budgets[-1]], hr = uniform_runs(t, seeds, per_seed, budgets[-1])
                entry["uniform_hit_rate"], entry["uniform_hit_rate_n"], entry["uniform_hits"] = hr["rate"], hr["n"], hr["hits"]
                progress(f"{t.name}: hit rate {hr['hits']}/{hr['n']}")
            else:
                for b in (budgets[-1:] if once else budgets):
                    runs[b] = [run_method(t, m, s, b) for s in seeds]
            if once:
                for b in budgets[:-1]:
                    runs[b] = runs[budgets[-1]]
            entry["methods"][m] = summarise(runs, budgets)
            entry["raw"][m] = runs[budgets[-1]]
            s = entry["methods"][m]
            progress(f"{t.name} / {m}: median {s['median_simulations']:g}, success {s['success_rate']:.2f}, "
                     f"{s['wall_seconds_per_simulation'] * 1e3:.2f} ms/sim, {time.perf_counter() - t0:.0f} s")
            if save is not None:
                save(part)
    return part


def merge(parts, targets, command, seeds, budgets):
    res = {"targets": [], "control": None, "seeds": list(seeds), "budgets": list(budgets),
           "horizon": HORIZON, "command": command, "machine": {
               "platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
               "note": "2 cores shared with other jobs; wall times are indicative"}}
    rows = []
    for t in targets + [CONTROL]:
        entry = {"name": t.name, "description": t.description, "scenario": t.scenario,
                 "family": t.family.describe(), "variant": t.variant.name, "methods": {}}
        for p in parts:
            e = p["targets"].get(t.name)
            if not e:
                continue
            for k in ("uniform_hit_rate", "uniform_hit_rate_n", "uniform_hits"):
                if k in e:
                    entry[k] = e[k]
            entry["methods"].update(e["methods"])
            for m, runs in e["raw"].items():
                for s, r in zip(seeds, runs):
                    rows.append([t.name, "G(margin_P_a >= 0 and loop ok)", r["n"], round(r["seconds"], 4),
                                 r["robustness"], int(r["first"] is not None),
                                 "" if r["x"] is None else " ".join(f"{v:.6g}" for v in r["x"]), m, s])
        if t is CONTROL:
            res["control"] = entry
        else:
            res["targets"].append(entry)
    return res, rows


def table(res):
    lines = [f"{'target':30s} {'hit rate':>12s} {'method':28s} {'med@300':>8s} {'succ@300':>8s} "
             f"{'med@3000':>8s} {'succ@3000':>9s} {'ms/sim':>7s}"]
    for e in res["targets"] + ([res["control"]] if res.get("control") else []):
        hr = e.get("uniform_hit_rate")
        hrs = f"{e.get('uniform_hits')}/{e.get('uniform_hit_rate_n')}" if hr is not None else "-"
        for m, s in e["methods"].items():
            b = s["budgets"]
            lo, hi = b[min(b, key=int)], b[max(b, key=int)]
            lines.append(f"{e['name']:30s} {hrs:>12s} {m:28s} {lo['median_simulations']:8g} {lo['success_rate']:8.2f} "
                         f"{hi['median_simulations']:8g} {hi['success_rate']:9.2f} "
                         f"{s['wall_seconds_per_simulation'] * 1e3:7.2f}")
            hrs = ""
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke run: 2 targets, 2 seeds, budgets 30/100")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budgets", type=int, nargs="+", default=[300, 3000])
    ap.add_argument("--hit-n", type=int, default=100_000)
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--targets", nargs="+", default=None, help="target names (default: all and the control)")
    ap.add_argument("--no-hit-rate", action="store_true")
    ap.add_argument("--part", type=Path, default=None, help="write this process's raw part here (no merge)")
    ap.add_argument("--merge", type=Path, nargs="+", default=None, help="merge parts into the results")
    args = ap.parse_args(argv)
    command = "python " + " ".join([sys.argv[0]] + (sys.argv[1:] if argv is None else list(argv)))
    targets = _targets()
    budgets = sorted(args.budgets)
    seeds = list(range(args.seeds))

    def progress(msg):
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)

    if args.merge:
        parts = [json.loads(p.read_text()) for p in args.merge]
        meta = parts[0].get("meta", {})
        res, rows = merge(parts, targets, meta.get("commands", command), meta.get("seeds", seeds),
                          meta.get("budgets", budgets))
        res["command"] = {"parts": [p.get("meta", {}).get("command") for p in parts], "merge": command}
        RESULTS.write_text(json.dumps(res, indent=1) + "\n")
        with ARCH.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["system", "property", "simulations", "time", "robustness", "falsified", "input", "method",
                        "seed"])
            w.writerows(rows)
        print(table(res))
        return 0
    if args.quick:
        targets, seeds, budgets, hit_n = [targets[0], targets[3]], [0, 1], [30, 100], 2000
    else:
        hit_n = 0 if args.no_hit_rate else args.hit_n
    chosen = targets + [CONTROL]
    if args.targets:
        chosen = [t for t in chosen if t.name in args.targets]
    meta = {"command": command, "seeds": seeds, "budgets": budgets}

    def save(part):
        if args.part is not None:
            args.part.write_text(json.dumps({**part, "meta": meta}) + "\n")
    part = run_part(chosen, args.methods, seeds, budgets, hit_n, progress, save=save)
    part["meta"] = meta
    if args.quick and args.part is None:
        res, _ = merge([part], [t for t in chosen if t is not CONTROL], command, seeds, budgets)
        print(table(res))
        return 0
    if args.part is not None:
        return 0
    res, rows = merge([part], targets, command, seeds, budgets)
    RESULTS.write_text(json.dumps(res, indent=1) + "\n")
    with ARCH.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["system", "property", "simulations", "time", "robustness", "falsified", "input", "method", "seed"])
        w.writerows(rows)
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
