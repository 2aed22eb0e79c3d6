"""Theorem 3 and eq. 46-48 as claims: invariance of P_a, transparency, the latch, switching.

Invariance (Theorem 3.1) is checked per paper set and per reading of the shared law, by the
falsifier of :mod:`usv_verify.analyses.falsify` over two adversaries
(:mod:`usv_verify.analyses.adversaries`): the closed-loop ``policy`` human, who reacts to the
state and to the switch, and open-loop piecewise-constant lever sequences (40 segments), each with
the initial state in R_s:

* ``thm3.invariance/<set>`` -- the consistent reading (envelope restarted at
  handover, ``u_s = k u_h + (1 - k) tau``); gated;
* ``thm3.invariance.global-clock/<set>`` -- the paper-literal envelope clock;
* ``thm3.invariance.printed-eq46/<set>`` -- the printed blending sum;
* ``thm3.invariance.human-only/<set>`` -- the baseline without the autonomy
  (Fig. 3-4's red lines): must come out falsified; gated;
* robustness beyond the paper on P_a1: thruster saturation, a current plus a
  wave-like load, model mismatch, a slower controller.

Every campaign has an exact trajectory budget (``Budget.invariance_trajectories`` for the
consistent reading, a quarter of it for the other readings; every family's search stops at its
first counterexample). A counterexample is reported ``falsified`` only when it survives the plant step
halved, and its controller-period ladder (:mod:`usv_verify.analyses.ladder`) says whether it is a
sampling effect. A closest approach that the inter-step slack ``dt * max|V|`` cannot separate from
zero is ``inconclusive``, never ``not-refuted`` (docs/interpretations.md, I-42).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from hypothesis import strategies as st
from threadpoolctl import threadpool_limits

from usv_verify.analyses.adversaries import PiecewiseFamily, PolicyFamily, family_from_json
from usv_verify.analyses.certify import certify_witness
from usv_verify.analyses.falsify import EXTREMAL_P, FalsificationReport
from usv_verify.analyses.falsify import falsify as falsify_search
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.safe_set import in_safe_set
from usv_verify.analyses.ladder import PeriodLadder, period_ladder
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.plant import CYBERSHIP2_THRUST_LIMITS
from usv_verify.model.shared import BlendLaw, blend, classify, update_switch
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.sim.compiled import current_preference, preferred_engine
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions, SimResult, simulate
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .context import as_context
from .registry import Method, claim, defer
from .runner import PropertyFailed, jsonable, predicate_replay, property_check
from .witness import WitnessError, WitnessShape, in_range, require, vector

#: horizon of every adversarial trajectory (s)
HORIZON = 15.0

#: CyberShip II thrust limits, order of magnitude (surge N, sway N, yaw N m); ledger I-31
THRUST_LIMITS = np.array(CYBERSHIP2_THRUST_LIMITS)


def search_families(horizon: float = HORIZON) -> tuple:
    """The adversaries of the invariance claims, searched in this order on equal shares of the budget."""
    return (PolicyFamily(horizon=horizon), PiecewiseFamily(horizon=horizon))


FAMILIES_DOC = [f.to_json() for f in search_families()]
WITNESS_SHAPE = WitnessShape.of({"claim_id", "scenario", "variant", "case"},
                                {"seed", "replay", "refine", "search", "certified"})


# -- the campaign -----------------------------------------------------------------------------------
@dataclass
class Campaign:
    """What the falsifier saw for one reading of one scenario (the claim turns it into a verdict).

    ``paper`` is the scenario's own case (its joystick on the piecewise grid, its initial state),
    simulated first; ``reports`` one :class:`FalsificationReport` per adversary family searched.
    """

    variant: Variant
    budget: int
    paper_case: dict
    paper_robustness: float
    reports: list[FalsificationReport] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def n_trajectories(self) -> int:
        return 1 + sum(r.n_simulations for r in self.reports)

    @property
    def n_design(self) -> int:
        """Trajectories of the families' initial designs (independent draws: the falsifier labels them
        ``initial-design``, or ``uniform`` when its uniform method runs without the extremal half)."""
        return sum(r.phase_simulations.get("initial-design", 0) + r.phase_simulations.get("uniform", 0)
                   for r in self.reports)

    def candidates(self) -> list[tuple[float, dict, str]]:
        """``(robustness, case, found_by)`` of the paper's case and each family's best, smallest first."""
        out = [(self.paper_robustness, self.paper_case, "paper-grid")]
        out += [(r.best_robustness, r.best_case, f"{r.family}/{r.found_by}") for r in self.reports
                if r.best_case is not None]
        return sorted(out, key=lambda c: c[0])

    def best(self) -> tuple[float, dict, str]:
        """``(robustness, case, found_by)`` of the decisive run (the paper's case first on ties)."""
        return self.candidates()[0]

    def counterexamples(self) -> list[tuple[float, dict, str]]:
        return [c for c in self.candidates() if c[0] < 0]

    def _firsts(self) -> list[tuple[str, int]]:
        """``(label, trajectories up to and including it)`` of every search that found a
        counterexample, in search order (the paper's case is the first trajectory)."""
        out = [("paper-grid", 1)] if self.paper_robustness < 0 else []
        used = 1
        for r in self.reports:
            if r.simulations_to_first is not None:
                out.append((r.family, used + r.simulations_to_first))
            used += r.n_simulations
        return out

    def simulations_to(self, found_by: str) -> int | None:
        """Trajectories simulated up to and including the first counterexample of the search that
        ``found_by`` names (``paper-grid`` or ``<family>/<method>``)."""
        label = found_by.split("/", 1)[0]
        return next((n for lab, n in self._firsts() if lab == label), None)

    @property
    def violated(self) -> bool:
        return self.best()[0] < 0

    @property
    def simulations_to_first(self) -> int | None:
        """Trajectories simulated up to and including the first counterexample of the campaign."""
        firsts = self._firsts()
        return firsts[0][1] if firsts else None

    def to_json(self) -> dict:
        return {"budget": self.budget, "n_trajectories": self.n_trajectories, "n_design": self.n_design,
                "paper_robustness": self.paper_robustness,
                "families": [{k: v for k, v in r.to_json().items() if k != "best_case"} for r in self.reports],
                "simulations_to_first": self.simulations_to_first, "seconds": round(self.seconds, 2)}


def paper_point(sc: Scenario, family: PiecewiseFamily) -> np.ndarray:
    """The scenario's own case as a point of ``family``'s box ("paper-grid"): its joystick sampled on
    the segment grid, its initial state as offsets from ``eta_d(0)`` clipped to the box (so it is the
    paper's case only where the box contains it; the witness says what was run)."""
    levers = np.stack([sc.joystick.evaluate(float(t))[0] for t in family.times])
    eta_d0, _ = sc.reference.evaluate(0.0)
    off = np.asarray(family.init.init_offset)
    spd = np.asarray(family.init.init_speed)
    with np.errstate(divide="ignore", invalid="ignore"):
        u_eta = np.where(off > 0, (sc.eta0 - eta_d0[0]) / off, 0.0)
        u_V = np.where(spd > 0, sc.V0 / spd, 0.0)
    return np.clip(np.concatenate([levers.reshape(-1), u_eta, u_V]), -1.0, 1.0)


def run_campaign(sc: Scenario, variant: Variant, n_trajectories: int, seed: int,
                 horizon: float = HORIZON, executor=None) -> Campaign:
    """The paper's case, then each family of :func:`search_families` on an equal share of the
    remaining exact budget, each stopping at its own first counterexample (so that a violated
    reading has up to one counterexample per family to ladder, not only the first found).
    ``horizon`` (s): every trajectory's (a scenario file's ``[simulation] t_final``); ``executor``
    (:mod:`usv_verify.sim.executor`, None: this process) runs a family's independent parts."""
    t0 = time.perf_counter()
    fams = search_families(horizon)
    grid = next(f for f in fams if isinstance(f, PiecewiseFamily))
    x0 = paper_point(variant.scenario(sc), grid)
    row0 = grid.decode(variant.scenario(sc), x0[None]).row(0)
    own = replay_run(sc, variant, row0)
    rob0 = _robustness(own)
    paper = {**row0, "robustness": rob0,
             "min_margin": float(own.summary.min_margin[0]), "t_min_margin": float(own.summary.t_min_margin[0]),
             "status": own.status[0].value, "message": own.messages[0], "found_by": "paper-grid"}
    camp = Campaign(variant=variant, budget=int(n_trajectories), paper_case=paper, paper_robustness=rob0)
    left = int(n_trajectories) - 1
    for k, fam in enumerate(fams):
        if left <= 0:
            break
        share = left // (len(fams) - k)
        for rep in _family_search(sc, fam, variant, max(1, share), seed + 7919 * k, executor):
            camp.reports.append(rep)
            left -= rep.n_simulations
    camp.seconds = time.perf_counter() - t0
    return camp


#: trajectories per independent search of one family: a larger share is cut into parts with their own
#: seeds (a fixed function of the budget, so the result does not depend on where the parts run)
PART_TRAJECTORIES = 50_000


def _family_search(sc: Scenario, family, variant: Variant, budget: int, seed: int,
                   executor=None) -> list[FalsificationReport]:
    """``budget`` trajectories of ``family``: one search, or several independent ones (parts) run on
    ``executor`` when there is one (each part in the engine preferred here: a worker does not inherit it)."""
    n_parts = max(1, math.ceil(budget / PART_TRAJECTORIES))
    sizes = [budget // n_parts + (1 if i < budget % n_parts else 0) for i in range(n_parts)]
    seeds = [seed + 104_729 * i for i in range(n_parts)]
    if n_parts > 1 and executor is not None and executor.workers > 1 and variant.patch is None:
        engines = [current_preference()] * n_parts
        return list(executor.map(_search_part, [sc] * n_parts, [family] * n_parts, [variant] * n_parts, sizes, seeds,
                           engines))
    return [_search_part(sc, family, variant, n, s) for n, s in zip(sizes, seeds)]


def _search_part(sc: Scenario, family, variant: Variant, budget: int, seed: int,
                 engine: str | None = None) -> FalsificationReport:
    # CMA-ES decomposes a D x D covariance every few generations; a multi-threaded BLAS on this size
    # only contends with the simulations (measured: eigh of 126 x 126 took 352 ms on 2 threads under
    # load, 2.3 ms on one)
    with threadpool_limits(limits=1, user_api="blas"), preferred_engine(engine):
        return falsify_search(sc, family, variant, budget=budget, seed=seed, stop_at_first=True)


def _robustness(res: SimResult) -> float:
    m = float(res.summary.min_margin[0])
    return m if res.status[0].value == "ok" else min(m, -1.0)


def replay_run(sc: Scenario, variant: Variant, case: dict, refine: int = 1) -> SimResult:
    """Simulate one witness case (its family and unit point) under ``variant``, plant step / refine."""
    family = family_from_json(case["family"])
    psc = variant.scenario(sc)
    cases = family.decode(psc, np.asarray(case["x"], dtype=float)[None])
    problem = psc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick, names=(f"{sc.name}#witness",))
    return simulate(problem, variant.mode, variant.options(family.horizon, refine=refine))


def scenario_campaign(sc: Scenario, run, variants=None, horizon: float = HORIZON) -> dict[str, Campaign]:
    """The readings of one scenario, each searched on its own budget, in the run context ``run`` (a
    :class:`~usv_verify.claims.context.RunContext`, or a budget for a fresh one): memoised there by the
    scenario's value, the budget and the horizon, so the claims of one scenario share it; one scenario's
    campaigns are kept at a time. Its executor runs the searches' independent parts."""
    ctx = as_context(run)
    budget = ctx.budget
    variants = [v for _, v, *_ in _VARIANTS] if variants is None else variants
    got = ctx.cached("campaigns", (sc, budget, horizon), dict, keep=1)
    for v in variants:
        if v.name not in got:
            n = budget.invariance_trajectories if v.name in FULL_BUDGET else max(16, budget.invariance_trajectories // 4)
            got[v.name] = run_campaign(sc, v, n, budget.seed, horizon, executor=ctx.executor)
    return got


def paper_campaign(scenario_name: str, run) -> dict[str, Campaign]:
    return scenario_campaign(PAPER_SCENARIOS[scenario_name], run)


def _variant_doc(variant: Variant) -> dict:
    return {"name": variant.name, "mode": variant.mode.value, "clock": variant.clock.value,
            "blend": variant.blend.value, "dt": variant.dt, "control_every": variant.control_every}


def case_ladder(sc: Scenario, variant: Variant, case: dict) -> PeriodLadder:
    """The controller-period ladder of one case (:mod:`usv_verify.analyses.ladder`)."""
    def run(dt, control_every):
        res = replay_run(sc, replace(variant, dt=dt, control_every=control_every), case)
        return float(res.summary.min_margin[0]), res.status[0].value, res.messages[0]
    return period_ladder(run, dt=variant.dt, control_every=variant.control_every)


def _distribution(camp: Campaign) -> str:
    fams = "; ".join(f.describe() for f in search_families())
    return (f"the initial designs of the falsifier's families ({camp.n_design} independent points, half uniform "
            f"on the unit cube and half with each unit coordinate at a bound with probability {EXTREMAL_P:g}, else "
            f"uniform; with no violation among them the bound holds for the even mixture of the two), over {fams}; "
            f"plus one push at each face, then CMA-ES (face bandit) and local descent, which are not independent draws")


def invariance_verdict(claim_id: str, sc: Scenario, variant: Variant, budget, campaign: Campaign | None = None
                       ) -> CheckResult:
    """Search (or take ``campaign``), confirm the decisive run with the plant step halved (controller
    period kept), ladder a counterexample, and refuse to call a closest approach within the inter-step
    slack "not refuted"."""
    camp = run_campaign(sc, variant, budget.invariance_trajectories, budget.seed) if campaign is None else campaign
    rob, case, found_by = camp.best()
    coarse = replay_run(sc, variant, case)
    if abs(_robustness(coarse) - rob) > 1e-9 * max(1.0, abs(rob)):
        return CheckResult(claim_id=claim_id, verdict=Verdict.ERROR, evidence={"search": camp.to_json()},
                           summary=f"the decisive case does not replay: robustness {rob:.6g} in the search, "
                                   f"{_robustness(coarse):.6g} on replay")
    fine = replay_run(sc, variant, case, refine=2)
    fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    fine_refuted = fine_margin < 0 or fine_status != "ok"
    slack = variant.dt * float(coarse.summary.max_speed[0])
    evidence = {
        "n_trajectories": camp.n_trajectories, "budget": camp.budget, "n_simulations": camp.n_trajectories,
        "scenario": sc.name, "variant": _variant_doc(variant), "families": FAMILIES_DOC,
        "search": camp.to_json(), "found_by": found_by, "smallest_margin": float(coarse.summary.min_margin[0]),
        "robustness": rob, "halved_step_margin": fine_margin, "halved_step_status": fine_status,
        "inter_step_slack": slack, "first_violation_at": camp.simulations_to_first,
        "seconds": round(camp.seconds, 2)}
    witness = {"claim_id": claim_id, "scenario": sc.name, "variant": _variant_doc(variant), "case": jsonable(case),
               "seed": budget.seed, "search": {"found_by": found_by, "simulations_to_first": camp.simulations_to_first,
                                               "n_trajectories": camp.n_trajectories},
               "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"}
    where = sc.polytope.name or sc.name
    if camp.violated or fine_refuted:
        return _falsified(claim_id, sc, variant, camp, case, found_by, fine, evidence, witness, where, budget)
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
            summary=(f"{where}, {variant.name}: no exit in {camp.n_trajectories} adversarial trajectories, but the "
                     f"closest approach {rob * 1e3:.3g} mm is within the inter-step slack {slack * 1e3:.3g} mm "
                     f"(dt x max speed): a continuous-time exit between plant steps cannot be excluded{note}"))
    evidence.update(n_cases=camp.n_design if camp.n_design else 1, distribution=_distribution(camp))
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=evidence,
        summary=(f"{where}, {variant.name}: no exit in {camp.n_trajectories} adversarial trajectories "
                 f"(found_by {found_by}); smallest margin {rob * 1e3:.3g} mm > inter-step slack {slack * 1e3:.3g} mm "
                 f"(halved step {fine_margin * 1e3:.3g} mm)"))


def certified(sc: Scenario, variant: Variant, witness: dict) -> dict:
    """The witness's trajectory under validated numerics (:func:`usv_verify.analyses.certify.certify_witness`),
    as JSON without its width trace."""
    res = certify_witness(witness, scenario=variant.scenario(sc)).to_json()
    return {k: v for k, v in res.items() if k not in ("width_trace", "width_at_handovers")}


def _falsified(claim_id, sc, variant, camp, case, found_by, fine, evidence, witness, where, budget) -> CheckResult:
    fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    if camp.violated and fine_margin >= 0 and fine_status == "ok":
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=evidence,
            summary=(f"{where}, {variant.name}: a violation at dt = {variant.dt:g} s (margin "
                     f"{case['min_margin']:.3g}) vanishes with the step halved (margin {fine_margin:.3g}): "
                     f"an integration artefact?"))
    ladder = case_ladder(sc, variant, case)
    ladders = [{"found_by": found_by, "robustness": case.get("robustness"), **ladder.to_json()}]
    for rob_k, case_k, by_k in camp.counterexamples():
        if case_k is case:
            continue
        lad_k = case_ladder(sc, variant, case_k)
        ladders.append({"found_by": by_k, "robustness": rob_k, **lad_k.to_json()})
        if ladder.finding != "persists" and lad_k.finding == "persists":  # the design finding decides
            fine_k = replay_run(sc, variant, case_k, refine=2)
            if float(fine_k.summary.min_margin[0]) < 0 or fine_k.status[0].value != "ok":
                case, found_by, ladder, fine = case_k, by_k, lad_k, fine_k
                witness = {**witness, "case": jsonable(case_k),
                           "search": {**witness["search"], "found_by": by_k}}
                fine_margin, fine_status = float(fine.summary.min_margin[0]), fine.status[0].value
    evidence["period_ladder"] = ladder.to_json()
    evidence["counterexample_ladders"] = ladders
    evidence["found_by"] = found_by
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
        cert_note = (f"; certified by validated numerics: {cert['status']}, margin in "
                     f"[{cert['min_margin_lower'] * 1e3:.4g}, {cert['min_margin_upper'] * 1e3:.4g}] mm"
                     if exit_proved else f"; validated numerics could not certify it ({cert['status']})")
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=strength, evidence=evidence, witness=witness,
        summary=(f"{where}, {variant.name}: {why}{cert_note} (found by {found_by} after "
                 f"{camp.simulations_to(found_by) or camp.simulations_to_first} trajectories; halved step: margin {fine_margin:.3g}, {fine_status}; period ladder: "
                 f"{ladder.finding})"))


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
               horizon: float = HORIZON, levels: dict | None = None):
    """The premise and domain of an invariance witness: the reading's settings, a family the claims
    search, a unit point in its box that decodes to the witness's initial state, in P_a and R_s.
    ``levels`` (name -> Variant) replaces the paper ladder's levels of ``robustness``."""
    allowed = levels
    if robustness and allowed is None:
        _desc, lvls, _unit, make_level = ROBUSTNESS[robustness]
        allowed = {make_level(lvl).name: make_level(lvl) for lvl in lvls}
    fam_docs = [f.to_json() for f in search_families(horizon)]

    def validate(w: dict) -> None:
        doc = require(w, "variant", dict)
        name = require(doc, "name", str, where="witness.variant")
        var = variant
        if allowed is not None:
            if name not in allowed:
                raise WitnessError("witness.variant.name", f"must be one of the ladder's levels {sorted(allowed)}")
            var = allowed[name]
        for key, want in _variant_doc(var).items():
            if doc.get(key) != want:
                raise WitnessError(f"witness.variant.{key}", f"must be {want!r} for the reading {var.name!r}, "
                                                             f"got {doc.get(key)!r}")
        sc = scenario if scenario is not None else PAPER_SCENARIOS[require(w, "scenario", str)]
        _validate_case(require(w, "case", dict), var.scenario(sc), fam_docs)
        if "refine" in w and w["refine"] not in (1, 2):
            raise WitnessError("witness.refine", f"must be 1 or 2 (the halved-step confirmation), got {w['refine']!r}")
    return validate


def _validate_case(case: dict, sc: Scenario, families_doc: list | None = None) -> None:
    families_doc = FAMILIES_DOC if families_doc is None else families_doc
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

_EXPECTED = {
    # measured with the ci (standard) profile; see docs/interpretations.md I-44 for the evidence
    ("consistent", "P_a1"): Verdict.FALSIFIED, ("consistent", "P_a2"): Verdict.INCONCLUSIVE,
    ("consistent", "P_a3"): Verdict.FALSIFIED, ("consistent", "P_a4"): Verdict.INCONCLUSIVE,
    ("printed-eq46", "P_a1"): Verdict.INCONCLUSIVE, ("printed-eq46", "P_a2"): Verdict.INCONCLUSIVE,
    ("printed-eq46", "P_a3"): Verdict.FALSIFIED, ("printed-eq46", "P_a4"): Verdict.INCONCLUSIVE,
}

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
                    horizon: float = HORIZON, own_sim: bool = False) -> list:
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
                              horizon: float = HORIZON):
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
                 horizon: float = HORIZON):
    desc, _lvls, unit, make = ROBUSTNESS[key]
    steps = list(levels.values()) if levels is not None else [(lvl, make(lvl)) for lvl in _lvls]

    def check(ctx):
        budget = ctx.budget
        sc = PAPER_SCENARIOS["paper-fig3-pa1"] if scenario is None else scenario
        where = sc.polytope.name or sc.name
        n = max(16, budget.invariance_trajectories // ROBUST_LEVEL_SHARE)
        ladder, first_fail, decisive = [], None, None
        for lvl, var in steps:
            res = invariance_verdict(claim_id, sc, var, budget,
                                     campaign=run_campaign(sc, var, n, budget.seed, horizon, executor=ctx.executor))
            ladder.append({unit: lvl, "verdict": res.verdict.value, "smallest_margin": res.evidence["smallest_margin"],
                           "n_trajectories": res.evidence["n_trajectories"], "summary": res.summary})
            if res.verdict in (Verdict.FALSIFIED, Verdict.ERROR):  # an inconclusive level goes on to the next
                first_fail, decisive = lvl, res
                break
            if res.verdict is Verdict.INCONCLUSIVE and decisive is None:
                decisive = res
        total = sum(r["n_trajectories"] for r in ladder)
        evidence = {"n_trajectories": total, "families": FAMILIES_DOC, "ladder": ladder,
                    "stops_holding_at": first_fail, "parameter": desc}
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


_ROBUST_EXPECTED = {"saturation": Verdict.FALSIFIED, "disturbance": Verdict.INCONCLUSIVE,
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


# -- transparency, latch, switching (Theorem 3.3, eq. 46-48) ----------------------------------

def _switch_state(draw, n_groups=3, n=3, region="safe", b1=0.3, b2=0.5):
    """Group coordinates (x, x_dot) constructed to lie in one region of eq. 20."""
    x = np.array([[draw(st.floats(-3.0, -1e-3)) for _ in range(n)] for _ in range(n_groups)])
    with np.errstate(divide="ignore", invalid="ignore"):
        g2 = np.where(x > -b2, 1.0 / (x + b2) - 1.0 / b2, np.inf)
    u = np.array([[draw(st.floats(0.0, 1.0)) for _ in range(n)] for _ in range(n_groups)])
    if region == "safe":
        xd = np.where(np.isfinite(g2), g2 - u * 2.0, draw(st.floats(-5, 5)))
    else:  # hysteresis: some row above g2 but every row below g1 (needs x within b2)
        x = -b1 - u * (b2 - b1) * 0.98 - 1e-3 * (b2 - b1)  # every row in (-b2, -b1)
        g2 = 1.0 / (x + b2) - 1.0 / b2
        xd = g2 + 1e-3  # above the safe bound, and g1 = +inf there: not dangerous
    return x, xd


@st.composite
def _safe_cases(draw, b1=0.3, b2=0.5):
    x, xd = _switch_state(draw, region="safe", b1=b1, b2=b2)
    k_prev = np.array([draw(st.sampled_from([0.0, 1.0])) for _ in range(x.shape[0])])
    u_h = np.array([draw(st.floats(-1e3, 1e3)) for _ in range(3)])
    tau = np.array([draw(st.floats(-1e6, 1e6)) for _ in range(3)])
    return x, xd, k_prev, u_h, tau


def _transparency(case, switch=None) -> None:
    from usv_verify.model.shared import SwitchParams
    x, xd, k_prev, u_h, tau = case
    cls = classify(x[None], xd[None], SwitchParams(b1=0.3, b2=0.5) if switch is None else switch)
    if not cls.safe.all():
        raise PropertyFailed(f"constructed safe state classified otherwise: {cls.safe.tolist()}")
    k = update_switch(k_prev[None], cls)
    for law in BlendLaw:
        u_s, _ = blend(k, u_h[None], tau[None], law)
        if not np.array_equal(u_s[0], u_h):
            raise PropertyFailed(f"in R_s, {law.value}: u_s = {u_s[0].tolist()} != u_h = {u_h.tolist()}")


def _decode_case(w) -> tuple:
    """A switch-property witness input (lists) back to the arrays of the case."""
    return tuple(np.asarray(a, dtype=float) for a in w)


def switch_replay(claim_id: str, which: str, switch=None):
    """``replay`` of thm3.transparency / eq48.latch (at ``switch``'s thresholds, default the paper's)."""
    pred = (lambda c: _transparency(c, switch)) if which == "transparency" else (lambda c: _latch(c, switch))
    return predicate_replay(claim_id, pred, _decode_case)


@claim(group="theorem3", id="thm3.transparency", source="Theorem 3.3, eq. 46-48",
       statement="while the state is in R_s, u_s = u_h exactly (both the consistent and the printed eq. 46)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-27", "I-28"),
       replay=switch_replay("thm3.transparency", "transparency"))
def check_transparency(ctx):
    return property_check(ctx.claim_id, _safe_cases(), _transparency, ctx.budget,
                          domain="3 groups x 3 rows constructed in R_s (b1 = 0.3, b2 = 0.5), k_prev in {0,1}, "
                                 "|u_h| <= 1e3, |tau| <= 1e6")


@st.composite
def _hyst_cases(draw, b1=0.3, b2=0.5):
    x, xd = _switch_state(draw, region="hysteresis", b1=b1, b2=b2)
    k_prev = np.array([draw(st.sampled_from([0.0, 1.0])) for _ in range(x.shape[0])])
    return x, xd, k_prev


def _latch(case, switch=None) -> None:
    from usv_verify.model.shared import SwitchParams
    x, xd, k_prev = case
    cls = classify(x[None], xd[None], SwitchParams(b1=0.3, b2=0.5) if switch is None else switch)
    if not cls.hysteresis.all():
        raise PropertyFailed("constructed hysteresis state classified otherwise")
    k = update_switch(k_prev[None], cls)[0]
    if not np.array_equal(k, k_prev):
        raise PropertyFailed(f"in R_h the switch changed: {k_prev.tolist()} -> {k.tolist()}")


@claim(group="theorem3", id="eq48.latch", source="eq. 47-48", statement="in R_h the switch keeps its previous value k(t-)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-27",),
       replay=switch_replay("eq48.latch", "latch"))
def check_latch(ctx):
    return property_check(ctx.claim_id, _hyst_cases(), _latch, ctx.budget,
                          domain="3 groups x 3 rows constructed in R_h (b1 = 0.3, b2 = 0.5), k_prev in {0,1}")


def transparency_closed_loop(budget, scenarios=None, *, t_final: float = 12.0, own_sim: bool = False,
                             claim_id: str = "thm3.transparency.closed-loop") -> CheckResult:
    """Along each scenario (default: the paper's four; ``scenarios`` a name -> Scenario mapping of
    scenario files) in shared mode, every sample with k = 1 has u_s = u_h bitwise; with ``own_sim`` at
    each scenario's step, controller period and horizon."""
    n, bad, per = 0, None, {}
    items = PAPER_SCENARIOS if scenarios is None else scenarios
    for name, sc in items.items():
        opts = sc.sim_options() if own_sim else SimOptions(t_final=t_final)
        res = simulate(sc.problem(), Mode.SHARED, opts)
        per[name] = {"t_final": opts.t_final, "dt": opts.dt, "control_every": opts.control_every,
                     "status": res.status[0].value, "handovers": int(res.summary.handovers[0]),
                     "min_margin": float(res.summary.min_margin[0])}
        se = res.series
        human = se.k[:, 0] == 1.0
        n += int(human.sum())
        diff = np.flatnonzero(human & ~np.all(se.u_s[:, 0] == se.u_h[:, 0], axis=1))
        if diff.size and bad is None:
            i = int(diff[0])
            bad = {"scenario": name, "t": float(se.t[i]), "u_s": se.u_s[i, 0].tolist(), "u_h": se.u_h[i, 0].tolist()}
    which = "of the 4 paper scenarios" if scenarios is None else "of the scenario file(s)"
    if bad is not None:
        return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED,
                           summary=f"u_s != u_h with k = 1 in {bad['scenario']} at t = {bad['t']:.4f} s",
                           evidence={"n_cases": n}, witness={"claim_id": claim_id, "input": bad})
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
                       summary=f"u_s == u_h bitwise at all {n} human-controlled samples {which}",
                       evidence={"n_cases": n, "per_scenario": per, "domain": ("the four paper scenarios, shared mode, 12 s" if scenarios is None
                                                          else f"{', '.join(items)}, shared mode")})


def switch_properties(budget, switch, which: str, claim_id: str) -> CheckResult:
    """``thm3.transparency`` (``which="transparency"``) or ``eq48.latch`` (``"latch"``) at the thresholds
    of ``switch`` (a scenario file's ``[switch]``), same construction as the paper's claims."""
    b1, b2 = float(switch.b1), float(switch.b2)
    if which == "transparency":
        return property_check(claim_id, _safe_cases(b1, b2), lambda c: _transparency(c, switch), budget,
                              domain=f"3 groups x 3 rows constructed in R_s (b1 = {b1:g}, b2 = {b2:g}), k_prev in "
                                     "{0,1}, |u_h| <= 1e3, |tau| <= 1e6")
    return property_check(claim_id, _hyst_cases(b1, b2), lambda c: _latch(c, switch), budget,
                          domain=f"3 groups x 3 rows constructed in R_h (b1 = {b1:g}, b2 = {b2:g}), k_prev in {{0,1}}")


@claim(group="theorem3", cost="medium", id="thm3.transparency.closed-loop", source="Theorem 3.3",
       statement="along the paper scenarios in shared mode, every sample with k = 1 has u_s = u_h bitwise",
       method=Method.SIMULATION, expected=Verdict.NOT_REFUTED, reading=("I-28",),
       replay=lambda w: transparency_closed_loop(None))
def check_transparency_loop(ctx):
    return transparency_closed_loop(ctx.budget)


#: the switching check's controller periods, as fractions of the first (2.5 ms on the paper's scenarios)
SWITCH_HALVINGS = (1, 2, 4)


def _switch_run(sc: Scenario, dt: float, control_every: int, t_final: float) -> dict:
    res = simulate(sc.problem(), Mode.SHARED, SimOptions(t_final=t_final, dt=dt, control_every=control_every,
                                                         keep_series=False))
    s = res.summary
    return {"scenario": sc.name, "control_period": dt * control_every, "dt": dt, "control_every": control_every,
            "t_final": t_final, "handovers": int(s.handovers[0]),
            "min_dwell": float(s.min_dwell[0]) if np.isfinite(s.min_dwell[0]) else None,
            "status": res.status[0].value}


def _chatters(r: list[dict]) -> bool:
    """More than 2.5x the switches at a quarter of the controller period, each dwell one period."""
    counts = [x["handovers"] for x in r]
    dwell_is_one_period = all(x["min_dwell"] is not None and x["min_dwell"] <= 1.01 * x["control_period"] for x in r)
    return counts[0] >= 4 and counts[-1] >= 2.5 * counts[0] and dwell_is_one_period


def switching(budget, scenarios=None, *, t_final: float = 8.0, own_sim: bool = False,
              claim_id: str = "thm3.switching") -> CheckResult:
    """Switch counts as the controller period halves twice, on the paper's scenarios (plant step = period
    2.5, 1.25, 0.625 ms) or on ``scenarios`` (with ``own_sim``: each file's step and controller period
    halved twice, its horizon)."""
    rows = []
    items = PAPER_SCENARIOS if scenarios is None else scenarios
    for name, sc in items.items():
        base_dt, every = (sc.dt, sc.control_every) if own_sim else (0.0025, 1)
        horizon = sc.t_final if own_sim else t_final
        r = [_switch_run(sc, base_dt / h, every, horizon) for h in SWITCH_HALVINGS]
        rows.extend(r)
        counts = [x["handovers"] for x in r]
        if _chatters(r):
            periods = ", ".join(f"{x['control_period'] * 1e3:g}" for x in r)
            return CheckResult(
                claim_id=claim_id, verdict=Verdict.FALSIFIED,
                summary=(f"{name}: {counts[0]} -> {counts[1]} -> {counts[2]} switches in {horizon:g} s as the control "
                         f"period halves twice ({periods} ms); the shortest dwell is one control period every time "
                         f"(chattering)"),
                evidence={"n_cases": len(rows), "runs": rows}, witness={"claim_id": claim_id, "input": r})
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
                       summary="switch counts do not grow with the control rate",
                       evidence={"n_cases": len(rows), "runs": rows,
                                 "domain": (f"{', '.join(items)}, shared mode, the controller period halved twice")})


def replay_switching(witness: dict, scenarios=None) -> CheckResult:
    """Re-simulate the witness's runs (its scenario, step, controller period and horizon per row) and
    apply the chattering criterion again."""
    cid = witness["claim_id"]
    items = PAPER_SCENARIOS if scenarios is None else scenarios
    rows = witness["input"]
    r = [_switch_run(items[x["scenario"]], float(x.get("dt", x["control_period"])), int(x.get("control_every", 1)),
                     float(x.get("t_final", 8.0))) for x in rows]
    counts = " -> ".join(str(x["handovers"]) for x in r)
    if _chatters(r):
        return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, witness=witness,
                           summary=f"replayed: {r[0]['scenario']}: {counts} switches as the period halves; the "
                                   f"shortest dwell is one control period every time")
    return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                       summary=f"replayed: {counts} switches: no chattering", evidence={"n_cases": len(r)})


def _validate_switching(scenarios=None):
    def validate(w: dict) -> None:
        items = PAPER_SCENARIOS if scenarios is None else scenarios
        rows = require(w, "input", list)
        if len(rows) != len(SWITCH_HALVINGS):
            raise WitnessError("witness.input", f"must hold {len(SWITCH_HALVINGS)} runs, got {len(rows)}")
        for i, x in enumerate(rows):
            where = f"witness.input[{i}]"
            if not isinstance(x, dict):
                raise WitnessError(where, "must be an object")
            name = require(x, "scenario", str, where=where)
            if name not in items:
                raise WitnessError(f"{where}.scenario", f"must be one of {', '.join(items)}, got {name!r}")
            for key in ("control_period", "dt", "t_final"):
                if key in x:
                    in_range(float(require(x, key, (int, float), where=where)), 0.0, 1e4, f"{where}.{key}",
                             lo_open=True)
            if "dt" in x and float(x.get("t_final", 8.0)) / float(x["dt"]) > 1e7:
                raise WitnessError(f"{where}.dt", "gives more than 1e7 steps")
    return validate


@claim(group="theorem3", cost="medium", id="thm3.switching", source="Theorem 3, eq. 47-48 (hysteresis)",
       statement="the switch changes finitely often in finite time with a dwell time bounded away from 0 "
                 "(no chattering): the number of switches does not grow as the controller period shrinks",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=("I-19", "I-27"), replay=replay_switching,
       validate=_validate_switching())
def check_switching(ctx):
    return switching(ctx.budget)
