"""Theorem 1 on the continuous-time loop, on the cases where the sampled implementation breaches.

``thm1.autonomy.continuous`` re-runs the sampled check ``thm1.autonomy``
(without its dt/2 refinement) under the same budget, regenerates the batches
it simulated from their Hypothesis draws (``closed_loop.thm1_scenarios``, the
same generator), re-simulates the batches with failures to list every
scenario that breached the barrier, and integrates up to N of them
(:func:`n_cases_for`) in continuous time with
:func:`usv_verify.sim.continuous.simulate_continuous` (controller inside the
right-hand side, DOP853, barrier as a terminal event; the compiled DOP853, scipy's
step for step, unless ``solve_ivp`` is preferred or the design is one the kernel
does not know: each case records its ``continuous_integrator``).

Verdict ``falsified`` if one of them breaches in continuous time too (the
finding is then about Theorem 1 itself, not the 2.5 ms sampling); otherwise
``not_refuted`` with ``n_cases`` the number integrated (the sampled breaches
are then attributed to sampling, I-19 / I-36).
"""

from __future__ import annotations

import numpy as np

from usv_verify.sim.continuous import OK, simulate_continuous
from usv_verify.model.controller import PAPER_DESIGN, FtppcDesign
from usv_verify.profiles import Budget
from usv_verify.model.reference import Reference
from usv_verify.sim.simulator import Mode, Status, simulate
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .closed_loop import (DT, THM1_T_FINAL, _breach_detail, _replay_result, _thm1_options, _thm1_problem,
                          _thm1_witness_input, design_from_json, remark6_rows, thm1_autonomy, thm1_scenarios,
                          validate_thm1_input)
from .registry import Method, claim
from .runner import jsonable
from .witness import WitnessError, WitnessShape, in_range, number, require

__all__ = ["thm1_continuous", "replay_thm1_continuous", "n_cases_for", "RTOL", "ATOL", "METHOD"]

CLAIM_ID = "thm1.autonomy.continuous"
#: integrator settings of the claim (DOP853 is stability-limited on this loop: tighter costs time, not accuracy)
RTOL, ATOL, METHOD = 1e-8, 1e-10, "DOP853"
MAX_CASES = 8


def n_cases_for(budget: Budget) -> int:
    """How many sampled breaches are integrated: min(8, sim_batch // 8), at least 1 (ci: 4)."""
    return max(1, min(MAX_CASES, budget.sim_batch // 8))


def _sampled_breaches(budget: Budget, design: FtppcDesign, t_final: float, dt: float, scenario=None,
                      control_every: int = 1):
    """The sampled check's result and every scenario of its batches that stopped (breached), in batch order."""
    sampled = thm1_autonomy(budget, design, t_final=t_final, dt=dt, refine=False, scenario=scenario,
                            control_every=control_every)
    cases = []
    for b, rec in enumerate(sampled.evidence.get("per_batch", [])):
        if not rec["n_failed"]:
            continue
        sc = thm1_scenarios(rec["draw"], budget.sim_batch, design)
        res = simulate(_thm1_problem(design, sc.eta0, sc.V0, sc.reference, scenario), Mode.AUTO,
                       _thm1_options(t_final, dt, control_every))
        for i in range(sc.batch):
            if res.status[i] is Status.OK:
                continue
            d = _breach_detail(res, i, sc.reference, design)
            cases.append({"batch": b, "index": i, "draw": rec["draw"], "sampled_status": res.status[i].value,
                          "sampled_message": res.messages[i], "sampled_t_stop": d["t_stop"],
                          "sampled_t_stop_minus_T": d["t_stop_minus_T"], "sampled_level": d["level"],
                          "input": _thm1_witness_input(design, sc.eta0, sc.V0, sc.reference, i, t_final, dt,
                                                       control_every)})
    return sampled, cases


def _problem_of(inp: dict, scenario=None):
    design = design_from_json(inp["design"])
    eta0 = np.asarray(inp["eta0"], dtype=float)[None, :]
    V0 = np.asarray(inp["V0"], dtype=float)[None, :]
    ref = Reference(**{k: np.asarray(v, dtype=float) for k, v in inp["reference"].items()})
    return design, eta0, V0, ref, _thm1_problem(design, eta0, V0, ref, scenario)


def _continuous_record(r) -> dict:
    return {"continuous_status": r.status, "continuous_message": r.message, "continuous_t_stop": r.t_stop,
            "continuous_max_z_over_k": r.max_z_over_k, "continuous_max_abs_z_eta": r.max_abs_z_eta,
            "continuous_max_abs_z_V": r.max_abs_z_V, "continuous_max_abs_error_after_T": r.max_abs_error_after_T,
            "nfev": r.nfev, "continuous_integrator": r.integrator}


def thm1_continuous(budget: Budget, design: FtppcDesign = PAPER_DESIGN, *, t_final: float = THM1_T_FINAL,
                    dt: float = DT, n_max: int | None = None, scenario=None, control_every: int = 1,
                    claim_id: str = CLAIM_ID) -> CheckResult:
    """``scenario`` (a user file) supplies the vessel, actuator limits and disturbance of both the sampled
    sweep and the continuous runs; ``dt``/``control_every`` are the sampled runs' step and period."""
    CLAIM_ID = claim_id  # noqa: N806  (the results below carry the caller's id)
    n_max = n_cases_for(budget) if n_max is None else n_max
    sampled, cases = _sampled_breaches(budget, design, t_final, dt, scenario, control_every)
    base = {"sampled_claim": "thm1.autonomy", "sampled_verdict": sampled.verdict.value,
            "sampled_n_scenarios": sampled.evidence.get("n_scenarios"),
            "sampled_n_failed": sampled.evidence.get("n_failed"), "sampled_n_breached": len(cases),
            "n_max": n_max, "t_final": t_final, "sampled_dt": dt,
            "integrator": {"method": METHOD, "rtol": RTOL, "atol": ATOL, "event": "min_j (k - |z_j|) = 0, terminal"},
            "selection": "the first n_max breaching scenarios in batch order",
            "distribution": "the first n_max scenarios (in batch order) on which the sampled thm1.autonomy run "
                            "breached, each integrated once: a selection of the sampled check's breaches, not a "
                            "random draw; the 95 % bound is about those breaches only"}
    if not cases:
        return CheckResult(claim_id=CLAIM_ID, verdict=Verdict.INCONCLUSIVE,
                           summary=f"the sampled check ({sampled.verdict.value}) breached on no scenario: "
                                   "nothing to integrate", evidence={"n_cases": 0, **base})
    per, first_fail = [], None
    for c in cases[:n_max]:
        *_, problem = _problem_of(c["input"], scenario)
        r = simulate_continuous(problem, t_final=t_final, rtol=RTOL, atol=ATOL, method=METHOD)
        row = {k: c[k] for k in ("batch", "index", "sampled_status", "sampled_t_stop", "sampled_t_stop_minus_T",
                                 "sampled_level", "sampled_message")} | _continuous_record(r)
        per.append(row)
        if r.status != OK and first_fail is None:
            first_fail = (c, row)
    worst = max(p["continuous_max_z_over_k"] for p in per)
    ev = {"n_cases": len(per), **base, "per_case": jsonable(per), "continuous_max_z_over_k_worst": worst}
    if first_fail is not None:
        c, row = first_fail
        n_bad = sum(p["continuous_status"] != OK for p in per)
        witness = {"claim_id": CLAIM_ID, "message": row["continuous_message"], "input": c["input"],
                   "batch_draw": jsonable(c["draw"]), "batch_index": c["index"],
                   "integrator": {"method": METHOD, "rtol": RTOL, "atol": ATOL},
                   "continuous_status": row["continuous_status"], "sampled_t_stop": row["sampled_t_stop"],
                   "replay": f"usv-verify replay WITNESS.json  # claim {CLAIM_ID}"}
        return CheckResult(claim_id=CLAIM_ID, verdict=Verdict.FALSIFIED,
                           summary=(f"counterexample: the continuous-time loop breaches too ({row['continuous_message']}; "
                                    f"sampled breach at t = {row['sampled_t_stop']:.4f} s); {n_bad} of {len(per)} "
                                    "integrated sampled breaches also breach in continuous time"),
                           evidence=ev, witness=witness, strength=Strength.SAMPLED)
    ts = [p["sampled_t_stop"] for p in per]
    return CheckResult(
        claim_id=CLAIM_ID, verdict=Verdict.NOT_REFUTED,
        summary=(f"none of {len(per)} sampled breaches (of {len(cases)}; sampled t_stop in [{min(ts):.3f}, "
                 f"{max(ts):.3f}] s) breaches in continuous time up to {t_final:g} s: max |z|/k = {worst:.4f} "
                 f"(DOP853 rtol {RTOL:g}); the sampled breaches are attributed to the 2.5 ms sampling"),
        evidence=ev, strength=Strength.SAMPLED)


def replay_thm1_continuous(witness: dict, scenario=None, claim_id: str = CLAIM_ID) -> CheckResult:
    """Integrate the witness scenario alone in continuous time (``scenario``: a user file's vessel,
    limits and disturbance)."""
    inp = witness["input"]
    design, eta0, V0, ref, problem = _problem_of(inp, scenario)
    ok_eta, ok_V = remark6_rows(design, eta0, V0, ref)
    if not (ok_eta[0] and ok_V[0]):
        raise ValueError("the witness's initial state violates Remark 6: it is not in the claim's domain")
    integ = witness.get("integrator", {})
    r = simulate_continuous(problem, t_final=inp["t_final"], rtol=integ.get("rtol", RTOL),
                            atol=integ.get("atol", ATOL), method=integ.get("method", METHOD))
    ev = _continuous_record(r) | {"status": r.status, "message": r.message}
    why = None if r.status == OK else r.message
    return _replay_result(claim_id, witness, why, f"continuous run ok, max |z|/k = {r.max_z_over_k:.4f}", ev)


CONTINUOUS_SHAPE = WitnessShape.of({"claim_id", "input", "integrator"}, {
    "message", "batch_draw", "batch_index", "continuous_status", "sampled_t_stop", "replay"})
_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def validate_continuous_witness(w: dict) -> None:
    """``Claim.validate`` of thm1.autonomy.continuous: the Theorem 1 premise and domain of the input
    (:func:`~usv_verify.claims.closed_loop.validate_thm1_input`) and an integrator
    (``method`` a scipy method, ``rtol``, ``atol`` in (0, 1e-3])."""
    validate_thm1_input(w["input"])
    integ = require(w, "integrator", dict)
    unknown = sorted(set(integ) - {"method", "rtol", "atol"})
    if unknown:
        raise WitnessError(f"witness.integrator.{unknown[0]}", "is not an integrator setting (method, rtol, atol)")
    method = require(integ, "method", str, where="witness.integrator")
    if method not in _METHODS:
        raise WitnessError("witness.integrator.method", f"must be one of {', '.join(_METHODS)}, got {method!r}")
    for key in ("rtol", "atol"):
        in_range(number(integ, key, where="witness.integrator"), 0.0, 1e-3, f"witness.integrator.{key}",
                 lo_open=True)


@claim(group="theorem1", cost="expensive", id=CLAIM_ID, source="Theorem 1, Remark 6 (continuous time); I-19, I-36",
       statement="the continuous-time closed loop (the theorem's object) stays inside the barrier on the cases "
                 "where the 2.5 ms sampled implementation breaches it (autonomy mode, the thm1.autonomy domain; "
                 "up to 8 of its sampled breaches integrated with DOP853, the controller inside the right-hand side)",
       method=Method.SIMULATION, expected=Verdict.NOT_REFUTED, reading=("I-19", "I-36"),
       replay=replay_thm1_continuous, validate=validate_continuous_witness, witness_shape=CONTINUOUS_SHAPE)
def check_thm1_continuous(ctx) -> CheckResult:
    return thm1_continuous(ctx.budget, claim_id=ctx.claim_id)

