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
import math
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
from .atomic import write_atomic, write_pair_atomic
from usv_verify.claims import claim_ids
from usv_verify.claims.context import RunContext, as_context
from usv_verify.claims.registry import GROUPS, Claim, ClaimRun, Method, run_claims
from usv_verify.claims.user_claims import user_claims  # noqa: F401  (re-exported: in this module's __all__)
from usv_verify.profiles import Budget, get_budget
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.sim.simulator import Mode, simulate
from usv_verify.verdicts import Verdict

__all__ = ["SCHEMA", "GateOutcome", "ReportOutcome", "gate_outcome", "build_report", "write_atomic",
           "results_document", "user_claims", "CLAIM_GROUPS", "claim_group", "finding_category",
           "report_findings", "headline", "write_witnesses", "witness_file_name", "replay_command",
           "EVIDENCE_LABELS", "evidence_label", "fmt_value", "fmt_number", "fmt_length"]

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
    #: the claim runs the results were built from
    runs: tuple[ClaimRun, ...] = field(default=(), repr=False)
    #: claim id -> the witness file written beside results.json (falsified claims with a witness)
    witnesses: dict[str, Path] = field(default_factory=dict, repr=False)


def witness_file_name(claim_id: str) -> str:
    """The file ``claims --witness-dir`` writes a claim's witness to (ids may contain '/')."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", claim_id) + ".json"


def replay_command(claim_id: str, witness: Path | str | None = None, *, configs=(), profile: str | None = None
                   ) -> str:
    """The command that replays a claim's witness: ``usv-verify replay FILE`` for a witness file already
    written (``report`` writes them beside results.json), else regenerate it with ``claims`` first (with the
    scenario files ``configs`` it came from, and the ``profile`` whose budget found it)."""
    import shlex
    if witness is not None:
        return f"usv-verify replay {shlex.quote(str(witness))}"
    files = "".join(f" --config {shlex.quote(str(c.source))}" for c in configs)
    prof = f" --profile {shlex.quote(profile)}" if profile else ""
    return (f"usv-verify claims{files}{prof} --only {shlex.quote(claim_id)} --witness-dir witnesses && "
            f"usv-verify replay witnesses/{witness_file_name(claim_id)}")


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


def _anchor(claim_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", claim_id)


# -- the paper's structure: claim groups -----------------------------------------------------

#: the report's claim groups in page order: key -> (title, claim-id families). The one place that maps a
#: claim to a group: a claim tagged ``group:<key>`` goes to that group; otherwise its family (the id up
#: to the first "." or "/") decides; a family in no group goes to ``other`` (listed last, never dropped).
#: the report's sections: the registry's ``group:`` keys and titles (:data:`usv_verify.claims.registry.GROUPS`)
CLAIM_GROUPS: dict[str, str] = GROUPS
OTHER_GROUP = ("other", "Other claims")


def claim_group(c: Claim) -> str:
    """The key of :data:`CLAIM_GROUPS` a claim is shown under: its ``group:`` tag (``other`` without one,
    never dropped)."""
    return c.group if c.group in CLAIM_GROUPS else OTHER_GROUP[0]


# -- findings ------------------------------------------------------------------------------------

def is_baseline(run: ClaimRun) -> bool:
    """A falsified claim that confirms the paper rather than contradicting it: the human-only runs the
    paper's Fig. 3-4 show leaving the set (red line)."""
    return "reading:human-only" in run.claim.tags


def headline(summary: str) -> str:
    """The first clause of a summary (what was found, with its key number): the text before the first
    ';' or ' (found by' outside brackets that has a digit in it; the whole summary when there is none."""
    depth = 0
    for i, ch in enumerate(summary):
        if depth == 0 and (ch == ";" or summary.startswith(" (found by", i)) and re.search(r"\d", summary[:i]):
            return summary[:i].rstrip(" ,:")
        depth += ch in "([{"
        depth -= ch in ")]}"
    return summary


def finding_category(run: ClaimRun) -> str:
    """What kind of finding a claim is, in words: ``left the set`` (with whether its controller-period
    ladder shows a design finding or a sampling effect, and whether it was certified), ``precondition
    failed`` (Remark 6 at a hand-over: not a set exit), ``barrier breached``, ``printed typo`` (a printed
    equation falsified symbolically), ``numerical: stated bound not met`` (a number the paper states, e.g.
    an error bound, missed by the measured value its witness carries), ``numerical evidence`` (falsified by
    a floating-point computation whose error is estimated, not bounded), ``not in the paper: ...`` (a check
    beyond the paper's statements), else
    ``counterexample (<strength>)``; a verdict other than the expected one that is not a falsification is
    ``unexpected verdict``."""
    r = run.result
    if r.verdict is not Verdict.FALSIFIED:
        return "unexpected verdict"
    w = r.witness if isinstance(r.witness, dict) else {}
    case = w.get("case") if isinstance(w.get("case"), dict) else {}
    status = f"{case.get('status', '')} {r.summary}"
    source = run.claim.source.lower()
    beyond = "not in the paper" in source or "beyond the paper" in source
    if "precondition_failed" in status:
        kind = "precondition failed"
    elif "barrier_breached" in status:
        kind = "barrier breached"
    elif "study:invariance" in run.claim.tags:
        ladder = (r.evidence.get("period_ladder") or {}).get("finding")
        how = {"persists": "design finding", "vanishes": "sampling effect"}.get(ladder, "ladder not run")
        kind = f"left the set ({how}{', certified' if w.get('certified') else ''})"
    elif run.claim.method is Method.SYMBOLIC:
        kind = "printed typo"
    elif isinstance(w.get("bound"), (int, float)) and "measured" in w:
        kind = "numerical: stated bound not met"
    elif r.strength is not None and r.strength.value == "numerical":
        kind = "numerical evidence"
    else:
        kind = "counterexample" if r.strength is None else f"counterexample ({r.strength.value})"
    return f"not in the paper: {kind}" if beyond else kind


def _skipped(run: ClaimRun) -> bool:
    return "skipped_by_profile" in run.result.evidence


def report_findings(runs: list[ClaimRun]) -> list[ClaimRun]:
    """The claims the Findings section lists, in the report's group order: every falsified claim that
    is not a baseline (:func:`is_baseline`) and every claim whose verdict differs from its expectation,
    except those the profile did not run (listed apart)."""
    order = {k: i for i, k in enumerate([*CLAIM_GROUPS, OTHER_GROUP[0]])}
    picked = [r for r in runs if (r.result.verdict is Verdict.FALSIFIED and not is_baseline(r))
              or (not r.matches_expected and not _skipped(r))]
    return sorted(picked, key=lambda r: order[claim_group(r.claim)])


# -- witnesses beside results.json ------------------------------------------------------------------

WITNESS_DIR = "witnesses"


def witness_files(runs: list[ClaimRun], out_dir: Path) -> dict[str, tuple[Path, str]]:
    """Each falsified claim's witness file beside results.json: id -> (``out_dir/witnesses/<witness_file_name>``,
    its content in the format of ``claims --witness-dir``, what ``replay`` and ``certify`` read)."""
    folder = Path(out_dir) / WITNESS_DIR
    return {r.claim.id: (folder / witness_file_name(r.claim.id), witness_text(r))
            for r in runs if r.result.verdict is Verdict.FALSIFIED and r.result.witness is not None}


def witness_text(run: ClaimRun) -> str:
    """A claim run's witness file (strict JSON, the results' one encoding), as ``replay`` and ``certify`` read it."""
    return json.dumps(_json_safe({"claim_id": run.claim.id, "witness": run.result.witness}), indent=2,
                      allow_nan=False)


def _remove_stale_witnesses(out_dir: Path, keep: list[Path]) -> None:
    """Remove the witness files of an earlier report that this one did not write (the folder then
    describes this report only; files that are not ``*.json`` are left alone)."""
    folder = Path(out_dir) / WITNESS_DIR
    names = {p.name for p in keep}
    if folder.is_dir():
        for old in folder.glob("*.json"):
            if old.name not in names:
                old.unlink(missing_ok=True)


def write_witnesses(runs: list[ClaimRun], out_dir: Path) -> dict[str, Path]:
    """Write the witness files of :func:`witness_files` together (all or none) and remove stale ones;
    returns id -> path."""
    files = witness_files(runs, out_dir)
    write_pair_atomic({path: text for path, text in files.values()})
    _remove_stale_witnesses(out_dir, [p for p, _ in files.values()])
    return {cid: p for cid, (p, _) in files.items()}


# -- figures: simulations drawn for the report -------------------------------------------------------

def _facts(sm, se, i: int) -> dict:
    """What one run of a scenario figure did, from the simulator's summary of that run (and its series)."""
    exit_t = float(sm.first_exit_time[i])
    final = se.eta[-1, i, :2] - se.eta_d[-1, i, :2]
    return {"min_margin": float(sm.min_margin[i]), "t_min_margin": float(sm.t_min_margin[i]),
            "first_exit_time": exit_t if math.isfinite(exit_t) else None, "handovers": int(sm.handovers[i]),
            "autonomy_time": float(sm.autonomy_time[i]), "final_position_error": float(np.hypot(*final))}


def _run_words(label: str, f: dict, set_name: str) -> str:
    exit_txt = (f"leaves {set_name} at t = {f['first_exit_time']:.3g} s" if f["first_exit_time"] is not None
                else f"stays in {set_name}")
    return (f"{label} {exit_txt}, closest approach {fmt_length(f['min_margin'])} at t = {f['t_min_margin']:.4g} s")


def _scenario_figures(sc: Scenario) -> dict:
    """Human-only, shared and autonomy runs of one scenario over its own horizon (one batched simulation),
    drawn into its figures; captions and facts come from the same run.

    Every control sample is recorded (``record_every=1``), so no switch, dip or spike falls between two
    recorded samples; the figures decimate what they draw without losing extrema
    (:func:`usv_verify.output.figures.decimate`), and the margin figure marks each run's closest approach as
    the simulator's summary found it over every plant step.
    """
    T = sc.t_final
    prob = sc.problem(eta0=np.tile(sc.eta0, (3, 1)), V0=np.tile(sc.V0, (3, 1)),
                      names=(f"{sc.name} human", f"{sc.name} shared", f"{sc.name} auto"))
    res = simulate(prob, [Mode.HUMAN, Mode.SHARED, Mode.AUTO], sc.sim_options(t_final=T, record_every=1))
    se, sm, name, set_name = res.series, res.summary, sc.name, sc.polytope.name or "P_a"
    facts = {"human": _facts(sm, se, 0), "shared": _facts(sm, se, 1), "horizon": T, "scenario": name,
             "figure": sc.figure, "set": set_name}
    sh = facts["shared"]
    head = f"{name}, {T:g} s (the scenario's horizon): "
    figs = [{"id": f"{_anchor(name)}-xy", "kind": "xy", "svg": figures.trajectory_xy(
                sc.polytope, f"{name}: x-y paths over {T:g} s",
                {"human only": (se.eta[:, 0], figures.HUMAN), "shared": (se.eta[:, 1], figures.SHARED)},
                reference=se.eta_d[:, 0], focus=("shared",)),
             "caption": head + f"{_run_words('human only', facts['human'], set_name)}; "
                               f"{_run_words('shared', sh, set_name)}. {set_name}'s x-y section shaded; the view follows the shared run "
                               f"(the human-only path leaves it)."},
            {"id": f"{_anchor(name)}-margin", "kind": "detail", "svg": figures.margin_and_switch(
                se.t, {"human only": (se.margin[:, 0], figures.HUMAN), "shared": (se.margin[:, 1], figures.SHARED)},
                se.k[:, 1], f"{name}: signed margin to {set_name} and the switch",
                minima={"human only": (facts["human"]["t_min_margin"], facts["human"]["min_margin"]),
                        "shared": (sh["t_min_margin"], sh["min_margin"])}),
             "caption": head + f"signed margin (negative: outside); shared mode switches {sh['handovers']} times "
                               f"and spends {sh['autonomy_time']:.3g} s in autonomy."}]
    k = getattr(getattr(sc.controller, "gains", None), "k_eta", None)
    if k is not None:
        ratio = np.abs(se.e_eta[:, 2]) / se.psi_eta[:, 2]
        after = se.t >= getattr(sc.controller, "settling_time", 0.0)
        worst = float(np.nanmax(ratio[after])) if np.any(after) else float("nan")
        figs.append({"id": f"{_anchor(name)}-err", "kind": "detail", "svg": figures.error_ratio(
            se.t, se.e_eta[:, 2], se.psi_eta[:, 2], k, f"{name}: |e| / psi in autonomy mode"),
            "caption": head + f"autonomy-mode error over its envelope; largest |e|/psi after T: {worst:.3g} "
                              f"against the barrier's guarantee {(2 / np.pi) * np.arctan(k):.3g}."})
    return {"facts": facts, "figures": figs}


#: the paper's Fig. 5 shows the error of the Fig. 3 (straight-line) runs, Fig. 6 that of the Fig. 4 runs
FIG56_OF = {"Fig. 3": "Fig. 5", "Fig. 4": "Fig. 6"}
#: what the paper's section IV states for Fig. 5 and 6: controller -> (bound (m), "<" or ">", measured on)
FIG56_STATED = {"Fig. 5": {"no PPC": (0.025, ">"), "classic PPC": (0.015, "<"), "FTPPC": (0.001, "<")},
                "Fig. 6": {"no PPC": (0.025, ">"), "classic PPC": (0.018, "<"), "FTPPC": (0.001, "<")}}
FIG56_CLAIMS = {"no PPC": "fig5.no-ppc", "classic PPC": "fig5.ppc", "FTPPC": "fig5.ftppc"}
#: the paper's colours: black no PPC, blue PPC, yellow FTPPC
_FIG56_COLOURS = {"no PPC": "#000000", "classic PPC": "#1f5fa8", "FTPPC": "#d4a000"}


def _fig56_figure(sc: Scenario, fig_name: str) -> dict:
    """The paper's Fig. 5 or 6 for one scenario: autonomy-mode position error of FTPPC, classic PPC and no
    PPC (the designs of the ``fig5.*`` claims) over the scenario's horizon, with the stated bounds."""
    from usv_verify.claims.closed_loop import NO_PPC_DESIGN, PPC_DESIGN
    from usv_verify.model.controller import PAPER_DESIGN

    T, settle = sc.t_final, PAPER_DESIGN.settling_time
    errors, facts = {}, {}
    for label, design in (("no PPC", NO_PPC_DESIGN), ("classic PPC", PPC_DESIGN), ("FTPPC", PAPER_DESIGN)):
        res = simulate(sc.problem(controller=design), Mode.AUTO, sc.sim_options(record_every=1))
        t, e = res.series.t, res.series.e_eta[:, 0, :2]
        err = np.abs(e).max(axis=1)
        after = t >= settle
        errors[label] = (err, _FIG56_COLOURS[label])
        facts[label] = {"max_all": float(np.nanmax(err)), "max_after_T": float(np.nanmax(err[after])),
                        "status": res.status[0].value}
    bounds = {f"{lbl}: paper {op} {b:g} m": (b, _FIG56_COLOURS[lbl])
              for lbl, (b, op) in FIG56_STATED[fig_name].items()}
    svg = figures.tracking_error_strategies(t, errors, bounds, settle, f"{fig_name} ({sc.name}): tracking error")
    caption = (f"{fig_name} reproduced on {sc.name}, autonomy mode, {T:g} s (the scenario's horizon): max |e| "
               + "; ".join(f"{lbl} {fmt_length(f['max_all'])} over the run, {fmt_length(f['max_after_T'])} after T"
                           for lbl, f in facts.items()) + ".")
    return {"facts": {"figure": fig_name, "scenario": sc.name, "horizon": T, "settle": settle, "runs": facts},
            "figures": [{"id": f"{_anchor(fig_name)}-{_anchor(sc.name)}", "kind": "fig56", "svg": svg,
                         "caption": caption}]}


def _figure_tasks(scenarios: list[Scenario], paper: bool) -> list[tuple]:
    """(function, *args) for every simulation-backed figure: each scenario's own, and with the paper's
    scenarios the Fig. 5-6 reproduction on the first scenario of Fig. 3 and of Fig. 4."""
    tasks: list[tuple] = [(_scenario_figures, sc) for sc in scenarios]
    if paper:
        firsts = {}
        for sc in scenarios:
            if sc.figure in FIG56_OF:
                firsts.setdefault(FIG56_OF[sc.figure], sc)
        tasks.extend((_fig56_figure, sc, fig) for fig, sc in sorted(firsts.items()))
    return tasks


# -- figures: drawn from the claims' evidence ------------------------------------------------------

def _closest_approach_figure(runs: list[ClaimRun]) -> dict | None:
    rows: dict[str, list] = {}
    for r in runs:
        ev, tags = r.result.evidence, r.claim.tags
        if "study:invariance" in tags and "smallest_margin" in ev and "study:robustness" not in tags:
            label = str(ev.get("scenario") or r.claim.tag("set") or r.claim.id)
            variant = r.claim.tag("reading") or r.claim.id
            rows.setdefault(label, []).append((variant, _num(ev["smallest_margin"]), _num(ev.get("inter_step_slack")),
                                               r.result.verdict is not Verdict.FALSIFIED))
    if not rows:
        return None
    return {"id": "closest-approach", "kind": "campaign", "caption": (
        "Closest approach to the boundary of P_a found by each invariance campaign, per scenario and reading "
        "(one colour per reading); the grey bar is +- the inter-step slack dt max|V|: a closest approach inside "
        "it cannot exclude an exit between plant steps (verdict inconclusive)."),
        "svg": figures.closest_approach_dots(rows, "closest approach per scenario and reading")}


def _margins_figure(runs: list[ClaimRun]) -> dict | None:
    by_id = {r.claim.id: r.result.evidence for r in runs}
    cont = (by_id.get("margins.settled") or {}).get("continuous") or {}
    chans = [c for c in cont.get("channels", []) if isinstance(c, dict) and "phase_margin_deg" in c]
    if not chans:
        return None
    names = [c["channel"] for c in chans]
    loops = {"continuous": ([_num(c.get("gain_margin_low")) for c in chans],
                            [_num(c.get("phase_margin_deg")) for c in chans])}
    for s in (by_id.get("margins.sampled") or {}).get("sampled", []) or []:
        ch = ((s.get("margins") or {}).get("channels") or {}) if isinstance(s, dict) else {}
        if all(n in ch for n in names):
            loops[f"sampled {s.get('h_ms'):g} ms"] = ([_num(ch[n].get("gain_margin_low")) for n in names],
                                                      [_num(ch[n].get("phase_margin_deg")) for n in names])
    targets = (by_id.get("margins.settled") or {}).get("targets") or {}
    low = (targets.get("gain_factor_range") or [None])[0]
    return {"id": "margins", "kind": "campaign", "caption": (
        "Loop-at-a-time margins at the plant input (margins.settled, margins.sampled): the factor the loop gain "
        "may fall to before instability, and the phase margin, against the engineering targets (dashed)."),
        "svg": figures.margins_chart(names, loops, "margins of the settled loop", gain_target=low,
                                     phase_target=targets.get("phase_margin_deg"))}


def _handover_figures(runs: list[ClaimRun], scenarios, ctx: RunContext) -> list[dict]:
    """The autonomy-only path from each failing hand-over state, drawn over the set, for every
    scenario whose ``thm3.autonomy-after-handover`` claim came out falsified in this run. The paths are
    recomputed here by the claim's own deterministic analysis at the same budget (the claims may have run
    in other processes), so the figure shows the states the claim's verdict rests on."""
    from usv_verify.output.handover_figures import handover_figure_for
    failed = {r.claim.tag("set") for r in runs
              if r.claim.family == "thm3.autonomy-after-handover" and r.result.verdict is Verdict.FALSIFIED}
    out = []
    for sc in scenarios:
        if {sc.polytope.name, sc.name} & failed:
            fig = handover_figure_for(sc, ctx)
            if fig is not None:
                out.append({"full": True, **fig})
    return out


def _claim_figures(runs: list[ClaimRun]) -> list[dict]:
    out = [f for f in (_closest_approach_figure(runs), _margins_figure(runs)) if f is not None]
    samples: dict[str, dict[str, list]] = {}
    for r in runs:
        ms = r.result.evidence.get("margins_sample")
        if ms and not is_baseline(r):
            samples.setdefault(r.claim.tag("set") or "-", {})[r.claim.tag("reading") or r.claim.id] = ms
    if samples:
        out.append({"id": "closest-approach-hist", "kind": "campaign", "full": True, "caption": (
            "Distribution of the closest approach of every adversarial trajectory, one panel per set, one colour "
            "per reading."), "svg": figures.closest_approach_hist(samples, "closest approach of every trajectory")})
    return out


# -- numbers and labels ---------------------------------------------------------------------------

def _num(x) -> float:
    """A float from an evidence value (``"inf"``/``"nan"`` strings as written by :func:`_json_safe`)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def fmt_length(x: float) -> str:
    """A length in metres, in mm below 0.1 m: ``0.00315`` -> ``3.15 mm``, ``-2.51`` -> ``-2.51 m``."""
    x = _num(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x * 1e3:.3g} mm" if abs(x) < 0.1 else f"{x:.3g} m"


def fmt_number(x, unit: str = "") -> str:
    """A number with its unit, 4 significant digits; lengths in m through :func:`fmt_length`."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return f"{x:,}" + (f" {unit}" if unit else "")
    v = _num(x)
    if unit == "m" and math.isfinite(v):
        return fmt_length(v)
    text = {math.inf: "infinite", -math.inf: "minus infinite"}.get(v, "not a number" if v != v else f"{v:.4g}")
    return text + (f" {unit}" if unit and math.isfinite(v) else "")


#: evidence fields shown under a readable label (label, unit of the stored value); other fields get their
#: name in words (:func:`evidence_label`); the raw JSON stays available, collapsed, under each claim
EVIDENCE_LABELS: dict[str, tuple[str, str]] = {
    "n_cases": ("distinct cases", ""), "n_calls": ("test calls", ""), "domain": ("domain searched", ""),
    "distribution": ("sampling distribution", ""), "profile": ("profile", ""),
    "violation_probability_upper_95": ("p(violation), 95 % upper bound", ""),
    "n_trajectories": ("adversarial trajectories", ""), "budget": ("trajectory budget", ""),
    "n_simulations": ("simulations", ""), "scenario": ("scenario", ""), "variant": ("reading", ""),
    "found_by": ("found by", ""), "smallest_margin": ("closest approach to the boundary", "m"),
    "robustness": ("robustness (signed margin)", "m"), "halved_step_margin": ("closest approach at dt/2", "m"),
    "halved_step_status": ("status at dt/2", ""), "inter_step_slack": ("inter-step slack dt max|V|", "m"),
    "first_violation_at": ("trajectories to the first counterexample", ""), "seconds": ("wall time", "s"),
    "period_ladder": ("controller-period ladder", ""), "counterexample_ladders": ("ladders of each counterexample", ""),
    "families": ("adversary families", ""), "search": ("search", ""), "horizon": ("horizon searched", "s"),
    "first": ("first counterexample", ""), "deepest": ("deepest run", ""),
    "deepest_defined": ("deepest exit with the loop defined", ""), "deepest_margin": ("deepest margin", "m"),
    "design": ("initial design (independent draws)", ""),
    "trajectories_per_second": ("campaign throughput", "trajectories/s"), "ladder": ("robustness ladder", ""),
    "stops_holding_at": ("stops holding at", ""), "parameter": ("parameter varied", ""),
    "per_scenario": ("per scenario", ""), "failing_scenarios": ("failing scenarios", ""),
    "settling_time_T": ("settling time T", "s"), "psi_T": ("envelope at T", "m"),
    "guaranteed_bound_after_T": ("barrier's guarantee after T", "m"), "max_err_after_T_passing": (
        "largest error after T (passing runs)", "m"), "peak_tau_passing_max": ("peak force (passing runs)", "N"),
    "t_final": ("horizon", "s"), "dt": ("plant step", "s"), "n_scenarios": ("scenarios simulated", ""),
    "n_failed": ("scenarios failing", ""), "status_counts": ("run statuses", ""), "breaches": ("breaches", ""),
    "witness_at_half_dt": ("witness at dt/2", ""), "polytope": ("set", ""), "m": ("constraints m", ""),
    "n": ("dimension n", ""), "solver": ("solver", ""), "n_lps": ("linear programs solved", ""),
    "point": ("interior point", ""), "inscribed_radius_lp": ("inscribed ball radius", "m"),
    "exact_verification": ("exact re-verification", ""), "solver_warnings": ("solver warnings", ""),
    "box_lower": ("box, lower corner", ""), "box_upper": ("box, upper corner", ""),
    "unbounded_coordinate": ("unbounded direction", ""), "lp_status": ("LP status", ""),
    "max_active": ("most active constraints", ""), "max_violated": ("most violated constraints", ""),
    "b2": ("switch threshold b2", "m"), "critical_b2": ("critical b2", "m"), "n_groups": ("groups N_c", ""),
    "min_damping": ("least damping", ""), "w_min_damping": ("at frequency", "rad/s"),
    "spectral_abscissa": ("spectral abscissa", "1/s"), "critical_period_ms": ("critical controller period", "ms"),
    "closed_loop_poles": ("closed-loop poles", ""), "witness_eigenvalue": ("unstable eigenvalue", ""),
    "targets": ("targets", ""), "strength_note": ("strength", ""), "note": ("note", ""),
    "skipped_by_profile": ("not run in profile", ""), "runs": ("runs", ""), "T_exact": ("T exactly", "s"),
    "T_decimal": ("T", "s"), "printed": ("printed value", ""), "downgraded_from": ("downgraded from", ""),
}


def evidence_label(key: str) -> str:
    """The readable label of an evidence field (:data:`EVIDENCE_LABELS`, else the field name in words)."""
    hit = EVIDENCE_LABELS.get(key)
    return hit[0] if hit else key.replace("_", " ")


def _unit_of(key: str) -> str:
    hit = EVIDENCE_LABELS.get(key)
    if hit:
        return hit[1]
    for suffix, unit in (("_ms", "ms"), ("_deg", "deg"), ("_db", "dB"), ("_s", "s"), ("_m", "m")):
        if key.lower().endswith(suffix):
            return unit
    return ""


def fmt_value(key: str, v, depth: int = 0) -> str:
    """An evidence value in words and numbers with units; lists and records summarized (the raw JSON below
    each claim has them in full)."""
    unit = _unit_of(key)
    if v is None:
        return "none"
    if isinstance(v, (bool, int, float)):
        return fmt_number(v, unit)
    if isinstance(v, str):
        return fmt_number(v, unit) if v in ("inf", "-inf", "nan") else v
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            if len(v) <= 8:
                return "[" + ", ".join(fmt_number(x) for x in v) + "]" + (f" {unit}" if unit else "")
            return f"{len(v)} values from {fmt_number(min(v), unit)} to {fmt_number(max(v), unit)}"
        if len(v) <= 6 and all(isinstance(x, str) for x in v):
            return ", ".join(v)
        return f"{len(v)} entries (in the raw JSON)"
    if isinstance(v, dict):
        if depth == 0 and len(v) <= 10:
            return "; ".join(f"{evidence_label(k)}: {fmt_value(k, x, 1)}" for k, x in v.items())
        return f"{len(v)} fields (in the raw JSON)"
    return str(v)


def evidence_rows(evidence: dict) -> list[tuple[str, str]]:
    """(label, formatted value) for the evidence table of one claim (no raw field names, no cut-off text)."""
    return [(evidence_label(k), fmt_value(k, v)) for k, v in evidence.items()
            if k not in ("margins_sample", "traceback")]


# -- results and environment -------------------------------------------------------------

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
      ``thm3.invariance*`` evidence);
    * ``claims[*].evidence`` ... ``trajectories_per_second`` at any depth -- a campaign's throughput.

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
    """The results' one JSON encoding (non-finite numbers as "nan", "inf", "-inf": docs/results.schema.json)."""
    from usv_verify.claims.runner import jsonable
    return jsonable(x)


# -- rendering -----------------------------------------------------------------------------

def _ledger_html() -> str:
    path = Path(__file__).resolve().parents[2] / "docs" / "interpretations.md"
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
            m = re.match(r"\*\*(I-\d+)", text) or re.match(r"[-*] \*\*(I-\d+)", text)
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


def _href(path: Path, out_dir: Path) -> str:
    """A link from the report (in ``out_dir``) to ``path``, relative, with '/' separators."""
    return Path(path).resolve().relative_to(Path(out_dir).resolve()).as_posix()


def _rerun_command(claim_id: str, doc: dict) -> str:
    """The command that runs one claim again with the report's profile (and scenario files)."""
    import shlex
    files = "".join(f" --config {shlex.quote(c['source'])}" for c in doc["config"]
                    if not str(c["source"]).startswith("embedded:"))
    return f"usv-verify claims --only {shlex.quote(claim_id)} --profile {doc['profile']}{files}"


def _replay_for(r: ClaimRun, witness: Path | None, doc: dict) -> str | None:
    """The finding's command: replay the written witness file; regenerate and replay a witness (no file);
    run the claim again (no witness: an unexpected verdict that is not a falsification); ``None`` when the
    claim has no replay (its witness is the evidence itself)."""
    if r.result.witness is None:
        return _rerun_command(r.claim.id, doc)
    if r.claim.replay is None:
        return None
    return replay_command(r.claim.id, witness)


def _claim_entry(r: ClaimRun, witness: Path | None, out_dir: Path, doc: dict) -> dict:
    """Everything the page shows of one claim: the row, and the evidence collapsed under it."""
    ev = r.result.evidence
    bound = ev.get("violation_probability_upper_95")
    strength = r.result.strength.value if r.result.strength is not None else "unstated"
    entry = {
        "id": r.claim.id, "anchor": _anchor(r.claim.id), "group": claim_group(r.claim), "source": r.claim.source,
        "statement": r.claim.statement, "reading": r.claim.reading, "method": r.claim.method.value,
        "verdict": r.result.verdict.value, "strength": strength, "expected": r.claim.expected.value,
        "matches": r.matches_expected, "gated": r.claim.gated, "summary": r.result.summary,
        "seconds": f"{r.seconds:.2f} s", "distribution": ev.get("distribution"),
        "coverage": (f"{ev['n_cases']} distinct cases" + (f" over {ev['domain']}" if ev.get("domain") else ""))
        if "n_cases" in ev else None,
        "bound": None if bound is None else f"p(violation) <= {fmt_number(bound)} (95 %, n = {ev['n_cases']})",
        "rows": evidence_rows(ev), "raw": json.dumps(_json_safe(ev), indent=1, allow_nan=False),
        "witness_raw": json.dumps(_json_safe(r.result.witness), indent=1) if r.result.witness else None,
        "witness_href": _href(witness, out_dir) if witness is not None else None,
        "replay": _replay_for(r, witness, doc),
    }
    entry["search"] = " ".join([r.claim.id, r.claim.source, r.claim.statement, r.result.summary,
                                entry["verdict"], entry["strength"]]).lower()
    return entry


def _group_models(entries: list[dict]) -> list[dict]:
    """The claim groups in page order (empty groups left out), each with its verdict counts."""
    titles = dict(CLAIM_GROUPS) | {OTHER_GROUP[0]: OTHER_GROUP[1]}
    out = []
    for key, title in titles.items():
        members = [e for e in entries if e["group"] == key]
        if members:
            counts = {v: sum(e["verdict"] == v for e in members) for v in VERDICT_ORDER}
            out.append({"key": key, "title": title, "claims": members,
                        "counts": {v: n for v, n in counts.items() if n},
                        "unexpected": sum(not e["matches"] for e in members)})
    return out


def _exit_text(d: dict) -> str:
    """One exit of an invariance campaign's evidence (``deepest`` or ``deepest_defined``) in words, with
    its controller-period ladder."""
    margin, t = d.get("margin"), d.get("t")
    if d.get("loop_broke"):
        what = f"the closed loop breaks ({d.get('status')}) at t = {t:.4g} s"
    elif isinstance(margin, (int, float)) and margin < 0:
        face = (d.get("face") or {}).get("constraint", "")
        what = f"out by {-margin * 1e3:.3g} mm at t = {t:.4g} s on {face}"
    else:
        return f"closest approach {margin * 1e3:.3g} mm (no exit)" if isinstance(margin, (int, float)) else ""
    lad = d.get("period_ladder") or {}
    return f"{what} (period ladder: {lad.get('finding', 'not run')})"


def deepest_line(evidence: dict) -> str:
    """The deepest exit an invariance campaign found, and the deepest with the closed loop defined when
    that differs (empty for other claims)."""
    d = evidence.get("deepest")
    if not isinstance(d, dict):
        return ""
    line = f"deepest: {_exit_text(d)}"
    dd = evidence.get("deepest_defined")
    if isinstance(dd, dict) and dd is not d and dd.get("simulations") != d.get("simulations"):
        line += f". Deepest with the loop defined: {_exit_text(dd)}"
    return line


def _finding_models(runs: list[ClaimRun], entries: dict[str, dict]) -> list[dict]:
    out = []
    for r in report_findings(runs):
        e = entries[r.claim.id]
        out.append({**e, "category": finding_category(r), "headline": headline(r.result.summary),
                    "deepest": deepest_line(r.result.evidence), "unexpected": not r.matches_expected})
    return out


def _claim_link(runs_by_id: dict, cid: str) -> dict | None:
    r = runs_by_id.get(cid)
    if r is None:
        return None
    return {"id": cid, "anchor": _anchor(cid), "verdict": r.result.verdict.value,
            "headline": headline(r.result.summary)}


#: what the paper's section IV states for its Fig. 3 and 4 (the trajectory figures)
PAPER_FIG34 = {
    "Fig. 3": "Straight-line tracking in the convex set P_a1 (eq. 49) and the concave set P_a2 (eq. 50)",
    "Fig. 4": "Tracking a curve in the convex set P_a3 (eq. 51) and the concave set P_a4 (eq. 52)",
}
PAPER_FIG34_STATES = (
    ("human", "the red line (human input only) violates the constraints"),
    ("shared", "the blue line (shared controller) shows no apparent violation, also near the boundary"),
    ("tracking", "the adaptive shared controller also enhances tracking performance"),
)


def _fig34_rows(facts_list: list[dict], runs_by_id: dict) -> list[dict]:
    rows = []
    for key, stated in PAPER_FIG34_STATES:
        found, links = [], []
        for f in facts_list:
            s = f["set"]
            if key == "tracking":
                found.append(f"{f['scenario']}: position error to the reference at {f['horizon']:g} s: human only "
                             f"{fmt_length(f['human']['final_position_error'])}, shared "
                             f"{fmt_length(f['shared']['final_position_error'])}")
                continue
            label = "human only" if key == "human" else "shared"
            found.append(f"{f['scenario']}: {_run_words(label, f[key], s)}")
            links.append(_claim_link(runs_by_id, f"thm3.invariance{'.human-only' if key == 'human' else ''}/{s}"))
        rows.append({"stated": stated, "found": found, "claims": [c for c in links if c]})
    return rows


def _fig56_rows(facts: dict, runs_by_id: dict) -> list[dict]:
    rows = []
    for label, (bound, op) in FIG56_STATED[facts["figure"]].items():
        f = facts["runs"][label]
        what = "max |e| over the run" if op == ">" else "max |e| after T"
        got = f["max_all"] if op == ">" else f["max_after_T"]
        rows.append({"stated": f"{label}: |e| {op} {fmt_length(bound)}",
                     "found": [f"{facts['scenario']}: {what} = {fmt_length(got)} ({'as stated' if (got > bound if op == '>' else got < bound) else 'not as stated'})"],
                     "claims": [c for c in [_claim_link(runs_by_id, FIG56_CLAIMS[label])] if c]})
    return rows


def _paper_figure_models(results: list[dict], runs_by_id: dict) -> list[dict]:
    """The paper's Fig. 3-6 side by side with what the paper states and what this run found."""
    out = []
    for fig, title in PAPER_FIG34.items():
        parts = [r for r in results if r["facts"].get("figure") == fig and "human" in r["facts"]]
        if parts:
            out.append({"name": fig, "title": f"{fig}: {title}",
                        "figures": [f for r in parts for f in r["figures"] if f["kind"] == "xy"],
                        "rows": _fig34_rows([r["facts"] for r in parts], runs_by_id)})
    for r in results:
        f = r["facts"]
        if "runs" in f:
            out.append({"name": f["figure"], "title": f"{f['figure']}: tracking error e_eta with different control "
                                                      f"strategies", "figures": r["figures"],
                        "rows": _fig56_rows(f, runs_by_id)})
    # Fig. 5 and 6 side by side, as one block
    f56 = [m for m in out if m["name"] in ("Fig. 5", "Fig. 6")]
    if len(f56) == 2:
        merged = {"name": "Fig. 5-6", "title": "Fig. 5 and 6: tracking error e_eta with different control strategies",
                  "figures": f56[0]["figures"] + f56[1]["figures"],
                  "rows": [{"stated": f"{m['name']}, {row['stated']}", "found": row["found"], "claims": row["claims"]}
                           for m in f56 for row in m["rows"]]}
        out = [m for m in out if m not in f56] + [merged]
    return out


def _repro_rows(doc: dict) -> list[tuple[str, str]]:
    env = doc["environment"]
    return [("usv-verify", env["usv_verify"]), ("python", env["python"]), ("platform", env["platform"]),
            *[(k, v) for k, v in env["packages"].items()], ("git commit", env["git_commit"] or "not available"),
            ("simulation engine", env["engine"]), ("profile", doc["profile"]), ("seed", doc["seed"]),
            *[(f"config {c['name']}", f"{c['source']} sha256={c['sha256']}") for c in doc["config"]],
            ("wall time", f"{doc['wall_time_s']} s"), ("generated", doc["generated_at"])]


def _render(doc: dict, runs: list[ClaimRun], fig_results: list[dict], claim_figs: list[dict], scenarios,
            witnesses: dict[str, Path], out_dir: Path) -> str:
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("usv_verify.output", "templates"),
                             autoescape=jinja2.select_autoescape(default=True, default_for_string=True))
    entries = {r.claim.id: _claim_entry(r, witnesses.get(r.claim.id), out_dir, doc) for r in runs}
    runs_by_id = {r.claim.id: r for r in runs}
    skipped = [entries[r.claim.id] for r in runs if _skipped(r)]
    baselines = [entries[r.claim.id] for r in runs if is_baseline(r) and r.result.verdict is Verdict.FALSIFIED]
    shipped = all(str(c["source"]).startswith("embedded:") for c in doc["config"])  # the paper's own scenarios
    paper = _paper_figure_models(fig_results, runs_by_id) if shipped else []
    shown = {f["id"] for m in paper for f in m["figures"]}
    scenario_figs = [f for r in fig_results if "human" in r["facts"] for f in r["figures"] if f["id"] not in shown]
    return env.get_template("report.html.j2").render(
        profile=doc["profile"], generated_at=doc["generated_at"], scenarios=[s.name for s in scenarios],
        verdict_order=VERDICT_ORDER, counts=doc["counts"], gate=doc["gate"],
        findings=_finding_models(runs, entries), skipped=skipped, baselines=baselines,
        groups=_group_models(list(entries.values())), paper_figures=paper,
        scenario_figures=scenario_figs, claim_figures=claim_figs, ledger_html=_ledger_html(),
        repro=_repro_rows(doc), n_claims=len(runs),
        scenario_rows=[{"name": s.name, "figure": s.figure, "set": s.polytope.name,
                        "switch": f"{s.switch.b1:g}, {s.switch.b2:g}", "t_final": f"{s.t_final:g} s",
                        "description": s.description} for s in scenarios])


def _run_parallel(claims: list[str], ctx: RunContext, workers: int | None, progress, fig_tasks: list):
    """The registered claims and the scenario figures on a process pool (serially for one worker):
    :func:`usv_verify.claims.parallel.run_claims_parallel`, which keeps the claims of one ``share:`` tag
    in one process and queues the figure tasks after the heavy groups. Results do not depend on the order
    or the grouping (every check is deterministic and the caches are keyed by the values they compute from)."""
    from usv_verify.claims.parallel import run_claims_parallel
    return run_claims_parallel(claims, ctx, workers=workers, progress=progress, extra=fig_tasks)


def _paper_inputs(configs) -> tuple[list[Scenario], list, list[dict]]:
    """The scenarios, the claims (registered ids, or the scenario files' own claims) and the config records."""
    if configs:
        return ([c.scenario for c in configs], user_claims(configs),
                [{"name": c.scenario.name, "source": str(c.source), "sha256": c.sha256} for c in configs])
    docs = []
    for name in PAPER_SCENARIOS:
        text = resources.files("usv_verify.scenarios").joinpath("files", f"{name}.toml").read_bytes()
        docs.append({"name": name, "source": f"embedded:{name}.toml", "sha256": hashlib.sha256(text).hexdigest()})
    return list(PAPER_SCENARIOS.values()), claim_ids(), docs


def build_report(configs=None, run: RunContext | Budget | str | None = None, out_dir: Path | str = "reports",
                 progress: Callable[[int, int, str], None] | None = None,
                 workers: int | None = None) -> ReportOutcome:
    """Run the claims (the registry for the paper scenarios, or the scenario files' own claims) in the
    context ``run`` (a :class:`RunContext`, or a budget or profile name for a fresh one), draw the
    figures, and write into ``out_dir``: each falsified claim's witness under ``witnesses/``, then
    ``results.json`` and ``safety-report.html``."""
    t0 = time.perf_counter()
    ctx = as_context(run)
    budget = ctx.budget
    progress = progress if progress is not None else ctx.progress
    configs = list(configs or [])
    scenarios, claims, cfg_docs = _paper_inputs(configs)
    fig_tasks = _figure_tasks(scenarios, paper=not configs)
    if configs:  # user claims are closures: they run in this process
        runs = run_claims(claims, ctx, progress=progress)
        fig_results = [fn(*args) for fn, *args in fig_tasks]
    else:
        runs, fig_results = _run_parallel(claims, ctx, workers, progress, fig_tasks)
    gate = gate_outcome(runs, budget, configs)
    claim_figs = _claim_figures(runs) + _handover_figures(runs, scenarios, ctx)
    figure_ids = [f["id"] for r in fig_results for f in r["figures"]] + [f["id"] for f in claim_figs]
    wall = time.perf_counter() - t0
    doc = _json_safe(results_document(runs, gate, budget=budget, configs=cfg_docs, scenarios=scenarios,
                                      wall_time=wall, figure_ids=figure_ids))
    out = Path(out_dir)
    files = witness_files(runs, out)
    witnesses = {cid: p for cid, (p, _) in files.items()}
    html_text = _render(doc, runs, fig_results, claim_figs, scenarios, witnesses, out)
    json_path, html_path = out / "results.json", out / "safety-report.html"
    # the witnesses, results.json and the page are replaced together, or none of them
    write_pair_atomic({**{p: text for p, text in files.values()},
                       json_path: json.dumps(doc, indent=1, sort_keys=False, allow_nan=False), html_path: html_text})
    _remove_stale_witnesses(out, list(witnesses.values()))
    return ReportOutcome(html_path=html_path, json_path=json_path, gate=gate, counts=doc["counts"],
                         wall_time=wall, results=doc, runs=tuple(runs), witnesses=witnesses)
