"""Benchmark: the batched simulator against per-trajectory solve_ivp and python-control loops.

Usage::

    python benchmarks/compare_baselines.py [--batch 1000] [--t-final 30] [--loop-subset 16]
                                           [--accuracy-subset 3] [--repeat 3] [--quick] [--out FILE]

All methods integrate the SAME closed-loop scenarios: ``paper-fig3-pa1`` in
autonomy mode with the random initial offsets of ``bench_sweep.build`` (the
joystick levels it draws are unused in autonomy mode).

1. **batched** -- ``usv_verify.sim.simulator.simulate(problem, "auto", SimOptions(t_final, keep_series=False))``:
   all B scenarios at once, fixed-step RK4 at dt = 2.5 ms, the controller
   sampled every step with zero-order hold and its own states advanced by
   explicit Euler (a sampled-data model of the vessel's computer).
2. **solve_ivp loop** -- one ``scipy.integrate.solve_ivp(..., method="RK45")``
   per scenario of the *continuous-time* closed loop: 21 states (eta, V,
   alpha_c, kappa_hat, Mhat), the controller ``FtppcDesign.output`` evaluated
   inside the right-hand side, engaged at t = 0 exactly as the simulator does.
3. **python-control loop** -- the same right-hand side wrapped in
   ``control.nlsys(..., states=21, inputs=0)`` and simulated per scenario with
   ``control.input_output_response(..., solve_ivp_method="RK45")``.
4. **accuracy** -- a DOP853 reference (rtol 1e-10, atol 1e-12) of the
   continuous closed loop on a few scenarios; every method's position error
   against it (max over a 0.1 s grid, and at t_final). The RK45 tolerance of
   2 and 3 is the loosest of a sweep that succeeds on every accuracy scenario
   with an error no larger than the batched simulator's ("matched"; see the
   README for what that does and does not mean).

Timing: the batched simulator runs the full batch (median of ``--repeat``);
the loops run on a subset of scenarios (those the batched run completes:
the continuous loop is not defined after a barrier breach) and their
per-scenario cost is extrapolated to 1,000 x 30 s, labelled as such. The
batched repeats and the loop chunks are interleaved so that machine noise hits
all methods alike; the ratios come from one run. Everything is single-process.

``--quick`` shrinks everything (B = 100, 5 s, small subsets) for a smoke run.
Writes ``benchmarks/results.json`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sweep import build  # noqa: E402  (the scenarios of bench_sweep, same seed)

import control  # noqa: E402
import scipy  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from usv_verify.sim.continuous import ClosedLoop  # noqa: E402  (the 21-state continuous loop, written once)
from usv_verify.sim.simulator import SimOptions, Status, simulate  # noqa: E402

TARGET_BATCH, TARGET_T = 1000, 30.0  # the workload: 1,000 scenarios x 30 s
TARGET_VS_IVP, TARGET_VS_CONTROL = 50.0, 100.0  # required throughput ratios
REF_TOL = dict(rtol=1e-10, atol=1e-12)
ATOL_PER_RTOL = 1e-3  # atol = 1e-3 rtol in the RK45 sweep (states: m, m/s, 1e-2-scale Mhat)
RTOL_SWEEP = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4, 1e-5, 1e-6)
GRID_DT = 0.1  # s, output grid of the accuracy comparison


# --- the continuous closed loop ---------------------------------------------------------


def subproblem(problem, rows):
    rows = list(rows)
    return replace(
        problem,
        reference=problem.reference.take(rows) if problem.reference.batch > 1 else problem.reference,
        joystick=problem.joystick.take(rows) if problem.joystick.batch > 1 else problem.joystick,
        eta0=problem.eta0[rows], V0=problem.V0[rows], names=tuple(problem.names[i] for i in rows),
    )


def run_ivp(loop: ClosedLoop, t_final, t_eval, method, rtol, atol):
    """One solve_ivp of the closed loop: ``(ok, wall s, nfev, eta (3, N) at t_eval)``."""
    loop.invalid = 0
    t0 = time.perf_counter()
    sol = solve_ivp(loop.rhs, (0.0, t_final), loop.y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
    wall = time.perf_counter() - t0
    loop.last_status = int(sol.status)
    ok = sol.status == 0 and loop.invalid == 0 and sol.y.shape[1] == len(t_eval)
    return ok, wall, int(sol.nfev), sol.y[:3] if ok else None


def run_control(loop: ClosedLoop, t_final, T, rtol, atol):
    """One python-control simulation of the same closed loop (system built per scenario, as a user would)."""
    loop.invalid = 0
    nfev = [0]

    def updfcn(t, x, u, params):
        nfev[0] += 1
        return loop.rhs(t, x)

    t0 = time.perf_counter()
    sysc = control.nlsys(updfcn, lambda t, x, u, params: x[:3], states=21, inputs=0, outputs=3,
                         name="usv_closed_loop")
    try:
        resp = control.input_output_response(sysc, T, U=0, X0=loop.y0, solve_ivp_method="RK45",
                                             solve_ivp_kwargs=dict(rtol=rtol, atol=atol))
        y, ok = np.asarray(resp.outputs), True
    except RuntimeError:  # solve_ivp failed
        y, ok = None, False
    wall = time.perf_counter() - t0
    ok = ok and loop.invalid == 0 and y.shape[1] == len(T)
    return ok, wall, nfev[0], y if ok else None


# --- measurements -----------------------------------------------------------------------


def grid(t_final):
    n = int(round(t_final / GRID_DT))
    return np.linspace(0.0, n * GRID_DT, n + 1)


def pos_err(eta_a, eta_b):
    """``||(x, y)_a - (x, y)_b||`` per grid point (m); inputs (3, N)."""
    return np.hypot(eta_a[0] - eta_b[0], eta_a[1] - eta_b[1])


def err_stats(errs):
    """Max over scenarios of (max over the trajectory, value at t_final), in m."""
    return {"max_over_trajectory_m": float(max(e.max() for e in errs)),
            "at_t_final_m": float(max(e[-1] for e in errs))}


def batched_series(problem, rows, t_final, dt, every):
    sub = subproblem(problem, rows)
    rec = int(round(GRID_DT / (dt * every)))
    t0 = time.perf_counter()
    r = simulate(sub, "auto", SimOptions(t_final=t_final, dt=dt, control_every=every, keep_series=True,
                                         record_every=rec))
    wall = time.perf_counter() - t0
    if not np.allclose(r.series.t, grid(t_final)):
        raise RuntimeError("batched series does not land on the accuracy grid")
    return r, [r.series.eta[:, j, :].T for j in range(len(rows))], wall


def accuracy(problem, acc_rows, loop_rows, t_final, quick, log):
    """Reference, batched errors, the RK45 tolerance sweep, python-control at the chosen tolerance."""
    tg = grid(t_final)
    out = {"scenarios": [problem.names[i] for i in acc_rows], "grid_s": GRID_DT,
           "metric": "||(x, y) - (x, y)_ref|| in m; max over the accuracy scenarios of the max over the "
                     "0.1 s grid / of the value at t_final",
           "reference": {"method": "DOP853", **REF_TOL}}
    loops = [ClosedLoop(problem, i) for i in acc_rows]
    refs, ref_walls, ref_nfev = [], [], []
    for lp in loops:
        ok, wall, nfev, y = run_ivp(lp, t_final, tg, "DOP853", **REF_TOL)
        if not ok:
            raise RuntimeError(f"the DOP853 reference failed on {lp}")
        refs.append(y)
        ref_walls.append(wall)
        ref_nfev.append(nfev)
    out["reference"].update(wall_s_per_scenario=statistics.median(ref_walls), nfev=ref_nfev)
    # the reference's own error: a 100x looser DOP853 on the first scenario
    ok, _, _, y = run_ivp(loops[0], t_final, tg, "DOP853", rtol=1e-8, atol=1e-10)
    out["reference"]["self_check_vs_rtol1e-8_m"] = float(pos_err(y, refs[0]).max()) if ok else None
    log(f"  reference DOP853: {statistics.median(ref_walls):.1f} s/scenario, nfev {ref_nfev}")

    configs = [("batched dt=2.5ms (default)", 0.0025, 1)]
    if not quick:
        configs += [("batched dt=0.5ms, controller every 2.5ms", 0.0005, 5),
                    ("batched dt=0.5ms, controller every step", 0.0005, 1)]
    out["batched"] = []
    for label, dt, every in configs:
        r, etas, _ = batched_series(problem, acc_rows, t_final, dt, every)
        if any(s is not Status.OK for s in r.status):
            raise RuntimeError(f"{label}: an accuracy scenario did not complete: {r.messages}")
        errs = [pos_err(e, ref) for e, ref in zip(etas, refs)]
        fin = [float(np.hypot(*(r.summary.final_eta[j, :2] - refs[j][:2, -1]))) for j in range(len(acc_rows))]
        st = err_stats(errs)
        st["at_t_final_m"] = max(fin)  # from the final state itself (equal to the last grid point)
        out["batched"].append({"label": label, "dt_s": dt, "control_period_s": dt * every, **st,
                               "t_of_max_error_s": float(tg[np.argmax(errs[int(np.argmax([e.max() for e in errs]))])])})
        log(f"  {label}: max err {st['max_over_trajectory_m']:.3g} m, at t_final {st['at_t_final_m']:.3g} m")
    target = out["batched"][0]["max_over_trajectory_m"]

    sweep, chosen, rejected = [], None, []
    others = [ClosedLoop(problem, i) for i in loop_rows if i not in acc_rows]
    for rtol in RTOL_SWEEP:
        atol = rtol * ATOL_PER_RTOL
        res, invalid, status = [], [], []
        for lp in loops:
            res.append(run_ivp(lp, t_final, tg, "RK45", rtol, atol))
            invalid.append(lp.invalid)
            status.append(lp.last_status)
        ok = all(r_[0] for r_ in res)
        row = {"rtol": rtol, "atol": atol, "all_ok": ok, "nfev": [r_[2] for r_ in res],
               "invalid_rhs_evaluations": invalid, "solve_ivp_status": status,
               "wall_s_per_scenario": statistics.median(r_[1] for r_ in res)}
        if ok:
            row.update(err_stats([pos_err(r_[3], ref) for r_, ref in zip(res, refs)]))
        sweep.append(row)
        log(f"  RK45 rtol={rtol:g}: ok={ok} nfev~{int(np.median(row['nfev']))} invalid evals {invalid} "
            + (f"max err {row['max_over_trajectory_m']:.3g} m, at t_final {row['at_t_final_m']:.3g} m" if ok else ""))
        if chosen is None and ok and row["max_over_trajectory_m"] <= target:
            # it matches on the accuracy scenarios: it must also run every timed scenario without failing
            bad = [lp for lp in others if not run_ivp(lp, t_final, tg, "RK45", rtol, atol)[0]]
            if bad:
                rejected.append({"rtol": rtol, "failed_on_loop_scenarios": len(bad)})
                log(f"    rejected: fails on {len(bad)} of the {len(others)} other timed scenarios")
            else:
                chosen = row
                if quick:
                    break  # tighter tolerances are only informative
    out["rk45_sweep"] = sweep
    if chosen is None:
        raise RuntimeError("no RK45 tolerance of the sweep reaches the batched simulator's accuracy on every scenario")
    out["chosen_tolerance"] = {
        "rtol": chosen["rtol"], "atol": chosen["atol"],
        "rule": "loosest rtol of the sweep (atol = 1e-3 rtol) that succeeds on every accuracy scenario without an "
                "invalid controller evaluation, whose max error is <= the batched simulator's (dt = 2.5 ms), and "
                "that also completes every timed loop scenario",
        "looser_failed_on_accuracy_scenarios": [r_["rtol"] for r_ in sweep
                                                if r_["rtol"] > chosen["rtol"] and not r_["all_ok"]],
        "rejected_failing_on_timed_scenarios": rejected,
        "error_ratio_batched_over_rk45": target / chosen["max_over_trajectory_m"],
    }
    res = [run_control(lp, t_final, tg, chosen["rtol"], chosen["atol"]) for lp in loops]
    if all(r_[0] for r_ in res):
        out["python_control"] = {"rtol": chosen["rtol"], "atol": chosen["atol"],
                                 **err_stats([pos_err(r_[3], ref) for r_, ref in zip(res, refs)])}
    else:
        out["python_control"] = {"rtol": chosen["rtol"], "atol": chosen["atol"], "failed": True}
    return out, chosen["rtol"], chosen["atol"]


def time_batched(problem, t_final, engine="compiled", workers=1):
    opts = SimOptions(t_final=t_final, keep_series=False, engine=engine)
    t0 = time.perf_counter()
    if workers > 1:  # the batch split over a process pool (pool start-up included)
        from usv_verify.sim.executor import simulate_split
        r = simulate_split(problem, "auto", opts, workers=workers)
    else:
        r = simulate(problem, "auto", opts)
    return time.perf_counter() - t0, r


def warm_up():
    """Load (or compile) the compiled kernel before anything is timed; returns the seconds it took."""
    t0 = time.perf_counter()
    simulate(build(2), "auto", SimOptions(t_final=0.05, keep_series=False, engine="compiled"))
    return time.perf_counter() - t0


def scaling(batches, horizons, horizon_batch, short_t, repeat, log):
    """Wall time per scenario-second of the batched simulator (both engines) against B and the horizon."""
    rows = []
    for B, T in [(b, short_t) for b in batches] + [(horizon_batch, t) for t in horizons]:
        if any(r["batch"] == B and r["t_final_s"] == T for r in rows):
            continue
        problem = build(B)
        walls = {e: [] for e in ("compiled", "numpy")}
        for _ in range(repeat):  # interleaved, so both see the same machine load
            for e in walls:
                walls[e].append(time_batched(problem, T, e)[0])
        for e, ws in walls.items():
            w = statistics.median(ws)
            rows.append({"engine": e, "batch": B, "t_final_s": T, "wall_s": w, "repeats": repeat,
                         "us_per_scenario_second": 1e6 * w / (B * T),
                         "us_per_step": 1e6 * w / SimOptions(t_final=T).n_steps})
            log(f"  {e:8s} B={B:5d} T={T:5g} s: {w:7.3f} s  {rows[-1]['us_per_scenario_second']:9.1f} "
                f"us per scenario-second")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=None, help="batched-simulator batch (default 1000; quick 100)")
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 30; quick 5)")
    ap.add_argument("--loop-subset", type=int, default=None, help="scenarios timed in the loops (default 16; quick 3)")
    ap.add_argument("--accuracy-subset", type=int, default=None, help="scenarios with a reference (default 3; quick 1)")
    ap.add_argument("--repeat", type=int, default=None, help="batched repeats, median (default 3; quick 2)")
    ap.add_argument("--quick", action="store_true", help="everything small: a smoke run under a minute")
    ap.add_argument("--no-scaling", action="store_true", help="skip the batch-size / horizon table")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results.json"))
    args = ap.parse_args(argv)
    q = args.quick
    B = args.batch or (100 if q else TARGET_BATCH)
    T = args.t_final or (5.0 if q else TARGET_T)
    n_loop = args.loop_subset or (3 if q else 16)
    n_acc = args.accuracy_subset or (1 if q else 3)
    reps = args.repeat or (2 if q else 3)
    if min(B, n_loop, n_acc, reps) < 1 or not (T > 0 and math.isfinite(T)):
        ap.error("--batch, --loop-subset, --accuracy-subset, --repeat must be >= 1 and --t-final > 0")
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    t_start = time.perf_counter()
    problem = build(B)
    log(f"scenarios: paper-fig3-pa1, autonomy mode, bench_sweep.build({B}) offsets; horizon {T:g} s; "
        f"{'quick' if q else 'full'} run")

    # -- 1. statuses from a first batched run (also the first timed repeat)
    compile_s = warm_up()
    log(f"compiled kernel ready in {compile_s:.2f} s (numba: compiled, or loaded from its cache)")
    wall0, res0 = time_batched(problem, T)
    numpy_wall0, res_np = time_batched(problem, T, "numpy")
    if [s.value for s in res_np.status] != [s.value for s in res0.status]:
        raise SystemExit("the numpy and compiled engines disagree on the statuses of the timed batch")
    engine_gap = float(np.nanmax(np.abs(res_np.summary.final_eta - res0.summary.final_eta)))
    ok_rows = [i for i, s in enumerate(res0.status) if s is Status.OK]
    statuses = {s.value: sum(1 for x in res0.status if x is s) for s in Status if any(x is s for x in res0.status)}
    if len(ok_rows) < max(n_loop, n_acc):
        raise SystemExit(f"only {len(ok_rows)} scenarios complete in the batched run; need {max(n_loop, n_acc)}")
    loop_rows = ok_rows[:n_loop]
    acc_rows = loop_rows[:n_acc]
    log(f"batched run 1: {wall0:.2f} s; statuses {statuses}")

    # -- 2. accuracy and the matched tolerance
    log("accuracy (continuous closed loop, DOP853 reference):")
    acc, rtol, atol = accuracy(problem, acc_rows, loop_rows, T, q, log)
    log(f"  -> RK45 tolerance for the loops: rtol={rtol:g}, atol={atol:g}")

    # -- 3. timing: batched repeats interleaved with chunks of the loops
    tg = grid(T)
    batched_walls = [wall0]
    numpy_walls = [numpy_wall0]
    two_walls = [time_batched(problem, T, workers=2)[0]]
    ivp, ctl, ivp_default, ctl_default = [], [], [], []
    chunks = [c.tolist() for c in np.array_split(np.array(loop_rows), reps) if len(c)]
    default_tol = (rtol, atol) == (1e-3, 1e-6)
    for k, chunk in enumerate(chunks):
        for i in chunk:
            lp = ClosedLoop(problem, i)
            ivp.append(run_ivp(lp, T, tg, "RK45", rtol, atol)[:3])
            ctl.append(run_control(lp, T, tg, rtol, atol)[:3])
            if not default_tol:
                ivp_default.append(run_ivp(lp, T, tg, "RK45", 1e-3, 1e-6)[:3])
                ctl_default.append(run_control(lp, T, tg, 1e-3, 1e-6)[:3])
        log(f"loop chunk {k + 1}/{len(chunks)}: {len(chunk)} scenarios")
        if k + 1 < reps:
            batched_walls.append(time_batched(problem, T)[0])
            numpy_walls.append(time_batched(problem, T, "numpy")[0])
            two_walls.append(time_batched(problem, T, workers=2)[0])
            log(f"batched run {len(batched_walls)}: compiled {batched_walls[-1]:.2f} s, numpy {numpy_walls[-1]:.2f} s, "
                f"compiled on 2 processes {two_walls[-1]:.2f} s")
    while len(batched_walls) < reps:
        batched_walls.append(time_batched(problem, T)[0])
        numpy_walls.append(time_batched(problem, T, "numpy")[0])
        two_walls.append(time_batched(problem, T, workers=2)[0])

    def loop_summary(runs, label, tol):
        walls = [w for _, w, _ in runs]
        per = sum(walls) / len(walls)  # mean wall per scenario of horizon T
        return {"label": label, "rtol": tol[0], "atol": tol[1], "scenarios": len(runs),
                "failed_runs": sum(1 for ok, _, _ in runs if not ok),
                "wall_s_per_scenario_mean": per, "wall_s_per_scenario_median": statistics.median(walls),
                "wall_s_per_scenario_min": min(walls), "wall_s_per_scenario_max": max(walls),
                "nfev_median": int(statistics.median(n for _, _, n in runs)),
                "us_per_scenario_second": 1e6 * per / T,
                "extrapolated_s_for_1000x30s": per / T * TARGET_BATCH * TARGET_T}

    bw = statistics.median(batched_walls)
    nw = statistics.median(numpy_walls)
    batched = {"label": "batched simulate, compiled engine (default)", "batch": B, "t_final_s": T,
               "walls_s": batched_walls, "wall_s_median": bw, "us_per_scenario_second": 1e6 * bw / (B * T),
               "s_for_1000x30s": bw / (B * T) * TARGET_BATCH * TARGET_T,
               "s_for_1000x30s_is_measured": B == TARGET_BATCH and T == TARGET_T, "statuses": statuses,
               "compile_or_cache_load_s": compile_s,
               "max_final_position_gap_to_numpy_engine_m": engine_gap}
    batched_numpy = {"label": "batched simulate, numpy engine (reference)", "batch": B, "t_final_s": T,
                     "walls_s": numpy_walls, "wall_s_median": nw, "us_per_scenario_second": 1e6 * nw / (B * T),
                     "s_for_1000x30s": nw / (B * T) * TARGET_BATCH * TARGET_T,
                     "speedup_compiled": nw / bw}
    tw = statistics.median(two_walls)
    batched_two = {"label": "batched simulate, compiled, 2 processes (both cores)", "batch": B, "t_final_s": T,
                   "walls_s": two_walls, "wall_s_median": tw, "us_per_scenario_second": 1e6 * tw / (B * T),
                   "s_for_1000x30s": tw / (B * T) * TARGET_BATCH * TARGET_T}
    loops = [loop_summary(ivp, "solve_ivp RK45 loop", (rtol, atol)),
             loop_summary(ctl, "python-control input_output_response RK45 loop", (rtol, atol))]
    if ivp_default:
        loops.append(loop_summary(ivp_default, "solve_ivp RK45 loop, scipy default tolerances", (1e-3, 1e-6)))
        loops.append(loop_summary(ctl_default, "python-control RK45 loop, default tolerances", (1e-3, 1e-6)))
    for L in loops:
        L["speedup_batched"] = L["extrapolated_s_for_1000x30s"] / batched["s_for_1000x30s"]
        L["speedup_batched_numpy_engine"] = L["extrapolated_s_for_1000x30s"] / batched_numpy["s_for_1000x30s"]
        L["speedup_batched_two_processes"] = L["extrapolated_s_for_1000x30s"] / batched_two["s_for_1000x30s"]
    targets = {
        "batched_vs_solve_ivp": {"required": TARGET_VS_IVP, "measured": loops[0]["speedup_batched"],
                                 "measured_two_processes": loops[0]["speedup_batched_two_processes"],
                                 "met": loops[0]["speedup_batched"] >= TARGET_VS_IVP},
        "batched_vs_python_control": {"required": TARGET_VS_CONTROL, "measured": loops[1]["speedup_batched"],
                                      "measured_two_processes": loops[1]["speedup_batched_two_processes"],
                                      "met": loops[1]["speedup_batched"] >= TARGET_VS_CONTROL},
    }

    # -- 4. scaling of the batched simulator
    scale = None
    if not args.no_scaling:
        log("batched cost against batch size and horizon:")
        if q:
            scale = scaling((1, 10, 100), (1.0, 3.0), 10, 1.0, 1, log)
        else:
            scale = scaling((1, 10, 100, 1000), (3.0, 10.0, 30.0), 100, 3.0, 3, log)

    # -- report
    meas = "measured" if batched["s_for_1000x30s_is_measured"] else "extrapolated"
    print()
    print(f"Throughput, 1,000 scenarios x 30 s (batched: {meas} on B={B} x {T:g} s, median of {len(batched_walls)}; "
          f"loops: EXTRAPOLATED from {len(loop_rows)} scenarios x {T:g} s)")
    hdr = f"{'method':52s} {'tol (rtol/atol)':>16s} {'nfev/scn':>9s} {'s/scenario':>11s} {'us/scn-s':>9s} " \
          f"{'s for 1000x30s':>15s} {'batched x':>9s}"
    print(hdr)
    print("-" * len(hdr))
    print(f"{batched['label']:52s} {'fixed step':>16s} {'':>9s} {bw / B:11.4f} "
          f"{batched['us_per_scenario_second']:9.1f} {batched['s_for_1000x30s']:15.1f} {1.0:9.1f}")
    print(f"{batched_numpy['label']:52s} {'fixed step':>16s} {'':>9s} {nw / B:11.4f} "
          f"{batched_numpy['us_per_scenario_second']:9.1f} {batched_numpy['s_for_1000x30s']:15.1f} "
          f"{bw / nw:9.2f}")
    print(f"{batched_two['label']:52s} {'fixed step':>16s} {'':>9s} {tw / B:11.4f} "
          f"{batched_two['us_per_scenario_second']:9.1f} {batched_two['s_for_1000x30s']:15.1f} "
          f"{bw / tw:9.2f}")
    for L in loops:
        print(f"{L['label']:52s} {L['rtol']:>7g}/{L['atol']:<8g} {L['nfev_median']:9d} "
              f"{L['wall_s_per_scenario_mean']:11.3f} {L['us_per_scenario_second']:9.1f} "
              f"{L['extrapolated_s_for_1000x30s']:15.1f} {L['speedup_batched']:9.1f}"
              + (f"  [{L['failed_runs']} failed]" if L["failed_runs"] else ""))
    print()
    for name, t in targets.items():
        print(f"target {name}: >= {t['required']:g}x, measured {t['measured']:.1f}x on one process -> "
              f"{'MET' if t['met'] else 'NOT MET'}; {t['measured_two_processes']:.1f}x on both cores"
              + ("" if not q else " (quick run: not the target workload)"))
    print()
    print(f"Accuracy against DOP853 (rtol 1e-10, atol 1e-12) of the continuous closed loop, "
          f"{len(acc_rows)} scenarios x {T:g} s; position error ||(x, y) - ref|| (m):")
    print(f"{'method':52s} {'max over trajectory':>20s} {'at t_final':>12s}")
    for b in acc["batched"]:
        print(f"{b['label']:52s} {b['max_over_trajectory_m']:20.3g} {b['at_t_final_m']:12.3g}")
    for r_ in acc["rk45_sweep"]:
        if r_["all_ok"]:
            tag = " <- loops" if r_["rtol"] == rtol else ""
            print(f"{'solve_ivp RK45 rtol=%g atol=%g' % (r_['rtol'], r_['atol']):52s} "
                  f"{r_['max_over_trajectory_m']:20.3g} {r_['at_t_final_m']:12.3g}{tag}")
        else:
            print(f"{'solve_ivp RK45 rtol=%g atol=%g' % (r_['rtol'], r_['atol']):52s} "
                  f"{'failed':>20s}  (RHS evaluations outside the funnel/barrier per scenario: "
                  f"{r_['invalid_rhs_evaluations']}; solve_ivp status {r_['solve_ivp_status']})")
    pc = acc["python_control"]
    if not pc.get("failed"):
        print(f"{'python-control RK45 rtol=%g atol=%g' % (pc['rtol'], pc['atol']):52s} "
              f"{pc['max_over_trajectory_m']:20.3g} {pc['at_t_final_m']:12.3g}")
    sc = acc["reference"].get("self_check_vs_rtol1e-8_m")
    print(f"reference self-check (DOP853 rtol 1e-8 vs 1e-10): {sc:.2g} m" if sc is not None else "")
    print("Note: the batched simulator is a sampled-data model (controller sampled and held every 2.5 ms, its "
          "states advanced by Euler); its error against the continuous loop is the sampling effect, not RK4 "
          "truncation" + (" (compare the dt = 0.5 ms rows)." if len(acc["batched"]) > 1 else "."))
    if scale:
        print()
        print("Batched simulator cost (single process):")
        print(f"{'engine':>8s} {'B':>6s} {'T (s)':>6s} {'wall (s)':>9s} {'us/scenario-s':>14s} {'us/step':>9s}")
        for r_ in scale:
            print(f"{r_['engine']:>8s} {r_['batch']:6d} {r_['t_final_s']:6g} {r_['wall_s']:9.3f} "
                  f"{r_['us_per_scenario_second']:14.1f} {r_['us_per_step']:9.0f}")

    results = {
        "schema": "usv-verify.compare-baselines/2",
        "command": " ".join(["python benchmarks/compare_baselines.py", *(sys.argv[1:] if argv is None else argv)]),
        "quick": q,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
                    "scipy": scipy.__version__, "control": control.__version__, "platform": platform.platform()},
        "workload": {"scenario": "paper-fig3-pa1", "mode": "auto", "builder": "benchmarks/bench_sweep.py::build",
                     "batch": B, "t_final_s": T, "loop_scenarios": [problem.names[i] for i in loop_rows],
                     "accuracy_scenarios": acc["scenarios"]},
        "batched": batched,
        "batched_numpy": batched_numpy,
        "batched_two_processes": batched_two,
        "loops": loops,
        "targets": targets,
        "accuracy": acc,
        "scaling": scale,
        "total_wall_s": time.perf_counter() - t_start,
    }
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"\nwrote {args.out} (total {results['total_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
