"""The hand-over study's three parts, old path against new, on the same inputs, interleaved round by round.

    nice -n 10 python benchmarks/handover_holds.py --profile standard --sets paper-fig3-pa1 --rounds 3
    nice -n 10 python benchmarks/handover_holds.py --parts collection,sampled --rounds 3

``collection``: :func:`collect_handovers` on the numpy ``_SnapshotLoop`` (``preferred_engine("numpy")``) against
the compiled loop; the states must be the same. ``sampled``: :func:`hold_sampled` of all the rows of a reading,
and of its first three at the halved step, ``engine="numpy"`` against the compiled loop; the outcomes must be the
same. ``continuous`` (below):

For each set and reading, the holds the hand-over claims integrate in continuous time (the unperturbed
states of ``_continuous_order`` up to the budget's ``continuous``, then the decisive ones up to
``MAX_CONFIRM``) are run on both integrators, interleaved round by round (old, new, old, new, ...), and
the medians are compared per hold; the outcomes must agree (status, message, exit, faces; margins to
1e-5 m). The first compiled call of the process is not timed (numba's cache loads there). Prints one
line per hold and the totals; ``--json FILE`` writes them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from usv_verify.analyses import handover as H
from usv_verify.claims import handover_claims as HC
from usv_verify.model.handover_readings import PAPER_HANDOVER, READINGS
from usv_verify.profiles import get_budget
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.sim.compiled import preferred_engine


def _timed(rounds, **calls):
    times, outs = {k: [] for k in calls}, {}
    for _ in range(rounds):
        for k, f in calls.items():
            t0 = time.perf_counter()
            outs[k] = f()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}, outs


def _same_states(a, b) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if (x.source, x.index) != (y.source, y.index) or not np.allclose(
                np.concatenate([x.eta, x.V, *map(np.ravel, x.before.values()), *map(np.ravel, x.after.values())]),
                np.concatenate([y.eta, y.V, *map(np.ravel, y.before.values()), *map(np.ravel, y.after.values())]),
                rtol=1e-9, atol=1e-12):
            return False
    return True


def _same_outcomes(a, b) -> bool:
    for x, y in zip(a, b):
        dx, dy = x.to_json(), y.to_json()
        for k in dx:
            u, v = dx[k], dy[k]
            if isinstance(u, (float, list)) and v is not None and u is not None:
                if not np.allclose(u, v, rtol=1e-9, atol=1e-12, equal_nan=True):
                    return False
            elif u != v:
                return False
    return True


def other_parts(sc, an, hb, readings, rounds, parts) -> list[dict]:
    rows = []
    if "collection" in parts:
        fams = HC.search_families(min(HC.HANDOVER_HORIZON, float(sc.t_final)))

        def old():
            with preferred_engine("numpy"):
                return H.collect_handovers(sc, fams, hb.samples, hb.seed)
        H.collect_handovers(sc, fams, hb.samples, hb.seed)  # warm
        t, o = _timed(rounds, old=old, new=lambda: H.collect_handovers(sc, fams, hb.samples, hb.seed))
        ok = _same_states(o["old"].states, o["new"].states)
        rows.append({"part": "collection", "old_s": t["old"], "new_s": t["new"], "agree": ok})
        print(f"  collection ({len(o['new'].states)} states): numpy {t['old']:.2f} s, compiled {t['new']:.4f} s, "
              f"x{t['old'] / t['new']:.0f}, same states: {ok}", flush=True)
    if "sampled" in parts:
        for rd in readings:
            design, cst, tg = H.engage_under(sc, rd, an.rows, an.limits)
            for refine, idx in ((1, list(range(len(an.rows)))), (2, [0, 1, 2])):
                st, cs = [an.rows[i] for i in idx], [cst[i] for i in idx]
                tgi = None if tg is None else tg[idx]

                def run(engine, st=st, cs=cs, tgi=tgi, refine=refine):
                    return H.hold_sampled(sc, rd, st, cs, tgi, hb.hold, refine=refine, design=design, engine=engine)[0]
                run(None)  # warm
                t, o = _timed(rounds, old=lambda: run("numpy"), new=lambda: run(None))
                ok = _same_outcomes(o["old"], o["new"])
                rows.append({"part": f"sampled/{rd.name}/refine{refine}", "old_s": t["old"], "new_s": t["new"],
                             "agree": ok, "rows": len(idx)})
                print(f"  sampled {rd.name:22s} x{refine} ({len(idx):3d} rows): numpy {t['old']:.3f} s, compiled "
                      f"{t['new']:.4f} s, x{t['old'] / t['new']:.0f}, same outcomes: {ok}", flush=True)
    return rows


def _rows(an, reading) -> list[int]:
    rr = an.run(reading)
    outs = rr.outcomes
    rows = HC._continuous_order(outs, an.n_sel)[: an.hb.continuous]
    for i in HC._decisive_order(an, outs)[: HC.MAX_CONFIRM]:
        if i not in rows:
            rows.append(i)
    return rows


def _agree(a, b) -> bool:
    return (a.status == b.status and a.message.split(" (smallest")[0] == b.message.split(" (smallest")[0]
            and a.exits == b.exits and a.exit_face == b.exit_face and a.face_min == b.face_min
            and abs(a.min_margin - b.min_margin) <= 1e-5)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="standard")
    ap.add_argument("--sets", default=",".join(PAPER_SCENARIOS))
    ap.add_argument("--readings", default=",".join(["paper", *READINGS]))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--parts", default="continuous,collection,sampled")
    args = ap.parse_args()
    parts = args.parts.split(",")
    hb = H.handover_budget(get_budget(args.profile))
    readings = [PAPER_HANDOVER if r == "paper" else READINGS[r] for r in args.readings.split(",")]
    rows_out, tot_old, tot_new, all_agree = [], 0.0, 0.0, True
    for name in args.sets.split(","):
        sc = PAPER_SCENARIOS[name]
        t0 = time.perf_counter()
        an = HC._Analysis(sc, hb)
        print(f"{name}: {len(an.rows)} holds collected in {time.perf_counter() - t0:.1f} s", flush=True)
        others = other_parts(sc, an, hb, readings, args.rounds, parts)
        all_agree &= all(r["agree"] for r in others)
        rows_out += [dict(r, set=name) for r in others]
        for rd in readings if "continuous" in parts else ():
            rr = an.run(rd)
            for i in _rows(an, rd):
                tg = None if rr.targets is None else rr.targets[i]
                call = lambda which: H.hold_continuous(sc, rd, an.rows[i], rr.cstates[i], tg, hb.hold,  # noqa: E731
                                                       design=rr.design, integrator=which)
                call("compiled")  # warm: numba's cache loads on the first call
                times = {"solve_ivp": [], "compiled": []}
                outs = {}
                for _ in range(args.rounds):
                    for which in ("solve_ivp", "compiled"):
                        t1 = time.perf_counter()
                        outs[which] = call(which)
                        times[which].append(time.perf_counter() - t1)
                old, new = statistics.median(times["solve_ivp"]), statistics.median(times["compiled"])
                ok = _agree(outs["solve_ivp"], outs["compiled"])
                all_agree &= ok
                tot_old += old
                tot_new += new
                a = outs["solve_ivp"]
                row = {"set": name, "reading": rd.name, "row": i, "old_s": old, "new_s": new, "ratio": old / new,
                       "agree": ok, "status": a.status.value, "message": a.message, "nfev_old": a.nfev,
                       "nfev_new": outs["compiled"].nfev}
                rows_out.append(row)
                print(f"  {rd.name:22s} row {i:3d}: solve_ivp {old:7.3f} s, compiled {new:7.4f} s, x{old / new:7.1f}"
                      f"  agree={ok}  {a.status.value}: {a.message}", flush=True)
    print(f"continuous, total over {sum('reading' in r for r in rows_out)} holds: solve_ivp {tot_old:.2f} s, "
          f"compiled {tot_new:.3f} s, x{tot_old / max(tot_new, 1e-12):.1f}; everything agrees: {all_agree}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"profile": args.profile, "rounds": args.rounds, "holds": rows_out, "total_old_s": tot_old,
                       "total_new_s": tot_new, "agree": all_agree}, f, indent=1)


if __name__ == "__main__":
    main()
