"""The user's own requirements (``[[requirement]]`` of a scenario file) as claims ``req.<id>/<scenario>``.

Each requirement is an STL formula over the closed loop's signals
(:mod:`usv_verify.scenarios.stl_syntax`, monitored by :mod:`usv_verify.analyses.stl`). Its claim is
checked by the campaign of the invariance claims (:mod:`usv_verify.claims.campaign`) whose target is
the requirement's quantitative robustness (a custom per-trajectory objective):

* mode ``shared`` or ``human``: every arm of the invariance campaign
  (:func:`usv_verify.analyses.multiscale.default_arms`: the closed-loop policy human, a pulse, a step
  and piecewise-constant levers from 3 to 48 segments), initial states in P_a and R_s, the scenario's
  own case first;
* mode ``auto``: the joystick plays no part; the search is over the initial states of the same
  domain (a one-segment lever family whose levers have no effect).

The file's ``[simulation]`` table sets the runs: horizon ``t_final``, plant step ``dt`` and
controller period ``dt * control_every`` (the monitor samples at every controller sample). The
consistent reading of the shared law (envelope restarted at a handover, ``u_s = k u_h + (1-k) tau``).
Budget: a quarter of the profile's invariance budget (at least 64 trajectories), shared by the arms
by the campaign's bandit, stopping at the first counterexample.

A trajectory's objective is the requirement's robustness at t = 0; a run whose closed loop stopped
(precondition failed, barrier breached, diverged) counts as violating (``min(robustness, -1)``, as
the invariance search does; ledger I-61), and a run whose robustness is undefined (NaN: it reads a
signal where it is not defined) is set aside and counted.

Verdicts: ``falsified`` when the decisive run violates and keeps violating with the plant step
halved (controller period kept), with a replayable witness; ``inconclusive`` when the violation
vanishes with the halved step, when the robustness is exactly 0, when some runs were undefined,
or when the formula is vacuous on the horizon; ``not-refuted`` otherwise, with the campaign's
evidence. ``error`` when the decisive run does not replay to the same robustness, or when the fast
monitor and the direct reference implementation (:func:`usv_verify.analyses.stl.reference_robustness`)
disagree on it.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from usv_verify.analyses.adversaries import InitialDomain, PiecewiseFamily, family_from_json
from usv_verify.analyses.multiscale import default_arms
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.analyses.stl import evaluate_result, reference_robustness, trace_signals
from usv_verify.scenarios.stl_syntax import reach, signals_of, to_text
from usv_verify.sim.simulator import Mode
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .campaign import Campaign, replay_run, run_campaign, variant_doc
from .registry import Claim, Method
from .runner import jsonable
from .witness import WitnessError, WitnessShape, in_range, require, vector

__all__ = ["requirement_claims", "requirement_verdict", "requirement_budget", "requirement_variant", "requirement_families",
           "run_requirement_campaign", "replay_requirement", "RequirementCampaign", "WITNESS_SHAPE", "READINGS"]

#: the ledger entries of these claims (docs/interpretations.md)
READINGS = ("I-60", "I-61", "I-62")
#: the objective of a run whose robustness is undefined (NaN): set aside, never the decisive run
UNDEFINED = 1e12
#: objective values are clipped to +-CLIP (an empty window gives +-inf; the optimizers need finite values)
CLIP = 1e12
WITNESS_SHAPE = WitnessShape.of({"claim_id", "scenario", "variant", "requirement", "case"},
                                {"seed", "replay", "source", "sha256"})


def requirement_budget(budget) -> int:
    """Trajectories of one requirement's campaign: a quarter of the profile's invariance budget, >= 64."""
    return max(64, budget.invariance_trajectories // 4)


def requirement_variant(sc, req) -> Variant:
    """The runs of a requirement: its mode, the consistent reading, the file's step and controller period."""
    return Variant(name=f"requirement-{req.mode}", mode=Mode(req.mode), dt=sc.dt, control_every=sc.control_every)


def auto_domain(sc) -> InitialDomain:
    """Initial states of an ``auto`` campaign: around the reference's start, offsets up to twice the
    scenario's own offset from ``eta_d(0)`` and speeds up to twice its own (each at least 1e-3): the
    autonomy's precondition (Remark 6 at t = 0) limits how far from the reference it may start."""
    eta_d0, _ = sc.reference.evaluate(0.0)
    off = np.maximum(2.0 * np.abs(np.asarray(sc.eta0) - eta_d0[0]), 1e-3)
    spd = np.maximum(2.0 * np.abs(np.asarray(sc.V0)), 1e-3)
    return InitialDomain(init_offset=tuple(float(v) for v in off), init_speed=tuple(float(v) for v in spd))


def requirement_families(sc, req) -> tuple:
    """``auto``: one family of initial states (its one lever segment has no effect); otherwise every
    arm of the invariance campaign over the file's horizon (:func:`~usv_verify.analyses.multiscale.default_arms`)."""
    if req.mode == "auto":
        return (PiecewiseFamily(horizon=sc.t_final, n_segments=1, init=auto_domain(sc)),)
    return default_arms(sc.t_final)


@dataclass
class _Tally:
    """What the objective saw, over every simulated run of a campaign."""

    runs: int = 0
    undefined: int = 0
    broken: int = 0
    vacuous: int = 0
    outside_premise: int = 0


def _objective(formula, tally: _Tally, auto: bool = False):
    """The per-run objective. In ``auto`` mode a run whose autonomy refuses to start (precondition
    failed at t = 0: Remark 6) is outside the claim's premise: set aside like an undefined run."""
    def f(res) -> np.ndarray:
        tr = evaluate_result(formula, res)
        val = tr.value.copy()
        broken = tr.broken.copy()
        premise = np.zeros_like(broken)
        if auto:
            premise = np.array([st.value == "precondition_failed" for st in res.status]) & (res.t_stop <= 0.0)
            broken &= ~premise
        und = (np.isnan(val) & ~broken) | premise
        tally.runs += val.size
        tally.outside_premise += int(premise.sum())
        tally.undefined += int((und & ~premise).sum())
        tally.broken += int(broken.sum())
        tally.vacuous += int(np.sum(np.isposinf(val) & ~broken & ~premise))
        val = np.where(broken, np.fmin(val, -1.0), val)
        val = np.where(und, UNDEFINED, val)
        return np.clip(val, -CLIP, CLIP)
    return f


@dataclass
class RequirementCampaign:
    """The campaign (:class:`~usv_verify.claims.campaign.Campaign`: the scenario's own case, then the
    multiscale search on the requirement's robustness) with the tally of what its objective saw."""

    campaign: Campaign
    tally: _Tally = field(default_factory=_Tally)

    @property
    def n_trajectories(self) -> int:
        return self.campaign.n_trajectories

    @property
    def n_design(self) -> int:
        """Independent draws of the initial design."""
        return self.campaign.n_design

    @property
    def seconds(self) -> float:
        return self.campaign.seconds

    def best(self) -> tuple[float, dict, str]:
        best = self.campaign.best()
        found_by = "scenario-case" if best.found_by == "paper-grid" else best.found_by
        return best.robustness, best.case, found_by

    def to_json(self) -> dict:
        return {**self.campaign.to_json(), "design": self.campaign.design(),
                "runs_undefined": self.tally.undefined, "runs_broken": self.tally.broken,
                "runs_outside_premise": self.tally.outside_premise}


def run_requirement_campaign(sc, req, n_trajectories: int, seed: int) -> RequirementCampaign:
    """The campaign of the invariance claims (:func:`~usv_verify.claims.campaign.run_campaign`) on the
    requirement's robustness, over the file's horizon, stopping at the first violation."""
    tally = _Tally()
    camp = run_campaign(sc, requirement_variant(sc, req), int(n_trajectories), seed, float(sc.t_final),
                        arms=requirement_families(sc, req), deep_share=0.0,
                        trace_robustness=_objective(req.formula, tally, auto=req.mode == "auto"))
    return RequirementCampaign(campaign=camp, tally=tally)


def replay_requirement(sc, req, case: dict, refine: int = 1):
    """Re-simulate one case (its family and unit point) and re-evaluate the requirement:
    ``(objective value, robustness at t = 0, SimResult)``."""
    res = replay_run(sc, requirement_variant(sc, req), case, refine=refine, keep_series=True)
    tr = evaluate_result(req.formula, res)
    value = float(_objective(req.formula, _Tally(), auto=req.mode == "auto")(res)[0])
    return value, float(tr.value[0]), res


def _same(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def _reference_check(req, res, fast: float) -> float:
    """The decisive run's robustness by the direct reference implementation (must equal the monitor's)."""
    tr = evaluate_result(req.formula, res)
    n = int(tr.length[0])
    sig = {k: v[0, :n] for k, v in trace_signals(res.series, signals_of(req.formula)).items()}
    return float(reference_robustness(req.formula, sig, tr.period)[0]) if n else math.nan


def requirement_verdict(claim_id: str, sc, req, budget, *, source: str = "", sha256: str = "") -> CheckResult:
    """Search, replay the decisive run, check the monitor against the reference on it, confirm a
    violation with the plant step halved, and turn it into a verdict (see the module docstring)."""
    n = requirement_budget(budget)
    seed = budget.seed + zlib.crc32(req.id.encode()) % 100_000
    camp = run_requirement_campaign(sc, req, n, seed)
    rob, case, found_by = camp.best()
    variant = requirement_variant(sc, req)
    value, rho, res = replay_requirement(sc, req, case)
    evidence = {"requirement": {"id": req.id, "mode": req.mode, "stl": req.stl, "parsed": to_text(req.formula)},
                "scenario": sc.name, "variant": variant_doc(variant), "n_trajectories": camp.n_trajectories,
                "n_simulations": camp.n_trajectories, "budget": n, "search": camp.to_json(), "found_by": found_by,
                "robustness": rob, "robustness_at_t0": rho, "status": res.status[0].value,
                "families": [f.to_json() for f in requirement_families(sc, req)],
                "monitor_period": sc.dt * sc.control_every, "formula_reach_s": reach(req.formula),
                "horizon": sc.t_final, "seconds": round(camp.seconds, 2)}
    if not _same(value, rob):
        return CheckResult(claim_id=claim_id, verdict=Verdict.ERROR, evidence=evidence,
                           summary=f"the decisive run does not replay: robustness {rob:.6g} in the search, "
                                   f"{value:.6g} on replay")
    ref = _reference_check(req, res, rho)
    evidence["reference_robustness"] = ref
    if not _same(ref, rho):
        return CheckResult(claim_id=claim_id, verdict=Verdict.ERROR, evidence=evidence,
                           summary=f"the monitor gives robustness {rho:.12g} on the decisive run, the direct "
                                   f"reference implementation {ref:.12g}: the monitor is wrong")
    what = f"{sc.name} ({req.mode}): {req.stl}"
    if rob < 0:
        return _falsified(claim_id, sc, req, camp, case, found_by, rho, res, evidence, what, source, sha256, budget)
    if camp.tally.vacuous and math.isinf(rho):
        return CheckResult(claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED,
                           evidence=evidence, summary=f"{what}: vacuous on the horizon {sc.t_final:g} s (robustness "
                                                      f"+inf: its windows at t = 0 hold no sample)")
    if rob >= UNDEFINED:
        return CheckResult(claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED,
                           evidence=evidence, summary=(
                               f"{what}: no run could be judged ({camp.tally.undefined} undefined, "
                               f"{camp.tally.outside_premise} outside the autonomy's precondition at t = 0)"))
    if camp.tally.undefined:
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=evidence,
            summary=(f"{what}: no violation among the defined runs, but {camp.tally.undefined} of "
                     f"{camp.tally.runs} runs read a signal where it is undefined "
                     f"({', '.join(signals_of(req.formula))}; z_* only while the autonomy is engaged)"))
    if rob == 0:
        return CheckResult(claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED,
                           evidence=evidence, summary=f"{what}: robustness exactly 0 (the boundary, where the "
                                                      f"quantitative semantics decides no strict comparison)")
    aside = camp.tally.outside_premise
    note = f"; {aside} runs outside the autonomy's precondition at t = 0 (Remark 6) set aside" if aside else ""
    design = camp.campaign.design()
    evidence.update(n_cases=max(1, camp.n_design - aside), distribution=(
        f"the campaign's initial design ({camp.n_design} independent points: {design['distribution']}); then "
        f"the arms' CMA-ES, which are not independent draws"))
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=evidence,
        summary=(f"{what}: no violation in {camp.n_trajectories} adversarial runs, monitored at every controller "
                 f"sample ({sc.dt * sc.control_every:g} s); smallest robustness {rob:.4g} (found by {found_by})"
                 f"{note}"))


def _falsified(claim_id, sc, req, camp, case, found_by, rho, res, evidence, what, source, sha256, budget):
    fine_value, fine_rho, fine_res = replay_requirement(sc, req, case, refine=2)
    evidence.update(halved_step_robustness=fine_value, halved_step_status=fine_res.status[0].value)
    status = res.status[0].value
    if fine_value >= 0:
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=evidence,
            summary=(f"{what}: a violation at dt = {sc.dt:g} s (robustness {case['robustness']:.4g}) vanishes with "
                     f"the plant step halved (robustness {fine_value:.4g}): an integration artefact?"))
    witness = {"claim_id": claim_id, "scenario": sc.name, "variant": variant_doc(requirement_variant(sc, req)),
               "requirement": {"id": req.id, "mode": req.mode, "stl": req.stl}, "case": jsonable(case),
               "seed": budget.seed,
               "replay": f"usv-verify replay --config {source if source and source != '<file>' else 'FILE.toml'} "
                         f"WITNESS.json  # claim {claim_id}"}
    if source:
        witness["source"] = source
    if sha256:
        witness["sha256"] = sha256
    why = (f"robustness {rho:.4g} < 0" if status == "ok" else
           f"the closed loop stopped ({res.messages[0]}); robustness on the run so far {rho:.4g}")
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, evidence=evidence, witness=witness,
        summary=(f"{what}: violated, {why} (found by {found_by} in {camp.n_trajectories} runs; halved step: "
                 f"{fine_value:.4g}, {fine_res.status[0].value})"))


def _replay_for(sc, req):
    def replay(witness: dict) -> CheckResult:
        value, rho, res = replay_requirement(sc, req, witness["case"])
        cid = witness["claim_id"]
        if value < 0:
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, witness=witness,
                               summary=f"replayed: {req.stl} has robustness {rho:.6g} (status "
                                       f"{res.status[0].value}): violated")
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                           evidence={"n_cases": 1, "distribution": "the one witness case", "robustness": rho},
                           summary=f"replayed: {req.stl} has robustness {rho:.6g}: not violated")
    return replay


def _validator(sc, req):
    """The witness's requirement and reading are the claim's, its case a point of one of the claim's
    families that decodes to its initial state, in P_a and R_s."""
    variant = requirement_variant(sc, req)
    fam_docs = [f.to_json() for f in requirement_families(sc, req)]

    def validate(w: dict) -> None:
        doc = require(w, "requirement", dict)
        for key, want in (("id", req.id), ("mode", req.mode), ("stl", req.stl)):
            if doc.get(key) != want:
                raise WitnessError(f"witness.requirement.{key}", f"must be {want!r}, got {doc.get(key)!r}")
        vdoc = require(w, "variant", dict)
        for key, want in variant_doc(variant).items():
            if vdoc.get(key) != want:
                raise WitnessError(f"witness.variant.{key}", f"must be {want!r}, got {vdoc.get(key)!r}")
        case = require(w, "case", dict)
        fam = require(case, "family", dict, where="witness.case")
        if fam not in fam_docs:
            raise WitnessError("witness.case.family", f"must be one of the claim's families {fam_docs}")
        family = family_from_json(fam)
        x = vector(case, "x", family.dimension, where="witness.case")
        for i, u in enumerate(x):
            in_range(u, -1.0, 1.0, f"witness.case.x[{i}]")
        psc = variant.scenario(sc)
        cases = family.decode(psc, np.asarray(x)[None])
        for key, got in (("eta0", cases.eta0[0]), ("V0", cases.V0[0])):
            given = np.asarray(vector(case, key, 3, where="witness.case"))
            if not np.allclose(given, got, rtol=0, atol=1e-9):
                raise WitnessError(f"witness.case.{key}", f"must be what x decodes to ({got.tolist()})")
        if not bool(in_safe_set(psc, cases.eta0, cases.V0)[0]):
            raise WitnessError("witness.case.eta0", "the initial state must lie in P_a and in R_s")
    return validate


def requirement_claims(scenario_config) -> list[Claim]:
    """One claim ``req.<id>/<scenario name>`` per ``[[requirement]]`` of a loaded scenario file
    (:class:`usv_verify.scenarios.config.ScenarioConfig`); not registered (the caller runs them).

    ``expected`` of the requirement makes the claim gated; without it the claim expects
    ``not-refuted`` (a requirement is stated to hold), ungated.
    """
    sc = scenario_config.scenario
    source, sha = getattr(scenario_config, "source", ""), getattr(scenario_config, "sha256", "")
    out = []
    for req in getattr(scenario_config, "requirements", ()):
        cid = f"req.{req.id}/{sc.name}"

        def check(ctx, _req=req):
            return requirement_verdict(ctx.claim_id, sc, _req, ctx.budget, source=source, sha256=sha)

        stmt = f"{sc.name}, {req.mode} mode: {req.stl}" + (f" ({req.description})" if req.description else "")
        out.append(Claim(
            id=cid, source=f"requirement {req.id!r} of {source or sc.name}", statement=stmt,
            method=Method.SIMULATION, check=check,
            expected=Verdict(req.expected) if req.expected else Verdict.NOT_REFUTED, reading=READINGS,
            gated=req.gated, replay=_replay_for(sc, req), tags=(f"family:req.{req.id}", "group:requirements", "study:requirement", f"set:{sc.name}",
                                                       f"reading:{req.mode}", "cost:heavy"),
            validate=_validator(sc, req), context={"scenario": sc.name, "variant": requirement_variant(sc, req).name},
            witness_shape=WITNESS_SHAPE))
    return out
