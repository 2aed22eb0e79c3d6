"""Theorem 3.1 as claims: forward invariance of P_a under the shared-control switch.

Invariance (Theorem 3.1) is checked per paper set and per reading of the shared law by one campaign
(:mod:`usv_verify.claims.campaign`): the multiscale search of
:mod:`usv_verify.analyses.multiscale` over every time scale of the human (piecewise levers of 3 to
48 segments, one pulse, one step, the closed-loop ``policy`` human), each with the initial state in
R_s, over the scenario's whole horizon (``[simulation] t_final``, shipped or from a file alike):

* ``thm3.invariance/<set>`` -- the consistent reading (envelope restarted at
  handover, ``u_s = k u_h + (1 - k) tau``); gated;
* ``thm3.invariance.global-clock/<set>`` -- the paper-literal envelope clock;
* ``thm3.invariance.printed-eq46/<set>`` -- the printed blending sum;
* ``thm3.invariance.human-only/<set>`` -- the baseline without the autonomy
  (Fig. 3-4's red lines): must come out falsified; gated;
* robustness beyond the paper on P_a1: thruster saturation, a current plus a
  wave-like load, model mismatch, a slower controller.

Every campaign has an exact trajectory budget (``Budget.invariance_trajectories`` for the
consistent reading, a quarter of it for the other readings); after its first counterexample a
quarter of the budget goes on the deepest exit. The evidence reports both (``first``, ``deepest``,
``deepest_margin``), each with its halved-step margin and controller-period ladder
(:mod:`usv_verify.analyses.ladder`). A counterexample is reported ``falsified`` only when it survives
the plant step halved. A closest approach that the inter-step slack ``dt * max|V|`` cannot separate
from zero is ``inconclusive``, never ``not-refuted`` (docs/interpretations.md, I-42).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from usv_verify.analyses.adversaries import family_from_json
from usv_verify.analyses.certify.run import certify_witness
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.plant import CYBERSHIP2_THRUST_LIMITS
from usv_verify.model.shared import BlendLaw
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.sim.simulator import ClockMode, Mode
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .context import as_context
from .campaign import (Campaign, Candidate, LadderMemo, arms_doc, exit_detail, replay_run,
                                  run_campaign, run_robustness, variant_doc)
from .registry import Method, claim, defer
from .runner import jsonable
from .witness import WitnessError, WitnessShape, in_range, require, vector

#: CyberShip II thrust limits, order of magnitude (surge N, sway N, yaw N m); ledger I-31
THRUST_LIMITS = np.array(CYBERSHIP2_THRUST_LIMITS)


WITNESS_SHAPE = WitnessShape.of({"claim_id", "scenario", "variant", "case"},
                                {"seed", "replay", "refine", "search", "certified"})


def scenario_campaign(sc: Scenario, run, variants=None, horizon: float | None = None) -> dict[str, Campaign]:
    """The readings of one scenario, each searched on its own budget over ``horizon`` (s; default the
    scenario's ``t_final``), in the run context ``run`` (a :class:`~usv_verify.claims.context.RunContext`,
    or a budget for a fresh one): memoised there by the scenario's value, the budget and the horizon, so
    the claims of one scenario share it; one scenario's campaigns are kept at a time. Its executor runs
    the searches' independent parts."""
    ctx = as_context(run)
    budget = ctx.budget
    horizon = float(sc.t_final) if horizon is None else float(horizon)
    variants = [v for _, v, *_ in _VARIANTS] if variants is None else variants
    got = ctx.cached("campaigns", (sc, budget, horizon), dict, keep=1)
    for v in variants:
        if v.name not in got:
            n = budget.invariance_trajectories if v.name in FULL_BUDGET else max(16, budget.invariance_trajectories // 4)
            got[v.name] = run_campaign(sc, v, n, budget.seed, horizon, executor=ctx.executor)
    return got


def paper_campaign(scenario_name: str, run) -> dict[str, Campaign]:
    return scenario_campaign(PAPER_SCENARIOS[scenario_name], run)


def _first_doc(camp: Campaign) -> dict | None:
    f = camp.first()
    if f is None:
        return None
    c = f.case
    return {"simulations": f.simulations, "found_by": f.found_by, "margin": c["min_margin"], "t": c["t_min_margin"],
            "status": c["status"], "robustness": f.robustness}


def _search_evidence(sc: Scenario, variant: Variant, camp: Campaign, ladders: LadderMemo) -> dict:
    """``first``, ``deepest`` (with face, halved step and ladder), ``deepest_defined``, ``deepest_margin``,
    the searched horizon and the design's exit rate."""
    deepest = camp.best()
    out = {"horizon": camp.horizon, "first": _first_doc(camp), "deepest": exit_detail(sc, variant, deepest, ladders),
           "design": camp.design()}
    out["deepest_margin"] = out["deepest"]["margin"]
    defined = camp.deepest_defined()
    if defined is not None and defined.case is not deepest.case:
        out["deepest_defined"] = exit_detail(sc, variant, defined, ladders)
    elif defined is not None:
        out["deepest_defined"] = out["deepest"]
    return out


def _distribution(camp: Campaign) -> str:
    d = camp.design()
    return (f"the initial designs of the campaign's search ({d['n']} independent points: {d['distribution']}), "
            f"then CMA-ES on every arm (a bandit by progress, coarse-to-fine lifting) and local descent, which "
            f"are not independent draws")


def _deepest_text(ev: dict) -> str:
    d = ev["deepest"]
    lad = d["period_ladder"]["finding"]
    if d["loop_broke"]:
        what = f"the closed loop breaks ({d['status']}) at t = {d['t']:.4g} s"
    else:
        what = f"leaves P_a by {-d['margin'] * 1e3:.3g} mm at t = {d['t']:.4g} s on {d['face']['constraint']}"
    extra = ""
    dd = ev.get("deepest_defined")
    if d["loop_broke"] and dd is not None:
        extra = (f"; deepest exit with the loop defined {-dd['margin'] * 1e3:.3g} mm at t = {dd['t']:.4g} s "
                 f"(period ladder: {dd['period_ladder']['finding']})")
    return f"deepest: {what} (period ladder: {lad}){extra}"


def invariance_verdict(claim_id: str, sc: Scenario, variant: Variant, budget, campaign: Campaign | None = None
                       ) -> CheckResult:
    """Search (or take ``campaign``), confirm the decisive run with the plant step halved (controller
    period kept), ladder the counterexamples, report the first and the deepest, and refuse to call a
    closest approach within the inter-step slack "not refuted"."""
    camp = (run_campaign(sc, variant, budget.invariance_trajectories, budget.seed, float(sc.t_final))
            if campaign is None else campaign)
    best = camp.best()
    rob, case, found_by = best.robustness, best.case, best.found_by
    coarse = replay_run(sc, variant, case)
    if abs(run_robustness(coarse) - rob) > 1e-9 * max(1.0, abs(rob)):
        return CheckResult(claim_id=claim_id, verdict=Verdict.ERROR, evidence={"search": camp.to_json()},
                           summary=f"the decisive case does not replay: robustness {rob:.6g} in the search, "
                                   f"{run_robustness(coarse):.6g} on replay")
    fine = replay_run(sc, variant, case, refine=2)
    fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    fine_refuted = fine_margin < 0 or fine_status != "ok"
    slack = variant.dt * float(coarse.summary.max_speed[0])
    ladders = LadderMemo(sc, variant)
    evidence = {
        "n_trajectories": camp.n_trajectories, "budget": camp.budget, "n_simulations": camp.n_trajectories,
        "scenario": sc.name, "variant": variant_doc(variant), "families": arms_doc(camp.horizon),
        "search": camp.to_json(), "found_by": found_by, "smallest_margin": float(coarse.summary.min_margin[0]),
        "robustness": rob, "halved_step_margin": fine_margin, "halved_step_status": fine_status,
        "inter_step_slack": slack, "first_violation_at": camp.simulations_to_first,
        "seconds": round(camp.seconds, 2),
        "trajectories_per_second": round(camp.n_trajectories / camp.seconds, 1) if camp.seconds > 0 else None,
        **_search_evidence(sc, variant, camp, ladders)}
    witness = {"claim_id": claim_id, "scenario": sc.name, "variant": variant_doc(variant), "case": jsonable(case),
               "seed": budget.seed, "search": {"found_by": found_by, "simulations_to_first": camp.simulations_to_first,
                                               "n_trajectories": camp.n_trajectories},
               "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"}
    where = sc.polytope.name or sc.name
    searched = f"{camp.n_trajectories} adversarial trajectories of {camp.horizon:g} s"
    if camp.violated or fine_refuted:
        return _falsified(claim_id, sc, variant, camp, best, fine, evidence, witness, where, budget, ladders)
    if rob <= slack:
        note = ""
        if budget.certifies(variant.name):
            cert = certified(sc, variant, witness)
            evidence["certified_closest"] = cert
            note = (f"; the closest run itself is certified {cert['status']} over continuous time (margin in "
                    f"[{cert['min_margin_lower'] * 1e3:.4g}, {cert['min_margin_upper'] * 1e3:.4g}] mm, validated "
                    f"numerics), the other trajectories are resolved only to their sampled margins")
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=evidence,
            summary=(f"{where}, {variant.name}: no exit in {searched}, but the closest approach {rob * 1e3:.3g} mm "
                     f"is within the inter-step slack {slack * 1e3:.3g} mm (dt x max speed): a continuous-time exit "
                     f"between plant steps cannot be excluded{note}"))
    evidence.update(n_cases=camp.n_design if camp.n_design else 1, distribution=_distribution(camp))
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=evidence,
        summary=(f"{where}, {variant.name}: no exit in {searched} (closest by {found_by}); smallest margin "
                 f"{rob * 1e3:.3g} mm > inter-step slack {slack * 1e3:.3g} mm (halved step {fine_margin * 1e3:.3g} mm)"))


def certified(sc: Scenario, variant: Variant, witness: dict) -> dict:
    """The witness's trajectory under validated numerics (:func:`usv_verify.analyses.certify.run.certify_witness`)
    up to the first control sample where its exit is proved (the claim's question; the rest of the run
    would only deepen the margin), as JSON without its width trace."""
    res = certify_witness(witness, scenario=variant.scenario(sc), until_exit=True).to_json()
    return {k: v for k, v in res.items() if k not in ("width_trace", "width_at_handovers")}


#: runs laddered per verdict: the deepest, the first counterexample, the deepest with the loop defined,
#: then the deepest of each other arm, up to this many in all (each ladder is 17 trajectories' worth)
LADDERED = 10


def _to_ladder(camp: Campaign, best: Candidate) -> list[Candidate]:
    """The deepest run's rivals for the decision: the first counterexample, the deepest exit with the loop
    defined, then the other counterexamples by depth (one per arm), :data:`LADDERED` in all."""
    out, arms = [], set()
    for cand in [camp.first(), camp.deepest_defined(), *camp.counterexamples()]:
        arm = cand.found_by.split(" (")[0] if cand is not None else None
        if cand is None or cand.robustness >= 0 or cand.case is best.case or any(c.case is cand.case for c in out):
            continue
        if len(out) >= 2 and arm in arms:
            continue
        out.append(cand)
        arms.add(arm)
        if len(out) >= LADDERED - 1:
            break
    return out


def _decisive(sc, variant, camp: Campaign, best: Candidate, fine, memo: LadderMemo):
    """Ladder the deepest run and its rivals (:func:`_to_ladder`); the deepest decides unless its exit
    vanishes down the ladder while a rival's persists (and survives the halved step): then that one (a
    finding about the design)."""
    ladder = memo(best)
    ladders = [{"found_by": best.found_by, "robustness": best.robustness, "simulations": best.simulations,
                **ladder.to_json()}]
    chosen = best
    for cand in _to_ladder(camp, best):
        lad = memo(cand)
        ladders.append({"found_by": cand.found_by, "robustness": cand.robustness, "simulations": cand.simulations,
                        **lad.to_json()})
        if ladder.finding != "persists" and lad.finding == "persists":
            fine_k = replay_run(sc, variant, cand.case, refine=2)
            if float(fine_k.summary.min_margin[0]) < 0 or fine_k.status[0].value != "ok":
                chosen, ladder, fine = cand, lad, fine_k
    return chosen, ladder, ladders, fine


def _falsified(claim_id, sc, variant, camp, best: Candidate, fine, evidence, witness, where, budget,
               memo: LadderMemo) -> CheckResult:
    fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    case = best.case
    if camp.violated and fine_margin >= 0 and fine_status == "ok":
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=evidence,
            summary=(f"{where}, {variant.name}: a violation at dt = {variant.dt:g} s (margin "
                     f"{case['min_margin']:.3g}) vanishes with the step halved (margin {fine_margin:.3g}): "
                     f"an integration artefact?"))
    chosen, ladder, ladders, fine = _decisive(sc, variant, camp, best, fine, memo)
    if chosen is not best:
        case = chosen.case
        witness = {**witness, "case": jsonable(case), "search": {**witness["search"], "found_by": chosen.found_by}}
        fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    evidence.update(period_ladder=ladder.to_json(), counterexample_ladders=ladders, found_by=chosen.found_by)
    if not camp.violated:
        witness = {**witness, "refine": 2}
        why = f"the closest run leaves P_a when the plant step is halved (margin {fine_margin:.3g}, {fine_status})"
    elif case["status"] != "ok":
        why = case["message"]
    else:
        why = f"leaves P_a by {-case['min_margin'] * 1e3:.3g} mm at t = {case['t_min_margin']:.4g} s"
    cert_note, strength = "", Strength.SAMPLED
    if budget.certifies(variant.name):
        cert = certified(sc, variant, witness)
        evidence["certified"] = cert
        exit_proved = bool(cert["certified"]) and cert["status"] in ("exit certified", "barrier")
        witness = {**witness, "certified": exit_proved}
        strength = Strength.RIGOROUS if exit_proved else Strength.SAMPLED
        cert_note = (f"; certified by validated numerics: {cert['status']} by t = {cert['t_reached']:.4g} s, "
                     f"smallest margin up to then in [{cert['min_margin_lower'] * 1e3:.4g}, "
                     f"{cert['min_margin_upper'] * 1e3:.4g}] mm"
                     if exit_proved else f"; validated numerics could not certify it ({cert['status']})")
    first = evidence["first"]
    first_text = (f"first counterexample after {first['simulations']} trajectories ({first['found_by']})"
                  if first is not None else "found only with the step halved")
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=strength, evidence=evidence, witness=witness,
        summary=(f"{where}, {variant.name}: {why}; {cert_note.removeprefix('; ') + '; ' if cert_note else ''}"
                 f"{first_text}, {camp.horizon:g} s horizon; decisive run by {chosen.found_by}: halved step margin "
                 f"{fine_margin:.3g}, {fine_status}, period ladder {ladder.finding}; {_deepest_text(evidence)}"))


# -- replay, certification and witness validation ------------------------------------------------------
def certify_for(variant: Variant, scenario: Scenario | None = None):
    """``Claim.certify`` of an invariance claim on ``variant`` (``scenario``: a file's; None: the witness's
    shipped scenario): ``usv-verify certify`` re-runs the witness under validated numerics (JSON)."""
    def certify(witness: dict) -> dict:
        sc = scenario if scenario is not None else PAPER_SCENARIOS[witness["scenario"]]
        return certified(sc, _witness_variant(variant, witness), witness)
    return certify


def _replay_for(variant: Variant, scenario: Scenario | None = None, levels: dict | None = None):
    """``replay`` of an invariance claim; ``levels`` (name -> Variant) the readings of a robustness ladder
    on a scenario file (default: the paper ladders' levels, :func:`_witness_variant`)."""
    def replay(witness: dict) -> CheckResult:
        sc = scenario if scenario is not None else PAPER_SCENARIOS[witness["scenario"]]
        name = witness["variant"]["name"]
        var = levels[name] if levels is not None and name in levels else _witness_variant(variant, witness)
        res = replay_run(sc, var, witness["case"], refine=int(witness.get("refine", 1)))
        cid = witness["claim_id"]
        m, status = float(res.summary.min_margin[0]), res.status[0]
        if m < 0 or status.value != "ok":
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED,
                               summary=f"replayed: min margin {m:.4g}, status {status.value}: {res.messages[0]}",
                               witness=witness)
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                           evidence={"n_cases": 1, "distribution": "the one witness case"},
                           summary=f"replayed: no violation (min margin {m:.4g})")
    return replay


def _witness_variant(variant: Variant, witness: dict) -> Variant:
    """The claim's variant, or for a robustness ladder the level the witness names."""
    name = witness["variant"]["name"]
    if name == variant.name:
        return variant
    for _desc, levels, _unit, make in ROBUSTNESS.values():
        for lvl in levels:
            v = make(lvl)
            if v.name == name:
                return v
    raise WitnessError("witness.variant.name", f"must be the claim's reading {variant.name!r}, got {name!r}")


def _validator(variant: Variant, scenario: Scenario | None = None, robustness: str | None = None,
               horizon: float | None = None, levels: dict | None = None):
    """The premise and domain of an invariance witness: the reading's settings, a family the claims
    search (over ``horizon``, default the scenario's ``t_final``), a unit point in its box that decodes
    to the witness's initial state, in P_a and R_s. ``levels`` (name -> Variant) replaces the paper
    ladder's levels of ``robustness``."""
    allowed = levels
    if robustness and allowed is None:
        _desc, lvls, _unit, make_level = ROBUSTNESS[robustness]
        allowed = {make_level(lvl).name: make_level(lvl) for lvl in lvls}
    def validate(w: dict) -> None:
        doc = require(w, "variant", dict)
        name = require(doc, "name", str, where="witness.variant")
        var = variant
        if allowed is not None:
            if name not in allowed:
                raise WitnessError("witness.variant.name", f"must be one of the ladder's levels {sorted(allowed)}")
            var = allowed[name]
        for key, want in variant_doc(var).items():
            if doc.get(key) != want:
                raise WitnessError(f"witness.variant.{key}", f"must be {want!r} for the reading {var.name!r}, "
                                                             f"got {doc.get(key)!r}")
        sc = scenario if scenario is not None else PAPER_SCENARIOS[require(w, "scenario", str)]
        fam_docs = arms_doc(float(sc.t_final) if horizon is None else horizon)
        _validate_case(require(w, "case", dict), var.scenario(sc), fam_docs)
        if "refine" in w and w["refine"] not in (1, 2):
            raise WitnessError("witness.refine", f"must be 1 or 2 (the halved-step confirmation), got {w['refine']!r}")
    return validate


def _validate_case(case: dict, sc: Scenario, families_doc: list) -> None:
    fam_doc = require(case, "family", dict, where="witness.case")
    if fam_doc not in families_doc:
        raise WitnessError("witness.case.family", f"must be one of the claims' adversaries {families_doc}, "
                                                  f"got {fam_doc}")
    family = family_from_json(fam_doc)
    x = vector(case, "x", family.dimension, where="witness.case")
    for i, u in enumerate(x):
        in_range(u, -1.0, 1.0, f"witness.case.x[{i}]")
    cases = family.decode(sc, np.asarray(x)[None])
    for key, got in (("eta0", cases.eta0[0]), ("V0", cases.V0[0])):
        given = np.asarray(vector(case, key, 3, where="witness.case"))
        if not np.allclose(given, got, rtol=0, atol=1e-9):
            raise WitnessError(f"witness.case.{key}", f"must be what the unit point x decodes to ({got.tolist()}), "
                                                      f"got {given.tolist()}")
    if not bool(in_safe_set(sc, cases.eta0, cases.V0)[0]):
        raise WitnessError("witness.case.eta0", "the initial state must lie in P_a and in R_s (Theorem 3's premise)")


CONSISTENT = Variant(name="consistent")
GLOBAL_CLOCK = Variant(name="global-clock", clock=ClockMode.GLOBAL)
PRINTED_EQ46 = Variant(name="printed-eq46", blend=BlendLaw.PRINTED_EQ46)
HUMAN_ONLY = Variant(name="human-only", mode=Mode.HUMAN)
#: the readings searched on the whole budget (the others, expected to fail or not gated, on a quarter;
#: every search stops at its first counterexample)
FULL_BUDGET = ("consistent",)

#: the verdicts expected of the shipped readings, measured with the standard profile over each scenario's
#: 30 s horizon (docs/interpretations.md I-44). The table holds only departures from FALSIFIED: the
#: printed eq. 46 on P_a1 (not gated), where 2,500 trajectories come within 0.09 mm of the face, inside the
#: inter-step slack, without an exit
_EXPECTED: dict[tuple[str, str], Verdict] = {("printed-eq46", "P_a1"): Verdict.INCONCLUSIVE}

_VARIANTS = [
    ("thm3.invariance", CONSISTENT, True, "Theorem 3.1 (consistent reading)", ("I-21", "I-26", "I-28")),
    ("thm3.invariance.global-clock", GLOBAL_CLOCK, True, "Theorem 3.1 with the paper-literal envelope clock",
     ("I-21",)),
    ("thm3.invariance.printed-eq46", PRINTED_EQ46, False, "Theorem 3.1 with the printed eq. 46", ("I-28",)),
    ("thm3.invariance.human-only", HUMAN_ONLY, True, "Fig. 3-4 red line (human only)", ("I-30",)),
]


def _make_inv(scenario_name: str, variant: Variant):
    def check(ctx):
        camp = paper_campaign(scenario_name, ctx)[variant.name]
        return invariance_verdict(ctx.claim_id, PAPER_SCENARIOS[scenario_name], variant, ctx.budget, campaign=camp)
    return check


FAMILIES = {base: (var, gated, src, rd) for base, var, gated, src, rd in _VARIANTS}


def scenario_variant(variant: Variant, sc: Scenario) -> Variant:
    """``variant`` at a scenario file's own plant step and controller period (``[simulation]``)."""
    return replace(variant, dt=sc.dt, control_every=sc.control_every)


def robustness_levels(key: str, sc: Scenario | None = None) -> dict[str, tuple[float, Variant]]:
    """The levels of the robustness ladder ``key``: name -> (level, reading); on a scenario file
    (``sc``) at its step and controller period (the period ladder: periods as multiples of its step)."""
    _desc, levels, _unit, make = ROBUSTNESS[key]
    out = {}
    for lvl in levels:
        var = make(lvl)
        if sc is not None:
            every = max(1, int(round(lvl / sc.dt))) if key == "period" else sc.control_every
            var = replace(var, dt=sc.dt, control_every=every)
        out[var.name] = (lvl, var)
    return out


def scenario_claims(sc: Scenario, families: list[str], expected: dict[str, Verdict] | None = None, *,
                    horizon: float | None = None, own_sim: bool = False) -> list:
    """Invariance claims of ``families`` (e.g. ``"thm3.invariance"``) for a user scenario.

    They are not registered (ids ``<family>/<scenario name>``); ``expected``
    maps a family to the verdict the user expects (the gate compares them).
    ``horizon`` is every trajectory's length; with ``own_sim`` every reading runs at the scenario's
    plant step and controller period (:func:`scenario_variant`; a file's ``[simulation]``).
    """
    from .registry import Claim

    out = []
    readings = [scenario_variant(v, sc) if own_sim else v for _, v, *_ in _VARIANTS]
    for fam in families:
        if fam not in FAMILIES:
            raise KeyError(fam)
        var, gated, src, rd = FAMILIES[fam]
        if own_sim:
            var = scenario_variant(var, sc)
        cid = f"{fam}/{sc.name}"

        def check(ctx, _var=var):
            camp = scenario_campaign(sc, ctx, readings, horizon)[_var.name]
            return invariance_verdict(ctx.claim_id, sc, _var, ctx.budget, campaign=camp)

        stmt = (f"{sc.name}: the human alone drives the vessel out of P_a" if var is HUMAN_ONLY else
                f"{sc.name}: eta(t) stays in {sc.polytope.name or 'P_a'} for all t under the shared switch "
                f"({var.name}), for every joystick sequence and initial state in R_s")
        exp = (expected or {}).get(fam, Verdict.FALSIFIED if var is HUMAN_ONLY else Verdict.NOT_REFUTED)
        out.append(Claim(id=cid, source=src, statement=stmt, method=Method.SIMULATION, check=check,
                         expected=Verdict(exp), reading=rd, gated=True, replay=_replay_for(var, sc),
                         certify=certify_for(var, sc),
                         tags=_inv_tags(fam, sc.name, var.name, share=True),
                         validate=_validator(var, sc, horizon=horizon),
                         context={"variant": var.name}, witness_shape=WITNESS_SHAPE))
    return out


def scenario_robustness_claim(sc: Scenario, key: str, expected: Verdict = Verdict.NOT_REFUTED, *,
                              horizon: float | None = None):
    """The robustness ladder ``key`` (saturation, disturbance, mismatch, period) on a scenario file, at
    its step and controller period (:func:`robustness_levels`), id ``thm3.invariance.<key>/<name>``."""
    from .registry import Claim

    cid = f"thm3.invariance.{key}/{sc.name}"
    desc, lvls, unit, _make = ROBUSTNESS[key]
    levels = robustness_levels(key, sc)
    base = scenario_variant(CONSISTENT, sc)
    return Claim(id=cid, source="Theorem 3.1, beyond the paper", certify=certify_for(base, sc),
                 statement=f"{sc.name}: invariance holds under {desc}, for {unit} in {lvls}",
                 method=Method.SIMULATION, check=_make_robust(cid, key, scenario=sc, levels=levels, horizon=horizon),
                 expected=expected, reading=("I-31", "I-34"),
                 tags=_inv_tags(f"thm3.invariance.{key}", sc.name, None, share=False),
                 replay=_replay_for(base, sc, {n: v for n, (_, v) in levels.items()}),
                 validate=_validator(base, sc, robustness=key, horizon=horizon,
                                     levels={n: v for n, (_, v) in levels.items()}),
                 context={}, witness_shape=WITNESS_SHAPE)


def _inv_tags(family: str, where: str, reading: str | None, *, share: bool) -> tuple[str, ...]:
    """An invariance claim's tags: the readings of one set share its campaign (``share:campaign/<set>``);
    a robustness ladder runs its own (``study:robustness``)."""
    tags = [f"family:{family}", "group:theorem3", "study:invariance", f"set:{where}", "cost:heavy"]
    tags += [f"reading:{reading}", f"share:campaign/{where}"] if share else ["study:robustness"]
    return tuple(tags)


def _shipped_claims() -> list:
    """The invariance readings of every shipped set, built from the scenario files when the registry is
    first read (not at import)."""
    from .registry import Claim

    out = []
    for scn, sc in PAPER_SCENARIOS.items():
        set_ = sc.polytope.name
        for base, var, gated, src, rd in _VARIANTS:
            cid = f"{base}/{set_}"
            if var is HUMAN_ONLY:
                stmt = f"{set_}: the human alone drives the vessel out of P_a (so the switch is needed)"
                exp = Verdict.FALSIFIED
            else:
                stmt = (f"{set_}: eta(t) stays in P_a for all t under the shared switch ({var.name}), for every "
                        f"joystick sequence and initial state in R_s")
                exp = _EXPECTED.get((var.name, set_), Verdict.FALSIFIED)
            out.append(Claim(id=cid, source=src, statement=stmt, method=Method.SIMULATION, check=_make_inv(scn, var),
                             certify=certify_for(var),
                             expected=exp, reading=rd, gated=gated, replay=_replay_for(var),
                             tags=_inv_tags(base, set_, var.name, share=True), validate=_validator(var),
                             context={"scenario": scn, "variant": var.name}, witness_shape=WITNESS_SHAPE))
    return out


defer(_shipped_claims)


# -- robustness beyond the paper (on P_a1) ---------------------------------------------------

def _saturated(scale: float):
    return lambda sc: replace(sc, actuator_limits=THRUST_LIMITS * scale)


def _disturbed(force: float):
    d = Disturbance(constant=np.array([force, force, 0.1 * force]), amplitude=np.array([0.5, 0.5, 0.1]) * force,
                    omega=0.8)
    return lambda sc: replace(sc, disturbance=d)


def _mismatched(frac: float):
    return lambda sc: replace(sc, plant=sc.plant.scaled(mass=1.0 + frac, damping=1.0 - frac))


ROBUSTNESS = {
    "saturation": ("thruster saturation at (2 N, 1.5 N, 1.5 N m) x scale", [10.0, 3.0, 1.0], "scale",
                   lambda lvl: Variant(name=f"saturation x{lvl:g}", patch=_saturated(lvl))),
    "disturbance": ("constant current load F (N) in surge and sway plus a wave load 0.5 F sin(0.8 t)",
                    [0.05, 0.2, 0.5], "F",
                    lambda lvl: Variant(name=f"disturbance {lvl:g} N", patch=_disturbed(lvl))),
    "mismatch": ("plant M x (1 + f), D x (1 - f) against the nominal controller model", [0.1, 0.2, 0.4], "f",
                 lambda lvl: Variant(name=f"mismatch {lvl:.0%}", patch=_mismatched(lvl))),
    "period": ("controller sample period (s)", [0.005, 0.0075, 0.01], "period",
               lambda lvl: Variant(name=f"period {lvl * 1e3:g} ms", control_every=int(round(lvl / 0.0025)))),
}


#: trajectories per level of a robustness ladder (each level stops at its first counterexample)
ROBUST_LEVEL_SHARE = 8


def _make_robust(claim_id: str, key: str, *, scenario: Scenario | None = None, levels: dict | None = None,
                 horizon: float | None = None):
    desc, _lvls, unit, make = ROBUSTNESS[key]
    steps = list(levels.values()) if levels is not None else [(lvl, make(lvl)) for lvl in _lvls]

    def check(ctx):
        budget = ctx.budget
        sc = PAPER_SCENARIOS["paper-fig3-pa1"] if scenario is None else scenario
        where = sc.polytope.name or sc.name
        n = max(16, budget.invariance_trajectories // ROBUST_LEVEL_SHARE)
        span = float(sc.t_final) if horizon is None else float(horizon)
        ladder, first_fail, decisive, res = [], None, None, None
        for lvl, var in steps:
            res = invariance_verdict(claim_id, sc, var, budget,
                                     campaign=run_campaign(sc, var, n, budget.seed, span, executor=ctx.executor))
            ladder.append({unit: lvl, "verdict": res.verdict.value, "smallest_margin": res.evidence["smallest_margin"],
                           "n_trajectories": res.evidence["n_trajectories"], "first": res.evidence.get("first"),
                           "deepest_margin": res.evidence.get("deepest_margin"), "summary": res.summary})
            if res.verdict in (Verdict.FALSIFIED, Verdict.ERROR):  # an inconclusive level goes on to the next
                first_fail, decisive = lvl, res
                break
            if res.verdict is Verdict.INCONCLUSIVE and decisive is None:
                decisive = res
        total = sum(r["n_trajectories"] for r in ladder)
        top = (decisive or res).evidence  # the deciding level's search (the last level's when none decided)
        evidence = {"n_trajectories": total, "families": arms_doc(span), "horizon": span, "ladder": ladder,
                    "stops_holding_at": first_fail, "parameter": desc,
                    **{k: top.get(k) for k in ("first", "deepest", "deepest_margin", "deepest_defined", "design")}}
        if decisive is not None and decisive.verdict is Verdict.FALSIFIED:
            return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=decisive.strength,
                               summary=f"invariance on {where} stops holding at {unit} = {first_fail:g}: {decisive.summary}",
                               evidence={**evidence, "period_ladder": decisive.evidence.get("period_ladder")},
                               witness=decisive.witness)
        if decisive is not None:
            what = f"at {unit} = {first_fail:g}" if first_fail is not None else "no level refuted it; first undecided"
            return CheckResult(claim_id=claim_id, verdict=decisive.verdict, strength=Strength.SAMPLED,
                               evidence=evidence, summary=f"{what}: {decisive.summary}")
        return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                           evidence={**evidence, "n_cases": total,
                                     "distribution": "the falsifier's campaigns at every level (see ladder)"},
                           summary=f"invariance on {where} not refuted up to {unit} = {steps[-1][0]:g} "
                                   f"({total} trajectories)")
    return check


#: measured with the standard profile (30 s horizon): the consistent reading already fails at every first level
_ROBUST_EXPECTED = {"saturation": Verdict.FALSIFIED, "disturbance": Verdict.FALSIFIED,
                    "mismatch": Verdict.FALSIFIED, "period": Verdict.FALSIFIED}

for _key, (_desc, _levels, _unit, _mk) in ROBUSTNESS.items():
    _id = f"thm3.invariance.{_key}/P_a1"
    claim(id=_id, source="Theorem 3.1, beyond the paper", group="theorem3", cost="heavy",
          certify=certify_for(CONSISTENT),
          family=f"thm3.invariance.{_key}", tags=("study:invariance", "study:robustness", "set:P_a1"),
          statement=f"P_a1: invariance holds under {_desc}, for {_unit} in {_levels}",
          method=Method.SIMULATION, expected=_ROBUST_EXPECTED[_key], reading=("I-31", "I-34"),
          replay=_replay_for(CONSISTENT),
          validate=_validator(CONSISTENT, robustness=_key), context={"scenario": "paper-fig3-pa1"},
          witness_shape=WITNESS_SHAPE)(_make_robust(_id, _key))
