"""Determinism: the same seed gives a byte-identical ``results.json`` apart from timestamps and timings.

The quick report runs twice, each time as its own ``usv-verify report`` process (the command users run,
with its process pool), under different ``PYTHONHASHSEED`` values: string hashing, and so the iteration
order of sets of strings, changes between the two runs, and nothing is shared between them (no
in-process cache, no warm state). The two files are compared after removing exactly the fields of
:data:`TIMING_FIELDS`, which is also the list in the docstring of
:func:`usv_verify.claims.session.results_document`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import usv_verify

#: every field of ``results.json`` that is a timestamp or a timing, as a path of keys ("*": every element
#: of a list, "**": any depth below, through dicts and lists). Nothing else may differ between two runs.
TIMING_FIELDS: tuple[tuple[str, ...], ...] = (
    ("generated_at",),  # UTC time the report was written
    ("wall_time_s",),  # the report's wall time
    ("claims", "*", "seconds"),  # each check's wall time
    ("claims", "*", "evidence", "**", "seconds"),  # a campaign's wall time (thm3.invariance evidence)
    ("claims", "*", "evidence", "**", "trajectories_per_second"),  # a campaign's throughput
)

PACKAGE_ROOT = Path(usv_verify.__file__).resolve().parents[1]


def strip_timing(doc, fields=TIMING_FIELDS) -> tuple[dict, dict[tuple[str, ...], int]]:
    """A copy of ``doc`` without ``fields``, and how many values each path removed."""
    doc = json.loads(json.dumps(doc))
    removed = {}

    def walk(node, path, i):
        if i == len(path) - 1:
            key = path[i]
            if isinstance(node, dict) and key in node:
                del node[key]
                return 1
            return 0
        step = path[i]
        if step == "*":
            return sum(walk(x, path, i + 1) for x in node) if isinstance(node, list) else 0
        if step == "**":  # zero or more levels: try the rest here, then below every child
            n = walk(node, path, i + 1)
            children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
            return n + sum(walk(x, path, i) for x in children)
        return walk(node[step], path, i + 1) if isinstance(node, dict) and step in node else 0

    for path in fields:
        removed[path] = walk(doc, path, 0)
    return doc, removed


def _report(out: Path, hash_seed: str) -> dict:
    env = dict(os.environ, PYTHONHASHSEED=hash_seed,
               PYTHONPATH=os.pathsep.join([str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    r = subprocess.run([sys.executable, "-m", "usv_verify.cli", "report", "--profile", "quick", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return json.loads((out / "results.json").read_text())


def test_strip_timing_removes_exactly_the_listed_fields():
    doc = {"generated_at": "t", "wall_time_s": 1.0, "seed": 1,
           "claims": [{"id": "a", "seconds": 0.1, "evidence": {"seconds": 2.0, "n": 3, "trajectories_per_second": 9.5,
                                                                 "runs": [{"seconds": 4.0, "x": [1, {"seconds": 5}]}]}},
                      {"id": "b", "seconds": 0.2, "evidence": {}, "witness": {"seconds": 9.0}}]}
    out, removed = strip_timing(doc)
    assert out == {"seed": 1, "claims": [{"id": "a", "evidence": {"n": 3, "runs": [{"x": [1, {}]}]}},
                                         {"id": "b", "evidence": {}, "witness": {"seconds": 9.0}}]}
    assert list(removed.values()) == [1, 1, 2, 3, 1]
    assert doc["claims"][0]["seconds"] == 0.1  # the input is left alone


@pytest.mark.slow
def test_same_seed_gives_byte_identical_results_apart_from_timings(tmp_path):
    a = _report(tmp_path / "a", "1")
    b = _report(tmp_path / "b", "2")
    assert a["profile"] == b["profile"] == "quick" and a["seed"] == b["seed"]
    sa, removed_a = strip_timing(a)
    sb, removed_b = strip_timing(b)
    # every listed field is there (the list cannot go stale unnoticed), and as often in both runs
    assert all(n > 0 for n in removed_a.values()), removed_a
    assert removed_a == removed_b
    ta, tb = json.dumps(sa, indent=1, allow_nan=False), json.dumps(sb, indent=1, allow_nan=False)
    if ta != tb:
        da, db = ({c["id"]: c for c in s["claims"]} for s in (sa, sb))
        differing = [cid for cid in da if da[cid] != db.get(cid)]
        other = [k for k in sa if k != "claims" and sa[k] != sb.get(k)]
        pytest.fail(f"results.json differs between two runs with the same seed beyond {TIMING_FIELDS}: "
                    f"top-level fields {other}, claims {differing}")
