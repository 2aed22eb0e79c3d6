"""A report's claims session: run a report's claims and figure computations into one results document.

:func:`run_session` selects the claims (the registry for the paper's scenarios, or the scenario files'
own claims), runs them (on a process pool for the registry, with the figures' simulations queued on the
same pool), compares the gated ones with their expectations (:func:`gate_outcome`), computes the
figures' data (:mod:`usv_verify.claims.figure_data`) and returns a :class:`Session` whose
:attr:`~Session.document` is the complete ``results.json`` (schema ``docs/results.schema.json``):
everything the report page shows, so that :mod:`usv_verify.output` draws the page from it alone
(``usv-verify render``). The document is strict JSON in the package's one encoding
(:func:`usv_verify._json.jsonable`: non-finite numbers as ``"nan"``, ``"inf"``, ``"-inf"``).

Paths in the document (``claims[*].witness_file``, the ``usv-verify replay`` commands) are relative to
the folder of ``results.json``, where the report writes each falsified claim's witness, so that the
document does not depend on where it is written and the folder can be moved.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import platform
import re
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata, resources
from pathlib import Path
from typing import Any, Callable

from usv_verify import __version__
from usv_verify._json import jsonable
from usv_verify.profiles import Budget, get_budget
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.verdicts import Verdict

from .context import RunContext, as_context
from .figure_data import anchor as _anchor
from .figure_data import figure_tasks, handover_figures
from .registry import GROUPS, Claim, ClaimRun, claim_ids, run_claims

__all__ = ["SCHEMA", "WITNESS_DIR", "Session", "run_session", "results_document", "claim_record", "GateOutcome",
           "gate_outcome", "replay_command", "witness_file_name", "witness_text", "CLAIM_GROUPS", "OTHER_GROUP",
           "claim_group", "environment"]

#: the version of the results document (``docs/results.schema.json``); ``usv-verify render`` reads this one only
SCHEMA = "usv-verify.results/2"
#: the folder beside results.json that holds the witness files
WITNESS_DIR = "witnesses"
PACKAGES = ["numpy", "scipy", "cvxpy", "hypothesis", "control", "sympy", "jinja2", "matplotlib", "numba"]


# -- the gate ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GateOutcome:
    """Gated claims compared with their expected verdicts (a strict comparison both ways).

    ``undecided``: gated claims that came out ``inconclusive`` where a decided verdict is expected,
    in a profile whose search budget is below the standard one the expectations were measured with
    (e.g. the quick report's 512 trajectories against 10,000): neither a pass nor a mismatch, and the
    gate does not pass.
    """

    checked: int
    mismatches: tuple[dict, ...]
    undecided: tuple[dict, ...] = ()

    @property
    def passed(self) -> bool:
        return not self.mismatches and not self.undecided

    @property
    def status(self) -> str:
        return "fail" if self.mismatches else ("undecided" if self.undecided else "pass")

    def to_json(self) -> dict:
        return {"passed": self.passed, "status": self.status, "checked": self.checked,
                "mismatches": list(self.mismatches), "undecided": list(self.undecided)}


def gate_outcome(runs: list[ClaimRun], budget: Budget | None = None, configs=()) -> GateOutcome:
    """Compare the gated runs with their expectations; see :class:`GateOutcome` for ``undecided``
    (only with a ``budget`` below the standard profile's invariance budget)."""
    mismatches, undecided = [], []
    small = budget is not None and budget.invariance_trajectories < get_budget("standard").invariance_trajectories
    gated = [r for r in runs if r.claim.gated]
    for r in gated:
        if r.result.verdict is not r.claim.expected:
            row = {"id": r.claim.id, "anchor": _anchor(r.claim.id), "expected": r.claim.expected.value,
                   "verdict": r.result.verdict.value, "summary": r.result.summary,
                   "command": replay_command(r.claim.id, configs=configs,
                                             profile=None if budget is None else budget.name)}
            if small and r.result.verdict is Verdict.INCONCLUSIVE:
                row["why"] = (f"inconclusive with {budget.invariance_trajectories} trajectories in the "
                              f"{budget.name} profile; the expectation was measured with the standard budget "
                              f"(usv-verify check --profile standard)")
                undecided.append(row)
            else:
                mismatches.append(row)
    return GateOutcome(checked=len(gated), mismatches=tuple(mismatches), undecided=tuple(undecided))


# -- witnesses and commands ----------------------------------------------------------------------

def witness_file_name(claim_id: str) -> str:
    """The file ``claims --witness-dir`` writes a claim's witness to (ids may contain '/')."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", claim_id) + ".json"


def witness_text(run: ClaimRun) -> str:
    """A claim run's witness file (strict JSON, the results' one encoding), as ``replay`` and ``certify`` read it."""
    return json.dumps(jsonable({"claim_id": run.claim.id, "witness": run.result.witness}), indent=2,
                      allow_nan=False)


def replay_command(claim_id: str, witness: Path | str | None = None, *, configs=(), profile: str | None = None
                   ) -> str:
    """The command that replays a claim's witness: ``usv-verify replay FILE`` for a witness file already
    written (``report`` writes them beside results.json), else regenerate it with ``claims`` first (with the
    scenario files ``configs`` it came from, and the ``profile`` whose budget found it)."""
    if witness is not None:
        return f"usv-verify replay {shlex.quote(str(witness))}"
    files = "".join(f" --config {shlex.quote(str(c.source))}" for c in configs)
    prof = f" --profile {shlex.quote(profile)}" if profile else ""
    return (f"usv-verify claims{files}{prof} --only {shlex.quote(claim_id)} --witness-dir witnesses && "
            f"usv-verify replay witnesses/{witness_file_name(claim_id)}")


def _rerun_command(claim_id: str, config_docs: list[dict], profile: str) -> str:
    """The command that runs one claim again with the report's profile (and scenario files)."""
    files = "".join(f" --config {shlex.quote(c['source'])}" for c in config_docs
                    if not str(c["source"]).startswith("embedded:"))
    return f"usv-verify claims --only {shlex.quote(claim_id)} --profile {profile}{files}"


# -- the paper's structure: claim groups -----------------------------------------------------

#: the report's sections: the registry's ``group:`` keys and titles (:data:`usv_verify.claims.registry.GROUPS`)
CLAIM_GROUPS: dict[str, str] = GROUPS
#: the section of a claim without a ``group:`` tag (listed last, never dropped)
OTHER_GROUP = ("other", "Other claims")


def claim_group(c: Claim) -> str:
    """The key of :data:`CLAIM_GROUPS` a claim is shown under: its ``group:`` tag (``other`` without one,
    never dropped)."""
    return c.group if c.group in CLAIM_GROUPS else OTHER_GROUP[0]


# -- the document ----------------------------------------------------------------------------

def claim_record(run: ClaimRun, *, config_docs: list[dict] = (), profile: str = "standard") -> dict:
    """One claim of the document: what ``ClaimRun.to_json`` records, and its ``tags``, report ``group``,
    ``witness_file`` (the witness written beside results.json, for a falsified claim with a witness; else
    null) and ``replay`` command: replay the written witness file; regenerate and replay a witness (no file);
    run the claim again (no witness); null when the claim has no replay (its witness is the evidence itself)."""
    r, c = run.result, run.claim
    written = r.verdict is Verdict.FALSIFIED and r.witness is not None
    witness_file = f"{WITNESS_DIR}/{witness_file_name(c.id)}" if written else None
    if r.witness is None:
        replay = _rerun_command(c.id, list(config_docs), profile)
    elif c.replay is None:
        replay = None
    else:
        replay = replay_command(c.id, witness_file)
    doc = run.to_json()
    return {**{k: doc[k] for k in ("id", "source", "statement", "reading", "method", "verdict", "strength", "gated",
                                   "expected", "summary", "evidence", "witness", "seconds")},
            "tags": list(c.tags), "group": claim_group(c), "witness_file": witness_file, "replay": replay}


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def environment() -> dict[str, Any]:
    """The installation a document was made with: versions, platform, git commit, simulation engine."""
    pkgs = {}
    for p in PACKAGES:
        try:
            pkgs[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pkgs[p] = None
    from usv_verify.sim import compiled

    # the simulation engine asked for: "auto" (compiled where it applies, see compiled.py) unless
    # USV_VERIFY_ENGINE says otherwise; "auto" without numba is the numpy engine
    engine = compiled.requested_engine()
    if engine == "auto" and not compiled.available():
        engine = "numpy (numba missing)"
    return {"usv_verify": __version__, "python": sys.version.split()[0], "platform": platform.platform(),
            "packages": pkgs, "git_commit": _git_commit(), "engine": engine}


def _scenario_row(s: Scenario) -> dict:
    """Everything the report's scenario table shows of one scenario."""
    return {"name": s.name, "figure": s.figure, "set": s.polytope.name, "switch": [s.switch.b1, s.switch.b2],
            "t_final": s.t_final, "description": s.description}


def results_document(runs, gate, *, budget: Budget, configs, scenarios, wall_time: float,
                     simulations: list[dict] = (), handover: list[dict] = ()) -> dict:
    """The ``results.json`` document (schema ``docs/results.schema.json``), in the package's one JSON encoding.

    Top-level keys: ``schema``, ``generated_at``, ``environment``, ``profile``, ``seed``, ``config`` (the
    scenario files: name, source, sha256), ``scenarios`` (the scenario table's rows), ``wall_time_s``,
    ``counts`` (per verdict), ``gate``, ``groups`` (the report's sections in page order: key, title),
    ``claims`` (:func:`claim_record`), ``figures`` (``simulations``: per scenario and Fig. 5-6 block its
    facts and figure records; ``handover``: the hand-over figure records).

    Deterministic apart from timestamps and timings: two runs with the same profile (hence the same
    seed) on the same inputs, code and environment give byte-identical files once exactly these
    fields are removed (``tests/test_determinism.py``, ``TIMING_FIELDS``):

    * ``generated_at`` -- the UTC time the document was made;
    * ``wall_time_s`` -- the session's wall time;
    * ``claims[*].seconds`` -- each check's wall time;
    * ``claims[*].evidence`` ... ``seconds`` at any depth -- a campaign's wall time (the
      ``thm3.invariance*`` evidence);
    * ``claims[*].evidence`` ... ``trajectories_per_second`` at any depth -- a campaign's throughput.

    ``environment`` (versions, platform, git commit) describes the installation and changes only with it.
    """
    counts: dict[str, int] = {}
    for r in runs:
        counts[r.result.verdict.value] = counts.get(r.result.verdict.value, 0) + 1
    cfg = [{"name": c["name"], "source": c["source"], "sha256": c["sha256"]} for c in configs]
    return jsonable({
        "schema": SCHEMA,
        "generated_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "environment": environment(),
        "profile": budget.name,
        "seed": budget.seed,
        "config": cfg,
        "scenarios": [_scenario_row(s) for s in scenarios],
        "wall_time_s": round(wall_time, 2),
        "counts": counts,
        "gate": gate.to_json(),
        "groups": [{"key": k, "title": t} for k, t in [*CLAIM_GROUPS.items(), OTHER_GROUP]],
        "claims": [claim_record(r, config_docs=cfg, profile=budget.name) for r in runs],
        "figures": {"simulations": list(simulations), "handover": list(handover)},
    })


# -- the session -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Session:
    """A finished session: the results ``document`` (complete: the page is drawn from it alone), and the
    claim runs and gate outcome it was built from (for the command line's own lines and CI files)."""

    document: dict = field(repr=False)
    gate: GateOutcome
    runs: tuple[ClaimRun, ...] = field(default=(), repr=False)

    def to_json(self) -> dict:
        return self.document


def _paper_inputs(configs) -> tuple[list[Scenario], list, list[dict]]:
    """The scenarios, the claims (registered ids, or the scenario files' own claims) and the config records."""
    if configs:
        from .user_claims import user_claims
        return ([c.scenario for c in configs], user_claims(configs),
                [{"name": c.scenario.name, "source": str(c.source), "sha256": c.sha256} for c in configs])
    docs = []
    for name in PAPER_SCENARIOS:
        text = resources.files("usv_verify.scenarios").joinpath("files", f"{name}.toml").read_bytes()
        docs.append({"name": name, "source": f"embedded:{name}.toml", "sha256": hashlib.sha256(text).hexdigest()})
    return list(PAPER_SCENARIOS.values()), claim_ids(), docs


def run_session(configs=None, run: RunContext | Budget | str | None = None, *,
                progress: Callable[..., None] | None = None, workers: int | None = None) -> Session:
    """Run a report's claims (the registry for the paper scenarios, or the scenario files ``configs``' own
    claims) in the context ``run`` (a :class:`RunContext`, or a budget or profile name for a fresh one),
    with the figures' simulations, and return the :class:`Session` with its results document.

    The registry's claims and the figure simulations share a process pool of ``workers`` processes
    (:func:`usv_verify.claims.parallel.run_claims_parallel`: the claims of one ``share:`` tag in one process,
    the figure tasks queued after the heavy groups); a scenario file's claims are closures and run in this
    process. Results do not depend on the order or the grouping (every check is deterministic and the caches
    are keyed by the values they compute from)."""
    t0 = time.perf_counter()
    ctx = as_context(run)
    budget = ctx.budget
    progress = progress if progress is not None else ctx.progress
    configs = list(configs or [])
    scenarios, claims, cfg_docs = _paper_inputs(configs)
    tasks = figure_tasks(scenarios, paper=not configs)
    if configs:
        runs = run_claims(claims, ctx, progress=progress)
        simulations = [fn(*args) for fn, *args in tasks]
    else:
        from .parallel import run_claims_parallel
        runs, simulations = run_claims_parallel(claims, ctx, workers=workers, progress=progress, extra=tasks)
    gate = gate_outcome(runs, budget, configs)
    handover = handover_figures(runs, scenarios, ctx)
    doc = results_document(runs, gate, budget=budget, configs=cfg_docs, scenarios=scenarios,
                           wall_time=time.perf_counter() - t0, simulations=simulations, handover=handover)
    return Session(document=doc, gate=gate, runs=tuple(runs))
