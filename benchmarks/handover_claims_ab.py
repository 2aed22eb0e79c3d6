"""Run ``usv-verify`` with the hand-over study on its old or its new paths (the A/B switch of ENGINE.md).

    python benchmarks/handover_claims_ab.py old claims --profile standard \
        --only thm3.autonomy-after-handover,thm3.dwell,thm3.handover --json --scheduler serial > old.json
    python benchmarks/handover_claims_ab.py new claims ...same... > new.json

``old``: the continuous holds on ``solve_ivp`` (:func:`usv_verify.sim.compiled_holds.preferred_integrator`) and the
hand-over collection and the sampled holds on the numpy loops (the compiled ones declared unsupported for the
run: a monkeypatch of this script only; the dwell ladder keeps the compiled engine, as before). ``new``: the
defaults. The switch reaches only checks run in this process, hence ``--scheduler serial``. The wall time goes
to stderr.
"""

from __future__ import annotations

import contextlib
import sys
import time

from usv_verify.cli import main
from usv_verify.sim import compiled_sampled, compiled_snapshots
from usv_verify.sim.compiled_holds import preferred_integrator


@contextlib.contextmanager
def _old_paths():
    saved = compiled_sampled.unsupported_reason, compiled_snapshots.unsupported_reason

    def old(*_args):
        return "the old path (benchmarks/handover_claims_ab.py)"
    compiled_sampled.unsupported_reason = compiled_snapshots.unsupported_reason = old
    try:
        with preferred_integrator("solve_ivp"):
            yield
    finally:
        compiled_sampled.unsupported_reason, compiled_snapshots.unsupported_reason = saved


if __name__ == "__main__":
    which, argv = sys.argv[1], sys.argv[2:]
    if which not in ("old", "new"):
        sys.exit("usage: handover_claims_ab.py old|new <usv-verify arguments>")
    t0 = time.perf_counter()
    with _old_paths() if which == "old" else contextlib.nullcontext():
        rc = main(argv)
    print(f"[{which}] {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    sys.exit(rc)
