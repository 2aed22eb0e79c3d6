"""Compile every numba kernel of the package once, in this process, so that later runs load them from disk.

    python scripts/compile_kernels.py          # prints how long it took

The kernels compile on their first call and numba keeps them on disk (beside the sources, in
``__pycache__``); a run whose cache is cold compiles each kernel in each worker process that needs it,
both workers at once. This runs, serially and at the quick profile, one claim of each kind that reaches a
kernel: the discrete-time engine in shared and autonomy mode (an invariance campaign), the hand-over
collection, the sampled and continuous holds (the hand-over study, the saturated reading included), the
dwell ladder and the continuous-time loop of Theorem 1. ``.ci/run`` calls it before the tests and
``benchmarks/report_time.py`` before it times the report.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time

#: one claim per kernel family (prefixes for ``usv-verify claims --only``)
CLAIMS = ("thm3.invariance/P_a1", "thm3.autonomy-after-handover/P_a1",
          "thm3.autonomy-after-handover.saturated-antiwindup/P_a1", "thm3.dwell/P_a1", "thm1.autonomy.continuous")


def main() -> int:
    from usv_verify.cli import main as cli

    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli(["claims", "--profile", "quick", "--scheduler", "serial", "--json", "--only", ",".join(CLAIMS)])
    print(f"compile_kernels: {len(CLAIMS)} claims in {time.perf_counter() - t0:.1f} s (exit {rc})", file=sys.stderr)
    return 0 if rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
