"""Benchmark: how many simulated trajectories the falsifier needs before its first counterexample.

Usage::

    python benchmarks/falsifier_efficiency.py [--seeds 20] [--budget 64] [--batch 8] [--horizon 12]

Two targets on ``paper-fig3-pa1``, both known to be falsifiable:

- ``human-only``: the baseline without the shared switch (``Variant(mode=Mode.HUMAN)``);
- ``switch fault``: the consistent reading (``Variant()``) with a planted fault in the switch,
  "k_sf ignores the dangerous set" (``simulator.switch_update_rows`` replaced as in
  ``tests/test_planted_faults_switch.py``).

Three methods, each on the same budget of trajectories per seed:

- ``falsify (shipped)``: :func:`usv_verify.invariance.falsify` as is: the paper's own case, then
  ``batch`` uniform random cases, then Hypothesis-targeted batches, then differential evolution;
- ``guided, no paper case``: the same phases without the paper's own case (the internals
  ``_hypothesis_search`` / ``_de_search`` are called directly);
- ``uniform random``: only uniform random cases (``sample_candidates`` + ``evaluate``), in batches.

The count is the index of the first refuted trajectory (``SearchReport.first_violation_at``):
trajectories in a batch are counted in row order, for every method alike. A seed with no violation
within the budget is censored and counted as ``> budget`` in the quartiles.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time

import numpy as np

from usv_verify import simulator
from usv_verify import invariance as inv
from usv_verify.invariance import AdversaryDomain, SearchReport, Variant, evaluate, falsify, sample_candidates
from usv_verify.scenarios import get_scenario
from usv_verify.simulator import Mode


def _ignore_dangerous(k_prev, row_safe, row_dangerous, rows):
    """Planted fault: k_sf ignores the dangerous set (never hands control to the autonomy)."""
    return np.where(row_safe[:, rows].all(axis=-1), 1.0, k_prev)


@contextlib.contextmanager
def switch_fault():
    saved = simulator.switch_update_rows
    simulator.switch_update_rows = _ignore_dangerous
    try:
        yield
    finally:
        simulator.switch_update_rows = saved


def run_shipped(sc, domain, variant, seed, args):
    return falsify(sc, domain, variant, n_random=args.batch, batch=args.batch,
                   hypothesis_batches=args.hypothesis_batches, de_generations=args.de_generations, seed=seed)


def run_guided(sc, domain, variant, seed, args):
    """``falsify`` without phase 0 (the paper's own case)."""
    rep = SearchReport()
    rng = np.random.default_rng(seed)
    cand = sample_candidates(sc, domain, args.batch, rng)
    rep.absorb("random", cand, evaluate(sc, domain, variant, cand))
    if not rep.violated and args.hypothesis_batches > 0:
        inv._hypothesis_search(sc, domain, variant, rep, args.batch, args.hypothesis_batches, seed, True)
    if not rep.violated and args.de_generations > 0:
        inv._de_search(sc, domain, variant, rep, args.batch, args.de_generations, seed, True)
    return rep


def run_uniform(sc, domain, variant, seed, args):
    rep = SearchReport()
    rng = np.random.default_rng(seed)
    while rep.n_trajectories < args.budget and not rep.violated:
        cand = sample_candidates(sc, domain, min(args.batch, args.budget - rep.n_trajectories), rng)
        rep.absorb("random", cand, evaluate(sc, domain, variant, cand))
    return rep


METHODS = [("falsify (shipped)", run_shipped), ("guided, no paper case", run_guided),
           ("uniform random", run_uniform)]


def _fmt(q, budget):
    return f">{budget}" if q > budget else f"{q:g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=64)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--hypothesis-batches", type=int, default=4)
    ap.add_argument("--de-generations", type=int, default=1)
    ap.add_argument("--horizon", type=float, default=12.0)
    args = ap.parse_args(argv)

    sc = get_scenario("paper-fig3-pa1")
    domain = AdversaryDomain(horizon=args.horizon)
    targets = [("human-only", Variant(name="human-only", mode=Mode.HUMAN), contextlib.nullcontext),
               ("switch fault (consistent)", Variant(), switch_fault)]
    print(f"paper-fig3-pa1, horizon {args.horizon:g} s, {domain.n_segments} segments, batch {args.batch}, "
          f"budget {args.budget} trajectories, {args.seeds} seeds (0..{args.seeds - 1}); guided = "
          f"{args.batch} random + {args.hypothesis_batches} Hypothesis batches + DE "
          f"{args.de_generations} generation(s), censored above the budget", flush=True)
    rows, rates = [], []
    probe = sample_candidates(sc, domain, args.budget, np.random.default_rng(10_000))
    for tname, variant, ctx in targets:
        with ctx():  # how hard is the target: share of one uniform sample of `budget` cases refuted
            rates.append((tname, float(evaluate(sc, domain, variant, probe).refuted.mean())))
        for mname, fn in METHODS:
            counts, t0, sims = [], time.perf_counter(), 0
            with ctx():
                for seed in range(args.seeds):
                    rep = fn(sc, domain, variant, seed, args)
                    k = rep.first_violation_at
                    counts.append(k if k is not None and k <= args.budget else np.inf)
                    sims += rep.n_trajectories
            wall = time.perf_counter() - t0
            c = np.array(counts, dtype=float)
            found = int(np.isfinite(c).sum())
            # quartiles with censored runs as +inf ("> budget"); method="lower" keeps actual counts
            q1, med, q3 = (float(np.quantile(c, p, method="lower")) for p in (0.25, 0.5, 0.75))
            rows.append((tname, mname, found, _fmt(med, args.budget),
                         f"{_fmt(q1, args.budget)} / {_fmt(q3, args.budget)}", sims, wall))
            print(f"  {tname} | {mname}: found {found}/{args.seeds}, median {_fmt(med, args.budget)}, "
                  f"{wall:.1f} s", file=sys.stderr, flush=True)

    print()
    print(f"| target | method | seeds with a counterexample within {args.budget} | median trajectories "
          f"to first | quartiles (25% / 75%) | trajectories simulated (all seeds) | wall time (s, all seeds) |")
    print("|---|---|---|---|---|---|---|")
    for tname, mname, found, med, qs, sims, wall in rows:
        print(f"| {tname} | {mname} | {found}/{args.seeds} | {med} | {qs} | {sims} | {wall:.1f} |")
    print()
    for tname, rate in rates:
        print(f"{tname}: {rate:.0%} of {args.budget} uniform random cases (seed 10000) are counterexamples")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
