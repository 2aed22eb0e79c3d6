"""``usv-verify validate FILE...``: check scenario files without running any claim.

Every file goes through the scenario loader (:func:`usv_verify.scenarios.config.load_scenario`):
the bounded read (a regular file of at most 1 MB, docs/limits.md), TOML, the schema, every key's
type and range, the set (row limit, a constraint group, nonempty), the initial state in the set and
Remark 6 at t = 0. Nothing else is imported (no claims, no simulation engine, no scipy unless a set
needs the LP fallback), so an invalid file is reported in well under a second.

Output: one line per file. ``ok FILE: scenario NAME`` on stdout for a valid file; for an invalid one
``usv-verify: error: FILE: KEY = VALUE: RULE`` on stderr. Exit 0 when every file is valid, 2 otherwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

HELP = "check scenario files (schema, types, ranges, limits, set, Remark 6) without running anything"


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help=HELP, description=HELP + ". Exit 0 when every file is valid, 2 otherwise; "
                       "one line per invalid file naming the key path and the rule (limits: docs/limits.md).")
    p.add_argument("files", nargs="+", type=Path, metavar="FILE", help="a scenario file (TOML, usv-verify.scenario/1)")


def run(args) -> int:
    from usv_verify._validate import printable
    from usv_verify.errors import UsvVerifyError
    from usv_verify.scenarios.config import load_scenario

    bad = 0
    for path in args.files:
        try:
            cfg = load_scenario(path)
        except UsvVerifyError as err:  # ConfigError: one line naming the file, the key path and the rule
            bad += 1
            print(f"usv-verify: error: {err}", file=sys.stderr, flush=True)
            continue
        print(f"ok {printable(path)}: scenario {cfg.scenario.name}", flush=True)
    return 2 if bad else 0
