"""Fixtures shared by the whole test session.

``paper_report``: the quick report on the paper's four scenarios (``usv-verify report --profile quick``),
built once per test session, whatever the number of pytest-xdist workers: the first worker to ask builds
it into the session's shared temporary folder under a file lock (``filelock``), the others wait for the
lock and read what it wrote. The tests that need a report of their own (two runs compared, another
scenario file) still build theirs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from filelock import FileLock


@dataclass(frozen=True)
class SharedReport:
    """What a test reads of the shared report: its files, and the witness files ``build_report`` said it wrote."""

    html_path: Path
    json_path: Path
    witnesses: dict[str, Path] = field(default_factory=dict)


def _build(out: Path) -> None:
    from usv_verify.cli.report import build_report

    outcome = build_report(None, "quick", out)
    index = {cid: str(path) for cid, path in outcome.witnesses.items()}
    # written last: its presence says the report is whole (a worker that died half-way leaves none)
    (out.parent / "paper-report.witnesses.json").write_text(json.dumps(index))


@pytest.fixture(scope="session")
def paper_report(tmp_path_factory, worker_id) -> SharedReport:
    """The quick report on the paper's four scenarios, one per test session (see the module docstring)."""
    root = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # pytest-xdist: every worker's base folder is a child of the session's
        root = root.parent
    out = root / "paper-report" / "out"
    done = out.parent / "paper-report.witnesses.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(out.parent / "build.lock")):
        if not done.is_file():
            _build(out)
    index = json.loads(done.read_text())
    return SharedReport(html_path=out / "safety-report.html", json_path=out / "results.json",
                        witnesses={cid: Path(p) for cid, p in index.items()})
