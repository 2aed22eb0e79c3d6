"""Theorem 3 and eq. 46-48 as claims: invariance of P_a, transparency, the latch, switching.

Invariance (Theorem 3.1) is checked per paper set and per reading of the
shared law, by the adversarial search of :mod:`usv_verify.analyses.invariance`:

* ``thm3.invariance/<set>`` -- the consistent reading (envelope restarted at
  handover, ``u_s = k u_h + (1 - k) tau``); gated;
* ``thm3.invariance.global-clock/<set>`` -- the paper-literal envelope clock;
* ``thm3.invariance.printed-eq46/<set>`` -- the printed blending sum;
* ``thm3.invariance.human-only/<set>`` -- the baseline without the autonomy
  (Fig. 3-4's red lines): must come out falsified; gated;
* robustness beyond the paper on P_a1: thruster saturation, a current plus a
  wave-like load, model mismatch, a slower controller.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import strategies as st

from usv_verify.model.disturbance import Disturbance
from usv_verify.analyses.invariance import AdversaryDomain, SearchReport, Variant, campaign, falsify, replay_witness
from usv_verify.analyses.ladder import PeriodLadder, period_ladder
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.model.shared import BlendLaw, blend, classify, update_switch
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions, simulate
from usv_verify.verdicts import CheckResult, Verdict
from .registry import Method, claim
from .runner import PropertyFailed, jsonable, property_check

DOMAIN = AdversaryDomain()

#: CyberShip II thrust limits, order of magnitude (surge N, sway N, yaw N m); ledger I-31
THRUST_LIMITS = np.array([2.0, 1.5, 1.5])


def _search(sc: Scenario, variant: Variant, budget, domain: AdversaryDomain = DOMAIN) -> SearchReport:
    return falsify(sc, domain, variant, n_random=budget.sim_batch, batch=budget.sim_batch,
                   hypothesis_batches=budget.sim_batches - 1, de_generations=budget.sim_batches - 1,
                   seed=budget.seed, stop_at_first=True)


_CAMPAIGNS: dict = {}


def scenario_campaign(sc: Scenario, budget, domain: AdversaryDomain = DOMAIN) -> dict[str, SearchReport]:
    """The four readings of one scenario searched together (memoised per scenario object and budget)."""
    key = (id(sc), sc.name, budget, domain)
    if key not in _CAMPAIGNS:
        _CAMPAIGNS.clear()  # keep one scenario's campaign at a time
        _CAMPAIGNS[key] = campaign(
            sc, domain, [v for _, v, *_ in _VARIANTS],
            n_random=budget.sim_batch, batch=budget.sim_batch, hypothesis_batches=budget.sim_batches - 1,
            de_generations=budget.sim_batches - 1, seed=budget.seed)
    return _CAMPAIGNS[key]


def paper_campaign(scenario_name: str, budget, domain: AdversaryDomain = DOMAIN) -> dict[str, SearchReport]:
    return scenario_campaign(PAPER_SCENARIOS[scenario_name], budget, domain)


def _variant_doc(variant: Variant) -> dict:
    return {"name": variant.name, "mode": variant.mode.value, "clock": variant.clock.value,
            "blend": variant.blend.value, "dt": variant.dt, "control_every": variant.control_every}


def case_ladder(sc: Scenario, domain: AdversaryDomain, variant: Variant, case: dict) -> PeriodLadder:
    """The controller-period ladder of one case (:mod:`usv_verify.analyses.ladder`)."""
    def run(dt, control_every):
        out = replay_witness(sc, domain, replace(variant, dt=dt, control_every=control_every), case)
        return float(out.min_margin[0]), out.status[0].value, out.messages[0]
    return period_ladder(run, dt=variant.dt, control_every=variant.control_every)


def invariance_verdict(claim_id: str, sc: Scenario, variant: Variant, budget,
                       domain: AdversaryDomain = DOMAIN, report: SearchReport | None = None) -> CheckResult:
    """Search (or take ``report``), then confirm the decisive run with the plant step halved
    (controller period kept)."""
    rep = _search(sc, variant, budget, domain) if report is None else report
    case = rep.best_case
    fine = rep.refined if rep.refined is not None else replay_witness(sc, domain, variant, case, refine=2)
    fine_margin = float(fine.min_margin[0])
    fine_refuted = bool(fine.refuted[0])
    slack = variant.dt * float(np.max(fine.max_speed))
    evidence = {
        "n_cases": rep.n_trajectories, "n_simulations": rep.n_simulations, "domain": domain.describe(),
        "scenario": sc.name, "variant": _variant_doc(variant), "phases": rep.phases,
        "smallest_margin": rep.best_robustness if rep.best_robustness > -1 else case["min_margin"],
        "smallest_margin_phase": rep.best_phase, "halved_step_margin": fine_margin,
        "halved_step_status": fine.status[0].value, "inter_step_slack": slack,
        "first_violation_at": rep.first_violation_at, "seconds": round(rep.seconds, 2),
        "margins_sample": [round(m, 6) for m in rep.margins[:400]],
    }
    witness = {"claim_id": claim_id, "scenario": sc.name, "variant": _variant_doc(variant),
               "domain": jsonable(domain), "case": jsonable(case), "seed": budget.seed,
               "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"}
    if rep.violated:
        if not fine_refuted:
            return CheckResult(
                claim_id=claim_id, verdict=Verdict.INCONCLUSIVE,
                summary=(f"a violation at dt = {variant.dt:g} s (margin {case['min_margin']:.3g}) vanishes "
                         f"with the step halved (margin {fine_margin:.3g}): integration artefact?"),
                evidence=evidence)
        why = (case["message"] if case["status"] != "ok"
               else f"leaves P_a by {-case['min_margin']:.3g} at t = {case['t_min_margin']:.4g} s")
        ladder = case_ladder(sc, domain, variant, case)
        evidence["period_ladder"] = ladder.to_json()
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.FALSIFIED,
            summary=(f"{sc.polytope.name}, {variant.name}: {why} (found by {rep.best_phase} after "
                     f"{rep.first_violation_at} trajectories; halved step: margin {fine_margin:.3g}, "
                     f"{fine.status[0].value}; period ladder: {ladder.finding})"),
            evidence=evidence, witness=witness)
    if fine_refuted:
        ladder = case_ladder(sc, domain, variant, case)
        evidence["period_ladder"] = ladder.to_json()
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.FALSIFIED,
            summary=(f"{sc.polytope.name}, {variant.name}: the closest run leaves P_a when the plant step is "
                     f"halved (margin {fine_margin:.3g}, {fine.status[0].value}; period ladder: {ladder.finding})"),
            evidence=evidence, witness={**witness, "refine": 2})
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
        summary=(f"{sc.polytope.name}, {variant.name}: no exit in {rep.n_trajectories} adversarial trajectories; "
                 f"smallest margin {rep.best_robustness:.3g} (halved step {fine_margin:.3g}; "
                 f"inter-step slack <= {slack:.2g})"),
        evidence=evidence)


def _replay_for(variant: Variant, scenario: Scenario | None = None):
    def replay(witness: dict) -> CheckResult:
        sc = scenario if scenario is not None else PAPER_SCENARIOS[witness["scenario"]]
        domain = AdversaryDomain(**{k: val for k, val in witness["domain"].items() if k != "__type__"})
        refine = int(witness.get("refine", 1))
        out = replay_witness(sc, domain, variant, witness["case"], refine=refine)
        cid = witness["claim_id"]
        if out.refuted[0]:
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED,
                               summary=f"replayed: min margin {out.min_margin[0]:.4g}, status "
                                       f"{out.status[0].value}: {out.messages[0]}", witness=witness)
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, evidence={"n_cases": 1},
                           summary=f"replayed: no violation (min margin {out.min_margin[0]:.4g})")
    return replay


CONSISTENT = Variant(name="consistent")
GLOBAL_CLOCK = Variant(name="global-clock", clock=ClockMode.GLOBAL)
PRINTED_EQ46 = Variant(name="printed-eq46", blend=BlendLaw.PRINTED_EQ46)
HUMAN_ONLY = Variant(name="human-only", mode=Mode.HUMAN)

_EXPECTED = {
    # measured with the ci profile; see the claims table for the evidence
    ("consistent", "P_a1"): Verdict.NOT_REFUTED, ("consistent", "P_a2"): Verdict.NOT_REFUTED,
    ("consistent", "P_a3"): Verdict.FALSIFIED, ("consistent", "P_a4"): Verdict.NOT_REFUTED,
    ("printed-eq46", "P_a1"): Verdict.NOT_REFUTED, ("printed-eq46", "P_a2"): Verdict.NOT_REFUTED,
    ("printed-eq46", "P_a3"): Verdict.FALSIFIED, ("printed-eq46", "P_a4"): Verdict.NOT_REFUTED,
}

_VARIANTS = [
    ("thm3.invariance", CONSISTENT, True, "Theorem 3.1 (consistent reading)", ("I-21", "I-26", "I-28")),
    ("thm3.invariance.global-clock", GLOBAL_CLOCK, True, "Theorem 3.1 with the paper-literal envelope clock",
     ("I-21",)),
    ("thm3.invariance.printed-eq46", PRINTED_EQ46, False, "Theorem 3.1 with the printed eq. 46", ("I-28",)),
    ("thm3.invariance.human-only", HUMAN_ONLY, True, "Fig. 3-4 red line (human only)", ("I-30",)),
]


def _make_inv(claim_id: str, scenario_name: str, variant: Variant):
    def check(budget):
        report = paper_campaign(scenario_name, budget)[variant.name]
        return invariance_verdict(claim_id, PAPER_SCENARIOS[scenario_name], variant, budget, report=report)
    return check


FAMILIES = {base: (var, gated, src, rd) for base, var, gated, src, rd in _VARIANTS}


def scenario_claims(sc: Scenario, families: list[str], expected: dict[str, Verdict] | None = None) -> list:
    """Invariance claims of ``families`` (e.g. ``"thm3.invariance"``) for a user scenario.

    They are not registered (ids ``<family>/<scenario name>``); ``expected``
    maps a family to the verdict the user expects (the gate compares them).
    """
    from .registry import Claim

    out = []
    for fam in families:
        if fam not in FAMILIES:
            raise KeyError(fam)
        var, gated, src, rd = FAMILIES[fam]
        cid = f"{fam}/{sc.name}"

        def check(budget, _cid=cid, _var=var):
            report = scenario_campaign(sc, budget)[_var.name]
            return invariance_verdict(_cid, sc, _var, budget, report=report)

        stmt = (f"{sc.name}: the human alone drives the vessel out of P_a" if var is HUMAN_ONLY else
                f"{sc.name}: eta(t) stays in {sc.polytope.name or 'P_a'} for all t under the shared switch "
                f"({var.name}), for every joystick sequence and initial state in R_s")
        exp = (expected or {}).get(fam, Verdict.FALSIFIED if var is HUMAN_ONLY else Verdict.NOT_REFUTED)
        out.append(Claim(id=cid, source=src, statement=stmt, method=Method.SIMULATION, check=check,
                         expected=Verdict(exp), reading=rd, gated=True, replay=_replay_for(var, sc),
                         tags=("invariance", sc.name, var.name)))
    return out


for _scn, _sc in PAPER_SCENARIOS.items():
    _set = _sc.polytope.name
    for _base, _var, _gated, _src, _rd in _VARIANTS:
        _id = f"{_base}/{_set}"
        if _var is HUMAN_ONLY:
            _stmt = f"{_set}: the human alone drives the vessel out of P_a (so the switch is needed)"
            _exp = Verdict.FALSIFIED
        else:
            _stmt = (f"{_set}: eta(t) stays in P_a for all t under the shared switch ({_var.name}), for every "
                     f"joystick sequence and initial state in R_s")
            _exp = _EXPECTED.get((_var.name, _set), Verdict.FALSIFIED)
        claim(id=_id, source=_src, statement=_stmt, method=Method.SIMULATION, expected=_exp, reading=_rd,
              gated=_gated, replay=_replay_for(_var), tags=("invariance", _set, _var.name))(
            _make_inv(_id, _scn, _var))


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


def _make_robust(claim_id: str, key: str):
    desc, levels, unit, make = ROBUSTNESS[key]

    def check(budget):
        sc = PAPER_SCENARIOS["paper-fig3-pa1"]
        small = replace(budget, sim_batches=1)  # per level: the paper case and sim_batch random cases
        ladder, first_fail, decisive = [], None, None
        for lvl in levels:
            res = invariance_verdict(claim_id, sc, make(lvl), small)
            ladder.append({unit: lvl, "verdict": res.verdict.value, "smallest_margin": res.evidence["smallest_margin"],
                           "n_cases": res.evidence["n_cases"], "summary": res.summary})
            if res.verdict is not Verdict.NOT_REFUTED and first_fail is None:
                first_fail, decisive = lvl, res
                break
        evidence = {"n_cases": sum(r["n_cases"] for r in ladder), "domain": DOMAIN.describe(),
                    "ladder": ladder, "stops_holding_at": first_fail, "parameter": desc}
        if decisive is not None and decisive.verdict is Verdict.FALSIFIED:
            return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED,
                               summary=f"invariance on P_a1 stops holding at {unit} = {first_fail:g}: {decisive.summary}",
                               evidence=evidence, witness=decisive.witness)
        if decisive is not None:
            return CheckResult(claim_id=claim_id, verdict=decisive.verdict, evidence=evidence,
                               summary=f"at {unit} = {first_fail:g}: {decisive.summary}")
        return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, evidence=evidence,
                           summary=f"invariance on P_a1 not refuted up to {unit} = {levels[-1]:g} "
                                   f"({evidence['n_cases']} trajectories)")
    return check


_ROBUST_EXPECTED = {"saturation": Verdict.FALSIFIED, "disturbance": Verdict.FALSIFIED,
                    "mismatch": Verdict.FALSIFIED, "period": Verdict.FALSIFIED}

for _key, (_desc, _levels, _unit, _mk) in ROBUSTNESS.items():
    _id = f"thm3.invariance.{_key}/P_a1"
    claim(id=_id, source="Theorem 3.1, beyond the paper",
          statement=f"P_a1: invariance holds under {_desc}, for {_unit} in {_levels}",
          method=Method.SIMULATION, expected=_ROBUST_EXPECTED[_key], reading=("I-31", "I-34"),
          tags=("invariance", "robustness", "P_a1"))(_make_robust(_id, _key))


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
def _safe_cases(draw):
    x, xd = _switch_state(draw, region="safe")
    k_prev = np.array([draw(st.sampled_from([0.0, 1.0])) for _ in range(x.shape[0])])
    u_h = np.array([draw(st.floats(-1e3, 1e3)) for _ in range(3)])
    tau = np.array([draw(st.floats(-1e6, 1e6)) for _ in range(3)])
    return x, xd, k_prev, u_h, tau


def _transparency(case) -> None:
    from usv_verify.model.shared import SwitchParams
    x, xd, k_prev, u_h, tau = case
    cls = classify(x[None], xd[None], SwitchParams(b1=0.3, b2=0.5))
    if not cls.safe.all():
        raise PropertyFailed(f"constructed safe state classified otherwise: {cls.safe.tolist()}")
    k = update_switch(k_prev[None], cls)
    for law in BlendLaw:
        u_s, _ = blend(k, u_h[None], tau[None], law)
        if not np.array_equal(u_s[0], u_h):
            raise PropertyFailed(f"in R_s, {law.value}: u_s = {u_s[0].tolist()} != u_h = {u_h.tolist()}")


@claim(id="thm3.transparency", source="Theorem 3.3, eq. 46-48",
       statement="while the state is in R_s, u_s = u_h exactly (both the consistent and the printed eq. 46)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-27", "I-28"))
def check_transparency(budget):
    return property_check("thm3.transparency", _safe_cases(), _transparency, budget,
                          domain="3 groups x 3 rows constructed in R_s (b1 = 0.3, b2 = 0.5), k_prev in {0,1}, "
                                 "|u_h| <= 1e3, |tau| <= 1e6")


@st.composite
def _hyst_cases(draw):
    x, xd = _switch_state(draw, region="hysteresis")
    k_prev = np.array([draw(st.sampled_from([0.0, 1.0])) for _ in range(x.shape[0])])
    return x, xd, k_prev


def _latch(case) -> None:
    from usv_verify.model.shared import SwitchParams
    x, xd, k_prev = case
    cls = classify(x[None], xd[None], SwitchParams(b1=0.3, b2=0.5))
    if not cls.hysteresis.all():
        raise PropertyFailed("constructed hysteresis state classified otherwise")
    k = update_switch(k_prev[None], cls)[0]
    if not np.array_equal(k, k_prev):
        raise PropertyFailed(f"in R_h the switch changed: {k_prev.tolist()} -> {k.tolist()}")


@claim(id="eq48.latch", source="eq. 47-48", statement="in R_h the switch keeps its previous value k(t-)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-27",))
def check_latch(budget):
    return property_check("eq48.latch", _hyst_cases(), _latch, budget,
                          domain="3 groups x 3 rows constructed in R_h (b1 = 0.3, b2 = 0.5), k_prev in {0,1}")


@claim(id="thm3.transparency.closed-loop", source="Theorem 3.3",
       statement="along the paper scenarios in shared mode, every sample with k = 1 has u_s = u_h bitwise",
       method=Method.SIMULATION, expected=Verdict.NOT_REFUTED, reading=("I-28",))
def check_transparency_loop(budget):
    n, bad = 0, None
    for name, sc in PAPER_SCENARIOS.items():
        res = simulate(sc.problem(), Mode.SHARED, SimOptions(t_final=12.0))
        se = res.series
        human = se.k[:, 0] == 1.0
        n += int(human.sum())
        diff = np.flatnonzero(human & ~np.all(se.u_s[:, 0] == se.u_h[:, 0], axis=1))
        if diff.size and bad is None:
            i = int(diff[0])
            bad = {"scenario": name, "t": float(se.t[i]), "u_s": se.u_s[i, 0].tolist(), "u_h": se.u_h[i, 0].tolist()}
    if bad is not None:
        return CheckResult(claim_id="thm3.transparency.closed-loop", verdict=Verdict.FALSIFIED,
                           summary=f"u_s != u_h with k = 1 in {bad['scenario']} at t = {bad['t']:.4f} s",
                           evidence={"n_cases": n}, witness={"claim_id": "thm3.transparency.closed-loop", "input": bad})
    return CheckResult(claim_id="thm3.transparency.closed-loop", verdict=Verdict.NOT_REFUTED,
                       summary=f"u_s == u_h bitwise at all {n} human-controlled samples of the 4 paper scenarios",
                       evidence={"n_cases": n, "domain": "the four paper scenarios, shared mode, 12 s"})


@claim(id="thm3.switching", source="Theorem 3, eq. 47-48 (hysteresis)",
       statement="the switch changes finitely often in finite time with a dwell time bounded away from 0 "
                 "(no chattering): the number of switches does not grow as the controller period shrinks",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=("I-19", "I-27"))
def check_switching(budget):
    rows = []
    for name, sc in PAPER_SCENARIOS.items():
        r = []
        for dt in (0.0025, 0.00125, 0.000625):
            res = simulate(sc.problem(), Mode.SHARED, SimOptions(t_final=8.0, dt=dt, keep_series=False))
            s = res.summary
            r.append({"scenario": name, "control_period": dt, "handovers": int(s.handovers[0]),
                      "min_dwell": float(s.min_dwell[0]) if np.isfinite(s.min_dwell[0]) else None,
                      "status": res.status[0].value})
        rows.extend(r)
        counts = [x["handovers"] for x in r]
        dwell_is_one_period = all(x["min_dwell"] is not None and x["min_dwell"] <= 1.01 * x["control_period"]
                                  for x in r)
        if counts[0] >= 4 and counts[2] >= 2.5 * counts[0] and dwell_is_one_period:
            return CheckResult(
                claim_id="thm3.switching", verdict=Verdict.FALSIFIED,
                summary=(f"{name}: {counts[0]} -> {counts[1]} -> {counts[2]} switches in 8 s as the control period "
                         f"halves twice (2.5, 1.25, 0.625 ms); the shortest dwell is one control period every time "
                         f"(chattering)"),
                evidence={"n_cases": len(rows), "runs": rows}, witness={"claim_id": "thm3.switching", "input": r})
    return CheckResult(claim_id="thm3.switching", verdict=Verdict.NOT_REFUTED,
                       summary="switch counts do not grow with the control rate",
                       evidence={"n_cases": len(rows), "runs": rows,
                                 "domain": "the four paper scenarios, shared mode, 8 s, control period 2.5, 1.25, "
                                           "0.625 ms"})
