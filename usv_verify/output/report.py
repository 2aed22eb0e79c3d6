"""The safety report: run the claims, draw the figures, write ``safety-report.html`` and ``results.json``.

The report only reads results: claim runs (:mod:`usv_verify.claims`) and
simulation series (:mod:`usv_verify.sim.simulator`). Both files are written
atomically (a temporary file renamed into place), so an interrupted run leaves
the previous report intact.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import html
import json
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata, resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from usv_verify import __version__
from . import figures
from .atomic import write_atomic
from usv_verify.claims import claim_ids
from usv_verify.claims.registry import Claim, ClaimRun, Method, run_claims
from usv_verify.profiles import Budget, get_budget
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.sim.simulator import Mode, SimOptions, simulate
from usv_verify.verdicts import Verdict

__all__ = ["SCHEMA", "GateOutcome", "ReportOutcome", "gate_outcome", "build_report", "write_atomic",
           "results_document", "user_claims"]

SCHEMA = "usv-verify.results/1"
VERDICT_ORDER = [v.value for v in Verdict]
PACKAGES = ["numpy", "scipy", "cvxpy", "hypothesis", "control", "sympy", "jinja2", "matplotlib", "numba"]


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


@dataclass(frozen=True)
class ReportOutcome:
    html_path: Path
    json_path: Path
    gate: GateOutcome
    counts: dict[str, int]
    wall_time: float
    results: dict = field(repr=False)
    runs: tuple = field(default=(), repr=False)  # the claim runs the results were built from


def witness_file_name(claim_id: str) -> str:
    """The file ``claims --witness-dir`` writes a claim's witness to (ids may contain '/')."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", claim_id) + ".json"


def replay_command(claim_id: str) -> str:
    import shlex
    return (f"usv-verify claims --only {shlex.quote(claim_id)} --witness-dir witnesses && "
            f"usv-verify replay witnesses/{witness_file_name(claim_id)}")


def gate_outcome(runs: list[ClaimRun], budget: Budget | None = None) -> GateOutcome:
    """Compare the gated runs with their expectations; see :class:`GateOutcome` for ``undecided``
    (only with a ``budget`` below the standard profile's invariance budget)."""
    mismatches, undecided = [], []
    small = budget is not None and budget.invariance_trajectories < get_budget("standard").invariance_trajectories
    gated = [r for r in runs if r.claim.gated]
    for r in gated:
        if r.result.verdict is not r.claim.expected:
            row = {"id": r.claim.id, "anchor": _anchor(r.claim.id), "expected": r.claim.expected.value,
                   "verdict": r.result.verdict.value, "summary": r.result.summary,
                   "command": replay_command(r.claim.id)}
            if small and r.result.verdict is Verdict.INCONCLUSIVE:
                row["why"] = (f"inconclusive with {budget.invariance_trajectories} trajectories in the "
                              f"{budget.name} profile; the expectation was measured with the standard budget "
                              f"(usv-verify check --profile standard)")
                undecided.append(row)
            else:
                mismatches.append(row)
    return GateOutcome(checked=len(gated), mismatches=tuple(mismatches), undecided=tuple(undecided))


def _anchor(claim_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", claim_id)


# -- claims for user scenario files ---------------------------------------------------------

def user_claims(configs) -> list[Claim]:
    """Claims for user scenario files: Assumption 1 / Lemma 1 on their sets, and the invariance
    families they gate (plus the consistent reading and the human-only baseline)."""
    from dataclasses import replace as _replace

    from usv_verify.analyses import feasibility
    from usv_verify.claims.invariance_claims import scenario_claims

    out: list[Claim] = []
    for cfg in configs:
        sc = cfg.scenario
        checks = [("assumption1.nonempty", feasibility.nonempty), ("assumption1.rank", feasibility.rank_condition),
                  ("lemma1.active", feasibility.max_active), ("remark4.groups", feasibility.groups_invertible),
                  ("lemma1.near-b2", lambda P, _b2=sc.switch.b2: feasibility.max_near(P, _b2))]
        for base, fn in checks:
            cid = f"{base}/{sc.name}"

            def check(budget, _fn=fn, _cid=cid, _P=sc.polytope):
                return _replace(_fn(_P), claim_id=_cid)

            out.append(Claim(id=cid, source="Assumption 1 / Lemma 1 / Remark 4", method=Method.CERTIFICATE,
                             statement=f"{sc.name}: {feasibility.CLAIM_IDS[base]}", check=check,
                             expected=Verdict.PROVED, tags=(sc.name,)))
        gates = {g.claim: g.expected for g in cfg.gates}
        families = list(dict.fromkeys(["thm3.invariance", "thm3.invariance.human-only"] + list(gates)))
        claims = scenario_claims(sc, families, {k: Verdict(v) for k, v in gates.items()})
        # only the families the file gates are gated; the others are reported
        out.extend(c if c.id.split("/")[0] in gates else _replace(c, gated=False) for c in claims)
    return out


# -- figures -------------------------------------------------------------------------------

def _scenario_figures(sc: Scenario, horizon: float) -> list[dict]:
    """Human-only, shared and autonomy runs of one scenario in one batched simulation, drawn into its figures.

    Every control sample is recorded (``record_every=1``), so no switch, dip or spike falls between two
    recorded samples; the figures decimate what they draw without losing extrema
    (:func:`usv_verify.output.figures.decimate`), and the margin figure marks each run's closest approach as the
    simulator's summary found it over every plant step.
    """
    B = 3
    prob = sc.problem(eta0=np.tile(sc.eta0, (B, 1)), V0=np.tile(sc.V0, (B, 1)),
                      names=(f"{sc.name} human", f"{sc.name} shared", f"{sc.name} auto"))
    res = simulate(prob, [Mode.HUMAN, Mode.SHARED, Mode.AUTO], SimOptions(t_final=horizon, record_every=1))
    se = res.series
    t = se.t
    name = sc.name
    sm = res.summary
    minima = {label: (float(sm.t_min_margin[i]), float(sm.min_margin[i]))
              for i, label in ((0, "human only"), (1, "shared"))}
    out = [
        {"id": f"{_anchor(name)}-xy", "caption": f"{name}: x-y paths over the section of "
                                                 f"{sc.polytope.name or 'P_a'} (shaded), human only vs shared control.",
         "svg": figures.trajectory_xy(sc.polytope, f"{name}: trajectories",
                                      {"human only": (se.eta[:, 0], figures.HUMAN),
                                       "shared": (se.eta[:, 1], figures.SHARED)}, reference=se.eta_d[:, 0])},
        {"id": f"{_anchor(name)}-margin", "caption": f"{name}: signed margin to P_a over time (negative: outside); "
                                                     f"triangles: each run's closest approach.",
         "svg": figures.margin_over_time({"human only": (t, se.margin[:, 0], figures.HUMAN),
                                          "shared": (t, se.margin[:, 1], figures.SHARED)},
                                         f"{name}: signed margin to P_a", minima=minima)},
        {"id": f"{_anchor(name)}-k", "caption": f"{name}: the switch k_sf in shared mode "
                                                f"({int(sm.handovers[1])} switches).",
         "svg": figures.switch_signal(t, se.k[:, 1], f"{name}: k_sf (shared)")},
    ]
    k = getattr(getattr(sc.controller, "gains", None), "k_eta", None)
    if k is not None:
        out.append({"id": f"{_anchor(name)}-err", "caption": f"{name}: autonomy-mode tracking error against the "
                                                             f"envelope psi(t) and the barrier's guarantee.",
                    "svg": figures.error_vs_envelope(t, se.e_eta[:, 2], se.psi_eta[:, 2], k,
                                                     f"{name}: |e| vs psi (autonomy)")})
    return out


def _claim_figures(runs: list[ClaimRun]) -> list[dict]:
    out = []
    margins = {r.claim.id: r.result.evidence.get("margins_sample", []) for r in runs
               if r.result.evidence.get("margins_sample") and "human-only" not in r.claim.id}
    if margins:
        out.append({"id": "closest-approach", "caption": "Distribution of the closest approach (smallest margin) of "
                                                         "every adversarial trajectory, per invariance claim.",
                    "svg": figures.closest_approach_hist(margins, "closest approach across the invariance sweeps")})
    bars = []
    for r in runs:
        if r.claim.id.startswith("margins."):
            for ch in r.result.evidence.get("channels", []) or []:
                if isinstance(ch, dict) and "phase_margin_deg" in ch:
                    bars.append((f"{r.claim.id} {ch.get('channel', '')}", float(ch["phase_margin_deg"])))
    if bars:
        out.append({"id": "phase-margins", "caption": "Loop-at-a-time phase margins (30 deg dashed).",
                    "svg": figures.bar_chart([b[0] for b in bars], [b[1] for b in bars], "phase margins", "deg",
                                             threshold=30.0)})
    try:  # the loop's frequency response, when the margins module can provide it
        from usv_verify.analyses import margins as _m
        bode = getattr(_m, "report_bode", None)
        if bode is not None:
            w, curves = bode()
            out.append({"id": "bode", "caption": "Loop transfer at the plant input, loop-at-a-time (settled line).",
                        "svg": figures.bode_plot(w, curves, "Bode: loop broken at the plant input")})
    except Exception as err:  # a figure that cannot be drawn is reported, never fatal
        out.append({"id": "bode", "caption": f"Bode plot not available: {type(err).__name__}: {err}", "svg": ""})
    return out


# -- rendering -----------------------------------------------------------------------------

def _ledger_html() -> str:
    path = Path(__file__).resolve().parents[1] / "docs" / "interpretations.md"
    if not path.exists():
        return "<p>The ledger (docs/interpretations.md) is not part of this installation.</p>"
    out, para = [], []

    def inline(text: str) -> str:
        t = html.escape(text)
        t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
        return re.sub(r"`([^`]+)`", r"<code>\1</code>", t)

    def flush():
        if para:
            text = " ".join(para)
            m = re.match(r"\*\*(I-\d+)", text)
            anchor = f' id="ledger-{m.group(1)}"' if m else ""
            out.append(f"<p{anchor}>{inline(text)}</p>")
            para.clear()

    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            flush()
            level = min(len(line) - len(line.lstrip("#")) + 2, 6)
            out.append(f"<h{level}>{inline(line.lstrip('#').strip())}</h{level}>")
        elif not line.strip():
            flush()
        else:
            para.append(line.strip())
    flush()
    return "\n".join(out)


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def environment() -> dict[str, Any]:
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


def _evidence_rows(evidence: dict) -> list[tuple[str, str]]:
    rows = []
    for k, val in evidence.items():
        if k in ("margins_sample", "traceback"):
            continue
        text = json.dumps(val, default=str)
        rows.append((k, text if len(text) <= 600 else text[:600] + " ..."))
    return rows


def results_document(runs, gate, *, budget: Budget, configs, scenarios, wall_time: float,
                     figure_ids: list[str]) -> dict:
    """The ``results.json`` document (schema ``docs/results.schema.json``).

    Deterministic apart from timestamps and timings: two runs with the same profile (hence the same
    seed) on the same inputs, code and environment give byte-identical files once exactly these
    fields are removed (``tests/test_determinism.py``, ``TIMING_FIELDS``):

    * ``generated_at`` -- the UTC time the document was made;
    * ``wall_time_s`` -- the report's wall time;
    * ``claims[*].seconds`` -- each check's wall time;
    * ``claims[*].evidence`` ... ``seconds`` at any depth -- a campaign's wall time (the
      ``thm3.invariance*`` evidence).

    ``environment`` (versions, platform, git commit) describes the installation and changes only with it.
    """
    counts: dict[str, int] = {}
    for r in runs:
        counts[r.result.verdict.value] = counts.get(r.result.verdict.value, 0) + 1
    claims = []
    for r in runs:
        doc = r.to_json()
        doc["summary"] = r.result.summary
        claims.append({k: doc[k] for k in ("id", "source", "statement", "reading", "method", "verdict", "strength",
                                           "gated", "expected", "summary", "evidence", "witness", "seconds")})
    return {
        "schema": SCHEMA,
        "generated_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "environment": environment(),
        "profile": budget.name,
        "seed": budget.seed,
        "config": [{"name": c["name"], "source": c["source"], "sha256": c["sha256"]} for c in configs],
        "scenarios": [s.name for s in scenarios],
        "wall_time_s": round(wall_time, 2),
        "counts": counts,
        "gate": gate.to_json(),
        "figures": figure_ids,
        "claims": claims,
    }


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return repr(x)
    if isinstance(x, (np.floating,)):
        return _json_safe(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def finding_category(run: ClaimRun) -> str:
    """What kind of finding a falsified claim is, in words: a precondition failure (Remark 6 at a
    hand-over) is not a set exit, a barrier breach is neither, and a set exit says whether its
    controller-period ladder shows a sampling effect or a finding about the design."""
    r = run.result
    w = r.witness or {}
    case = w.get("case") if isinstance(w.get("case"), dict) else {}
    status = f"{case.get('status', '')} {r.summary}"
    if "precondition_failed" in status:
        return "precondition failed"
    if "barrier_breached" in status:
        return "barrier breached"
    if "invariance" in run.claim.tags:
        ladder = (r.evidence.get("period_ladder") or {}).get("finding")
        kind = {"persists": "design finding", "vanishes": "sampling effect"}.get(ladder, "ladder not run")
        return f"left the set ({kind}{', certified' if w.get('certified') else ''})"
    if run.claim.method is Method.SYMBOLIC:
        return "printed equation"
    return "counterexample" if r.strength is None else f"counterexample ({r.strength.value})"


def _render(doc: dict, runs, figs: list[dict], scenarios) -> str:
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("usv_verify.output", "templates"),
                             autoescape=jinja2.select_autoescape(default=True, default_for_string=True))
    claims = []
    findings = []
    for r in runs:
        ev = r.result.evidence
        cov = None
        if "n_cases" in ev:
            cov = f"{ev['n_cases']} cases" + (f" over {ev['domain']}" if ev.get("domain") else "")
        bound = ev.get("violation_probability_upper_95")
        strength = r.result.strength.value if r.result.strength is not None else "unstated"
        entry = {
            "id": r.claim.id, "anchor": _anchor(r.claim.id), "source": r.claim.source, "statement": r.claim.statement,
            "reading": r.claim.reading, "method": r.claim.method.value, "verdict": r.result.verdict.value,
            "strength": strength,
            "bound": None if bound is None else f"p(violation) <= {bound:.3g} (95 %, n = {ev['n_cases']})",
            "distribution": ev.get("distribution"),
            "expected": r.claim.expected.value, "matches": r.matches_expected, "gated": r.claim.gated,
            "summary": r.result.summary, "seconds": f"{r.seconds:.2f}", "coverage": cov,
            "evidence_rows": _evidence_rows(ev),
            "witness": json.dumps(_json_safe(r.result.witness), indent=1)[:6000] if r.result.witness else None,
            "replay_command": replay_command(r.claim.id),
        }
        claims.append(entry)
        if r.result.verdict is Verdict.FALSIFIED and "human-only" not in r.claim.id:
            findings.append({**entry, "category": finding_category(r)})
    g = doc["gate"]
    repro = [("usv-verify", doc["environment"]["usv_verify"]), ("python", doc["environment"]["python"]),
             ("platform", doc["environment"]["platform"]),
             *[(k, v) for k, v in doc["environment"]["packages"].items()],
             ("git commit", doc["environment"]["git_commit"] or "not available"),
             ("simulation engine", doc["environment"]["engine"]),
             ("profile", doc["profile"]), ("seed", doc["seed"]),
             *[(f"config {c['name']}", f"{c['source']} sha256={c['sha256']}") for c in doc["config"]],
             ("wall time", f"{doc['wall_time_s']} s"), ("generated", doc["generated_at"])]
    return env.get_template("report.html.j2").render(
        profile=doc["profile"], generated_at=doc["generated_at"], scenarios=[s.name for s in scenarios],
        verdict_order=VERDICT_ORDER, counts=doc["counts"],
        gate={"passed": g["passed"], "status": g["status"], "checked": g["checked"], "mismatches": g["mismatches"],
              "undecided": g["undecided"]},
        claims=claims, figures=figs, findings=findings, ledger_html=_ledger_html(), repro=repro,
        scenario_rows=[{"name": s.name, "figure": s.figure, "set": s.polytope.name,
                        "switch": f"{s.switch.b1:g}, {s.switch.b2:g}", "t_final": f"{s.t_final:g}",
                        "description": s.description} for s in scenarios])


#: registered claims that share per-process caches (:mod:`usv_verify.claims.margin_claims`: the settled and
#: frozen-time studies) and so run as one task of the report's pool instead of recomputing them per process
SHARED_CACHE_GROUPS = ("margins.",)


def _run_claim_group(ids: list[str], budget: Budget) -> list[tuple[str, Any, float]]:
    """Run registered claims in order in this (worker) process: ``(id, result, seconds)`` each."""
    from usv_verify.claims.registry import run_claim

    out = []
    for cid in ids:
        r = run_claim(cid, budget)
        out.append((cid, r.result, r.seconds))
    return out


def _run_parallel(claims: list[str], budget: Budget, workers: int | None, progress, fig_tasks: list):
    """The registered claims and the scenario figures on a process pool (serially for one worker).

    Queued first: the claims of each :data:`SHARED_CACHE_GROUPS` prefix as one task (one process computes
    their shared studies once; separately, ``margins.frozen-time`` and ``margins.crosscheck`` each built
    the frozen-time study), then the figure tasks; the executor then deals out the other claims, largest
    first, so the queue ends with the many short ones. Results do not depend on the order or the
    grouping (every check is deterministic and the caches are keyed by what they compute).
    """
    from usv_verify.claims.registry import ClaimRun, get_claim
    from usv_verify.claims.parallel import run_claims_parallel
    from usv_verify.sim.executor import default_workers, make_pool

    n = default_workers() if workers is None else workers
    if n <= 1 or len(claims) < 2:
        return run_claims_parallel(claims, budget, workers=n, progress=progress, extra=fig_tasks)
    groups = [[c for c in claims if c.startswith(prefix)] for prefix in SHARED_CACHE_GROUPS]
    groups = [g for g in groups if g]
    grouped = {c for g in groups for c in g}
    rest = [c for c in claims if c not in grouped]
    pool = make_pool(n)
    try:
        group_futures = [pool.submit(_run_claim_group, g, budget) for g in groups]
        fig_futures = [pool.submit(fn, *args) for fn, *args in fig_tasks]

        reported = [0]

        def bar(k: int, total: int, cid: str) -> None:  # the grouped claims count once they are done
            reported[0] = k + sum(len(g) for g, f in zip(groups, group_futures) if f.done())
            progress(reported[0], len(claims), cid)

        runs, _ = run_claims_parallel(rest, budget, workers=n, progress=bar if progress else None, pool=pool)
        done = {r.claim.id: r for r in runs}
        for f in group_futures:
            for cid, result, seconds in f.result():
                done[cid] = ClaimRun(get_claim(cid), result, seconds)
        if progress is not None and reported[0] < len(claims):
            progress(len(claims), len(claims), "")
        return [done[c] for c in claims], [f.result() for f in fig_futures]
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def build_report(configs=None, profile: str | None = None, out_dir: Path | str = "reports",
                 progress: Callable[[int, int, str], None] | None = None,
                 workers: int | None = None) -> ReportOutcome:
    """Run the claims (the registry for the paper scenarios, or the scenario files' own claims),
    draw the figures and write both files into ``out_dir``."""
    t0 = time.perf_counter()
    budget = get_budget(profile)
    configs = list(configs or [])
    if configs:
        scenarios = [c.scenario for c in configs]
        claims: list = user_claims(configs)
        cfg_docs = [{"name": c.scenario.name, "source": str(c.source), "sha256": c.sha256} for c in configs]
    else:
        scenarios = list(PAPER_SCENARIOS.values())
        claims = claim_ids()
        cfg_docs = []
        for name in PAPER_SCENARIOS:
            text = resources.files("usv_verify.scenarios").joinpath("files", f"{name}.toml").read_bytes()
            cfg_docs.append({"name": name, "source": f"embedded:{name}.toml",
                             "sha256": hashlib.sha256(text).hexdigest()})
    horizon = min(15.0, min(s.t_final for s in scenarios)) if budget.name in ("quick", "standard") else None
    fig_tasks = [(_scenario_figures, sc, horizon or sc.t_final) for sc in scenarios]
    if configs:  # user claims are closures: they run in this process
        runs = run_claims(claims, budget, progress=progress)
        scenario_figs = [fn(*args) for fn, *args in fig_tasks]
    else:
        runs, scenario_figs = _run_parallel(claims, budget, workers, progress, fig_tasks)
    gate = gate_outcome(runs, budget)
    figs = [f for group in scenario_figs for f in group]
    figs.extend(_claim_figures(runs))
    wall = time.perf_counter() - t0
    doc = results_document(runs, gate, budget=budget, configs=cfg_docs, scenarios=scenarios, wall_time=wall,
                           figure_ids=[f["id"] for f in figs])
    doc = _json_safe(doc)
    out = Path(out_dir)
    html_text = _render(doc, runs, figs, scenarios)
    json_path, html_path = out / "results.json", out / "safety-report.html"
    write_atomic(json_path, json.dumps(doc, indent=1, sort_keys=False, allow_nan=False))
    write_atomic(html_path, html_text)
    return ReportOutcome(html_path=html_path, json_path=json_path, gate=gate, counts=doc["counts"],
                         wall_time=wall, results=doc, runs=tuple(runs))
