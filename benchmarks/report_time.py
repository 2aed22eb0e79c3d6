"""Benchmark: the main job, ``usv-verify report``, its wall time and where its CPU goes, by claim family.

Usage::

    python benchmarks/report_time.py                      # standard profile, one run after a warm-up
    python benchmarks/report_time.py --profile quick      # the quick profile
    python benchmarks/report_time.py --no-warm-up --json benchmarks/report_time.json

A warm-up run (``python scripts/compile_kernels.py``: one claim of each kind that reaches a compiled
kernel, serially) comes first unless ``--no-warm-up``: numba's first compile after an install is reported apart by
the command itself and is not the job's time. Then ``usv-verify report --profile P --out DIR`` runs as a
subprocess; the script measures its wall time and the CPU time of the process and all its workers
(``resource.getrusage(RUSAGE_CHILDREN)``, user + system), and reads from the ``results.json`` it wrote
each claim's own time (``claims[*].seconds``: a claim runs in one process, so its time is that process's
time) grouped by the claim's ``family:`` tag. The table's share is of the summed claim time; what is not
in a claim (start-up, the figures, writing the page) is the difference between the CPU time and the sum.

On a shared machine, run it under ``nice`` and read the share, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_report(profile: str, out: Path, extra: list[str]) -> dict:
    cmd = ["usv-verify", "report", "--profile", profile, "--out", str(out), *extra]
    cpu0, t0 = _cpu_children(), time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    if p.returncode != 0:
        sys.exit(f"report failed ({p.returncode}): {p.stderr[-2000:]}")
    return {"command": " ".join(cmd), "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "stdout_tail": p.stdout.strip().splitlines()[-3:]}


def family_shares(results: dict) -> list[dict]:
    """Claim time by ``family:`` tag, largest first."""
    by: dict[str, list[float]] = defaultdict(list)
    for c in results["claims"]:
        fam = next((t.split(":", 1)[1] for t in c.get("tags", []) if t.startswith("family:")), c["id"])
        by[fam].append(float(c.get("seconds") or 0.0))
    total = sum(sum(v) for v in by.values()) or 1.0
    rows = [{"family": f, "claims": len(v), "seconds": round(sum(v), 1), "share": round(sum(v) / total, 3)}
            for f, v in by.items()]
    return sorted(rows, key=lambda r: -r["seconds"])


def table(run: dict, rows: list[dict], limit: int) -> str:
    claim_s = sum(r["seconds"] for r in rows)
    lines = [f"`{run['command']}`: wall {run['wall_s']:.1f} s, CPU {run['cpu_s']:.1f} s "
             f"(claims {claim_s:.1f} s, the rest {max(run['cpu_s'] - claim_s, 0.0):.1f} s)", "",
             "| claim family | claims | claim time (s) | share |", "| --- | --- | --- | --- |"]
    for r in rows[:limit]:
        lines.append(f"| `{r['family']}` | {r['claims']} | {r['seconds']:.1f} | {100 * r['share']:.1f} % |")
    rest = rows[limit:]
    if rest:
        lines.append(f"| {len(rest)} other families | {sum(r['claims'] for r in rest)} | "
                     f"{sum(r['seconds'] for r in rest):.1f} | {100 * sum(r['share'] for r in rest):.1f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="standard", choices=("quick", "ci", "standard", "thorough"))
    ap.add_argument("--no-warm-up", action="store_true", help="skip the warm-up run (first compile)")
    ap.add_argument("--top", type=int, default=12, help="families shown one by one (default 12)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--scheduler", default=None, help="passed to the report (default: its own)")
    ap.add_argument("--out", type=Path, default=None, help="keep the report here (default: a temporary folder)")
    args = ap.parse_args(argv)
    if not args.no_warm_up:
        subprocess.run([sys.executable, str(Path(__file__).resolve().parents[1] / "scripts" / "compile_kernels.py")],
                       capture_output=True, text=True, check=True)
    extra = ["--scheduler", args.scheduler] if args.scheduler else []
    with tempfile.TemporaryDirectory() as d:
        out = args.out if args.out is not None else Path(d) / "out"
        run = run_report(args.profile, out, extra)
        results = json.loads((out / "results.json").read_text())
    rows = family_shares(results)
    run.update(machine=f"{os.cpu_count()} cores", profile=args.profile, n_claims=len(results["claims"]))
    print(table(run, rows, args.top))
    if args.json:
        args.json.write_text(json.dumps({"run": run, "families": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
