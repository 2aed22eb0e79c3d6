"""The discrete-time kernel, row by row (old) against batch-innermost (new), side by side in one process.

    nice -n 10 python benchmarks/engine_layout.py                  # batches 8, 16, 32, 128; 20 s of P_a1
    nice -n 10 python benchmarks/engine_layout.py --batches 16 --rounds 7 --json out.json

The old kernel is the row-wise ``usv_verify/sim/compiled.py`` of commit ``--old-rev`` (default 7458557, the
last with it), loaded from git into a temporary module (``usv_verify.sim._old_compiled``: it imports the
package's ``types``, unchanged), so that the package keeps one generation. Both run the same rows: P_a1 with
random initial states in R_s and random piecewise joysticks (12 segments, the campaign's family), in shared
mode (the human drives, hand-overs) and in autonomy mode. Per batch and mode, interleaved rounds (old, new,
old, new, ...), medians of CPU time (``time.process_time``: on this shared machine the wall time counts the
other jobs' turns, the CPU time much less so):

* **kernel**: one block of steps (``_run_block`` against ``_run_lanes``), the arrays packed once;
* **run**: ``run_compiled`` end to end (packing, the exogenous signals by their own classes, the unpacking).

Every summary of the two must be equal to 1e-9 relative (they are equal to the last bit on these rows:
the same operations in the same order, libm's sin and cos in both). The GFLOP/s use the static count of
``benchmarks/engine_flops.py`` (the same arithmetic per scenario-step) and its peaks.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from usv_verify.analyses.adversaries import PiecewiseFamily
from usv_verify.model.shared import BlendLaw
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim import compiled_marshal as NEW
from usv_verify.sim.compiled_types import Record, _work
from usv_verify.sim.simulator import Mode, SimOptions, _per_row
from usv_verify.sim.types import ClockMode, initial_accumulators

ROOT = Path(__file__).resolve().parents[1]


def old_module(rev: str):
    """The row-wise engine of ``rev`` as a module of its own (its disk cache off: compiled in this process)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:usv_verify/sim/compiled.py"], check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "old_compiled.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("usv_verify.sim._old_compiled", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    mod._enable_disk_cache = lambda: 0
    return mod


def rows(batch: int, t_final: float, seed: int = 1):
    sc = get_scenario("paper-fig3-pa1")
    fam = PiecewiseFamily(n_segments=12, horizon=t_final)
    cases = fam.decode(sc, np.random.default_rng(seed).uniform(-1.0, 1.0, (batch, fam.dimension)))
    return sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick,
                      names=tuple(f"r{i}" for i in range(batch)))


def _readings(problem, mode, opts):
    B = problem.batch
    return (_per_row("mode", Mode, mode, B), _per_row("clock", ClockMode, opts.clock, B),
            _per_row("blend", BlendLaw, opts.blend, B))


def _copy(nt):
    return type(nt)(*(a.copy() for a in nt))


def kernel_args(OLD, problem, readings, opts, steps):
    """The packed arguments of one block of ``steps`` for each kernel (copied afresh for every call)."""
    B = problem.batch
    R = Record(np.zeros((0, B, 12, 3)), np.zeros((0, B, 2)), np.zeros((0, B), dtype=np.bool_))
    Po = OLD._params(problem, readings[0], opts, readings[1], readings[2], 0.0)
    So = OLD._initial_state(problem, Po)
    Ao = initial_accumulators(problem.polytope, So.eta, So.V)
    Xo, Wo = OLD._exogenous(problem, 0, steps, Po.dt), OLD._work(Po.S.shape[0])
    P = NEW._params(problem, readings[0], opts, readings[1], readings[2], 0.0)
    St = NEW._initial_state(problem, P)
    A = initial_accumulators(problem.polytope, St.eta, St.V)
    n = NEW._lane_count(B)
    P, St, A = NEW._padded(P, St, A, n)
    L = NEW._lanes(P, St, A)
    X, W = NEW._lane_signals(NEW._exogenous(problem, 0, steps, P.dt), n), _work(P.S.shape[0])
    old = lambda: OLD._run_block(0, steps, Po, _copy(So), _copy(Ao), R, Xo, Wo)  # noqa: E731
    new = lambda: NEW._run_lanes(0, steps, P, _copy(St), _copy(A), R, X, W, _copy(L))  # noqa: E731
    return old, new


def _interleaved(fns: dict, rounds: int) -> dict:
    for f in fns.values():
        f()  # compile / warm
    times = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.process_time()
            f()
            times[k].append(time.process_time() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _agree(a, b) -> float:
    """The largest relative difference over the summaries (NaN where both are NaN: 0)."""
    worst = 0.0
    for f in dataclasses.fields(a.summary):
        x, y = (np.asarray(getattr(r.summary, f.name), dtype=float) for r in (a, b))
        with np.errstate(all="ignore"):
            d = np.where(np.isnan(x) & np.isnan(y), 0.0, np.abs(y - x) / np.maximum(np.abs(x), 1e-300))
        worst = max(worst, float(np.nanmax(d)) if d.size else 0.0)
    return worst


def measure(OLD, batch: int, mode: str, t_final: float, rounds: int) -> dict:
    problem = rows(batch, t_final)
    opts = SimOptions(t_final=t_final, dt=0.0025, keep_series=False)
    readings = _readings(problem, mode, opts)
    steps = min(opts.n_steps + 1, NEW._block_length(problem))
    old_k, new_k = kernel_args(OLD, problem, readings, opts, steps)
    k = _interleaved({"old": old_k, "new": new_k}, rounds)
    run = _interleaved({"old": lambda: OLD.run_compiled(problem, *readings[:1], opts, *readings[1:]),
                        "new": lambda: NEW.run_compiled(problem, *readings[:1], opts, *readings[1:])}, rounds)
    a = OLD.run_compiled(problem, *readings[:1], opts, *readings[1:])
    b = NEW.run_compiled(problem, *readings[:1], opts, *readings[1:])
    assert a.status == b.status and a.messages == b.messages
    lane_steps = batch * (steps - 1)
    return {"batch": batch, "mode": mode, "kernel_steps": steps - 1,
            "kernel_old_Msteps_s": lane_steps / k["old"] / 1e6, "kernel_new_Msteps_s": lane_steps / k["new"] / 1e6,
            "kernel_ratio": k["old"] / k["new"],
            "run_old_Msteps_s": batch * opts.n_steps / run["old"] / 1e6,
            "run_new_Msteps_s": batch * opts.n_steps / run["new"] / 1e6, "run_ratio": run["old"] / run["new"],
            "max_rel_diff": _agree(a, b), "stopped": sum(s != "ok" for s in b.status),
            "engaged_share": float(np.mean(b.summary.autonomy_time) / t_final)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="8,16,32,128")
    ap.add_argument("--modes", default="shared,auto")
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--old-rev", default="7458557")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    import engine_flops as EF
    OLD = old_module(args.old_rev)
    out = []
    for mode in args.modes.split(","):
        for batch in map(int, args.batches.split(",")):
            r = measure(OLD, batch, mode, args.t_final, args.rounds)
            out.append(r)
            print(f"{mode:6s} B={batch:4d}  kernel: old {r['kernel_old_Msteps_s']:5.2f}  new {r['kernel_new_Msteps_s']:5.2f}"
                  f" M steps/s ({r['kernel_ratio']:.2f}x)   run: old {r['run_old_Msteps_s']:5.2f}  new "
                  f"{r['run_new_Msteps_s']:5.2f} ({r['run_ratio']:.2f}x)   max rel diff {r['max_rel_diff']:.1e},"
                  f" stopped {r['stopped']}, engaged {r['engaged_share']:.1%}", flush=True)
    sc = get_scenario("paper-fig3-pa1")
    cnt = EF.count(sc.polytope.m, tuple(EF.C.constraint_groups(sc.polytope).rows.shape), 1)
    pk = EF.peak()
    print(f"peak: scalar FMA {pk['scalar']:.2f} GFLOP/s, vectorised FMA {pk['vector']:.2f} GFLOP/s")
    for r in out:
        key = "human" if r["mode"] == "shared" else "auto"
        f, t = cnt[key]
        if key == "human":  # the control law runs on the engaged share of the samples
            f += r["engaged_share"] * (cnt["engaged"][0] - cnt["human"][0])
            t += r["engaged_share"] * (cnt["engaged"][1] - cnt["human"][1])
        for label in ("old", "new"):
            rate = r[f"kernel_{label}_Msteps_s"] * 1e6
            g0, g20 = f * rate / 1e9, (f + 20 * t) * rate / 1e9
            r[f"gflops_{label}"] = (g0, g20)
        print(f"{r['mode']:6s} B={r['batch']:4d}  {f:.0f} flops + {t:.1f} transc./step:  new {r['gflops_new'][0]:.2f} / "
              f"{r['gflops_new'][1]:.2f} GFLOP/s (transc. = 0 / 20 flops) = {r['gflops_new'][0] / pk['scalar']:.2f} / "
              f"{r['gflops_new'][1] / pk['scalar']:.2f} of scalar, {r['gflops_new'][0] / pk['vector']:.2f} / "
              f"{r['gflops_new'][1] / pk['vector']:.2f} of vector peak (old {r['gflops_old'][0]:.2f} / "
              f"{r['gflops_old'][1]:.2f})")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": out, "peak": pk}, indent=1))


if __name__ == "__main__":
    main()
