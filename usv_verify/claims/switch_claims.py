"""Theorem 3.3 and eq. 46-48 as claims: the switch is transparent in R_s, latches in R_h, and switches
finitely often.

* ``thm3.transparency`` -- in R_s (every group safe) the blended input is the human's exactly
  (eq. 46-48, property-based over the switch's states);
* ``eq48.latch`` -- in R_h the switch keeps its previous value ``k(t-)``;
* ``thm3.transparency.closed-loop`` -- the same along closed-loop runs of the paper's scenarios;
* ``thm3.switching`` -- the hysteresis band keeps the switch from chattering: handovers stay few and
  their shortest dwell does not shrink when the controller period is halved (``SWITCH_HALVINGS``).

Invariance of P_a under this switch (Theorem 3.1) is :mod:`usv_verify.claims.invariance_claims`.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from usv_verify.model.shared import BlendLaw, blend, classify, update_switch
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.sim.simulator import Mode, SimOptions, simulate
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .registry import Method, claim
from .runner import PropertyFailed, predicate_replay, property_check
from .witness import WitnessError, in_range, require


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
