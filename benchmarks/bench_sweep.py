"""Benchmark: B scenarios x T seconds at the default step, summaries only.

Usage::

    python benchmarks/bench_sweep.py [--batch 1000] [--t-final 30] [--mode shared] [--repeat 1] [--workers 1]

Prints wall time per run (median when repeated), throughput in simulated
scenario-seconds per wall second, and the peak resident memory of the process.
The issue target: 1,000 x 30 s in <= 20 s and <= 1 GiB on the 2-core machine.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from collections import Counter

import numpy as np

from usv_verify.model.human import Joystick
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import SimOptions, simulate


def build(batch: int, seed: int = 0):
    s = get_scenario("paper-fig3-pa1")
    rng = np.random.default_rng(seed)
    return s.problem(
        eta0=s.eta0 + rng.normal(0.0, 0.002, (batch, 3)),
        V0=np.tile(s.V0, (batch, 1)),
        joystick=Joystick(kind="constant", level=rng.uniform(-1.0, 1.0, (batch, 3))),
        names=tuple(f"sweep-{i}" for i in range(batch)),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--t-final", type=float, default=30.0)
    ap.add_argument("--mode", default="shared", choices=["auto", "human", "shared"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1, help="processes (the batch is split across them)")
    args = ap.parse_args(argv)
    problem = build(args.batch)
    opts = SimOptions(t_final=args.t_final, keep_series=False)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        if args.workers > 1:
            from usv_verify.sim.executor import simulate_split
            result = simulate_split(problem, args.mode, opts, workers=args.workers)
        else:
            result = simulate(problem, args.mode, opts)
        times.append(time.perf_counter() - t0)
    wall = statistics.median(times)
    peak_mib = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                   resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    statuses = Counter(s.value for s in result.status)
    print(f"mode={args.mode} batch={args.batch} t_final={args.t_final:g} s dt={opts.dt:g} s "
          f"steps={opts.n_steps} workers={args.workers}")
    print(f"wall time (median of {args.repeat}): {wall:.2f} s   "
          f"throughput: {args.batch * args.t_final / wall:,.0f} scenario-seconds/s")
    print(f"peak RSS: {peak_mib:.0f} MiB   statuses: {dict(statuses)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
