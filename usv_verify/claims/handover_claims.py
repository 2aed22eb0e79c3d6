"""Theorem 3's hand-over step as claims: the autonomy after a hand-over, its effort, and how long it holds.

Theorem 3's argument is that the switch hands the vessel to the autonomy near a face and the autonomy
keeps it in P_a. Three families, on every scenario (:func:`handover_claims`; the shipped scenarios are
registered with the set's name, ``<family>/<set>``, like ``thm3.invariance/<set>``; a scenario file's
claims use its name):

* ``thm3.autonomy-after-handover/<set>`` -- from every hand-over state that the shared-mode trajectories
  reach (the scenario's own case and a sample of the invariance search's human inputs), with the full
  controller state, and from perturbations of each, the switch held on the autonomy (k = 0) for
  ``hold`` s (>= 5 s) or until the vessel is back in R_s and settled on its reference: the vessel stays
  in P_a in the sampled loop (every plant step) and in continuous time (``solve_ivp`` of the continuous
  controller, for a budgeted subset). Falsified with a replayable witness -- the hand-over state with
  its controller state -- when a hold leaves P_a or breaks the autonomy's loop (barrier breached,
  diverged) and that survives the halved plant step or the continuous-time integration;
* ``thm3.handover-effort/<set>`` -- the commanded tau at and after the hand-overs stays within the
  scenario's actuator limits (CyberShip II's 2 N, 1.5 N, 1.5 N m when the file gives none); the
  distribution over hand-overs (quantiles), not only the worst case;
* ``thm3.dwell/<set>`` -- once engaged, the autonomy holds control for a time bounded away from 0 as the
  controller period shrinks: the distribution of hold durations (shortest, median, quantiles) at a ladder
  of controller periods, tied to ``thm3.switching`` (which counts the switches).

Readings beyond the paper (:mod:`usv_verify.model.handover_readings`, each labelled "not the paper's")
run through the first two families as ``thm3.autonomy-after-handover.<reading>/<set>`` and
``thm3.handover-effort.<reading>/<set>``, from the same hand-over states and perturbations, so the report
shows side by side whether each removes the exit. Budget: :func:`usv_verify.analyses.handover.budget.handover_budget`
(``handover_*`` fields of the profile where present). Ledger I-50 .. I-54.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usv_verify.analyses import handover as H
from usv_verify.analyses.adversaries import PiecewiseFamily, PolicyFamily, family_from_json
from usv_verify.model.handover_readings import PAPER_HANDOVER, READINGS, HandoverReading, shrunken_nearest_point
from usv_verify.scenarios.shipped import PAPER_SCENARIOS, Scenario
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .context import as_context
from .registry import Claim, Method, defer
from .runner import jsonable
from .witness import WitnessError, WitnessShape, in_range, number, require, vector

#: horizon of the hand-over studies' collecting searches (s; at most the scenario's own)
HANDOVER_HORIZON = 15.0

__all__ = ["handover_claims", "FAMILY_AFTER", "FAMILY_EFFORT", "FAMILY_DWELL", "CHATTER_PERIODS",
           "analysis_for", "HANDOVER_SHAPE", "DWELL_SHAPE"]

FAMILY_AFTER = "thm3.autonomy-after-handover"
FAMILY_EFFORT = "thm3.handover-effort"
FAMILY_DWELL = "thm3.dwell"
#: a hold of at most this many controller periods at every rung of the ladder is a hand-back that shrinks
#: with the period (no dwell time bounded away from 0)
CHATTER_PERIODS = 3
#: per-hand-over entries listed in the evidence (all are counted)
MAX_LISTED = 64
#: exiting holds whose confirmation (halved step, continuous time) is tried before the verdict says inconclusive
MAX_CONFIRM = 3

HANDOVER_SHAPE = WitnessShape.of({"claim_id", "reading", "handover", "simulation", "loop", "recorded"},
                                 {"scenario", "seed", "replay", "scenario_file", "limits"})
DWELL_SHAPE = WitnessShape.of({"claim_id", "case", "ladder", "recorded"}, {"scenario", "seed", "replay",
                                                                            "scenario_file"})


def search_families(horizon: float) -> tuple:
    """The two adversaries whose hand-overs the studies collect: the closed-loop policy human and
    40-segment levers, over ``horizon`` (s)."""
    return (PolicyFamily(horizon=horizon), PiecewiseFamily(horizon=horizon))


# -- the shared analysis of one scenario -------------------------------------------------------------------

@dataclass
class _ReadingRun:
    design: object
    cstates: list
    targets: object
    outcomes: list
    continuous: dict = field(default_factory=dict)
    seconds: float = 0.0
    cpu: float = 0.0


class _Analysis:
    """The hand-over states of one scenario, their perturbations, and the holds under each reading
    (computed on first use; the claims of one scenario share them)."""

    def __init__(self, sc: Scenario, hb: H.HandoverBudget):
        import time
        self._time, self._cpu = time.perf_counter, time.process_time
        self.sc, self.hb = sc, hb
        t0, c0 = self._time(), self._cpu()
        self.camp = H.collect_handovers(sc, search_families(min(HANDOVER_HORIZON, float(sc.t_final))), hb.samples, hb.seed)
        self.selected = H.select_states(self.camp, hb.states)
        self.perturbed, self.pert_dist = H.perturb(sc, self.selected, hb.perturbations, hb.seed)
        self.rows = self.selected + self.perturbed
        self.limits, self.limits_source = H.actuator_limits(sc)
        self.seconds, self.cpu = self._time() - t0, self._cpu() - c0
        self._runs: dict[str, _ReadingRun] = {}
        self._dwell = None

    @property
    def n_sel(self) -> int:
        return len(self.selected)

    def distribution(self) -> str:
        return (f"{self.n_sel} hand-over states (of {self.camp.n_handovers} engagements; the own case's first, then "
                f"round-robin over the trajectories) from {len(self.camp.trajectories)} shared-mode trajectories: "
                f"{self.camp.distribution}; plus perturbations: {self.pert_dist}")

    def run(self, reading: HandoverReading) -> _ReadingRun:
        if reading.name not in self._runs:
            t0, c0 = self._time(), self._cpu()
            design, cst, tg = H.engage_under(self.sc, reading, self.rows, self.limits)
            outs, _ = H.hold_sampled(self.sc, reading, self.rows, cst, tg, self.hb.hold, design=design)
            self._runs[reading.name] = _ReadingRun(design, cst, tg, outs, seconds=self._time() - t0,
                                                   cpu=self._cpu() - c0)
        return self._runs[reading.name]

    def continuous(self, reading: HandoverReading, i: int) -> H.ContinuousOutcome:
        rr = self.run(reading)
        if i not in rr.continuous:
            t0, c0 = self._time(), self._cpu()
            tg = None if rr.targets is None else rr.targets[i]
            rr.continuous[i] = H.hold_continuous(self.sc, reading, self.rows[i], rr.cstates[i], tg, self.hb.hold,
                                                 design=rr.design)
            rr.seconds += self._time() - t0
            rr.cpu += self._cpu() - c0
        return rr.continuous[i]

    def halved(self, reading: HandoverReading, i: int) -> H.HoldOutcome:
        rr = self.run(reading)
        tg = None if rr.targets is None else rr.targets[i:i + 1]
        return H.hold_sampled(self.sc, reading, [self.rows[i]], [rr.cstates[i]], tg, self.hb.hold, refine=2,
                              design=rr.design)[0][0]

    def dwell(self) -> list[dict]:
        if self._dwell is None:
            self._dwell = H.dwell_ladder(self.sc, self.camp, self.hb.ladder)
        return self._dwell


def analysis_for(sc: Scenario, run) -> _Analysis:
    """The analysis of ``sc`` at the budget of the run context ``run`` (or a budget, for a fresh context),
    memoised there by the scenario's value and the hand-over budget, one scenario kept at a time: the
    hand-over claims of one set share it (their ``share:handover/<set>`` tag keeps them in one process)."""
    ctx = as_context(run)
    hb = H.handover_budget(ctx.budget)
    return ctx.cached("handover", (sc, hb), lambda: _Analysis(sc, hb), keep=1)


# -- evidence ------------------------------------------------------------------------------------------------

def _widths(sc: Scenario, cstate: dict) -> list[float]:
    env = sc.controller.env_eta
    return (np.asarray(cstate["psi0_eta"]) + env.psi_inf).tolist()


def _entry(an: _Analysis, rr: _ReadingRun, i: int) -> dict:
    s, o = an.rows[i], rr.outcomes[i]
    lim = an.limits
    d = {"source": s.source, "index": s.index, "perturbation": s.perturbation, "t": s.t, "eta": s.eta.tolist(),
         "V": s.V.tolist(), "margin_at_handover": float(an.sc.polytope.signed_margin(s.eta[None])[0]),
         "restarted_widths": _widths(an.sc, rr.cstates[i]), "exits": o.exits, "exit_time": o.exit_time,
         "depth": o.depth, "exit_face": o.exit_face, "min_margin": o.min_margin, "closest_face": o.face_min,
         "peak_speed": o.peak_speed, "peak_tau": o.peak_tau, "tau_at_handover": o.tau_at_handover,
         "peak_tau_over_limits": (np.asarray(o.peak_tau) / lim).tolist(), "status": o.status,
         "recovered_at": o.recovered_at}
    if rr.targets is not None:
        d["target"] = np.asarray(rr.targets[i]).tolist()
    if i in rr.continuous:
        d["continuous"] = rr.continuous[i].to_json()
    return d


def _counts(outs: list) -> dict:
    faces: dict[str, int] = {}
    for o in outs:
        if o.min_margin < 0:
            faces[o.exit_face or o.face_min] = faces.get(o.exit_face or o.face_min, 0) + 1
    return {"n": len(outs), "fail": sum(o.exits for o in outs), "left_P_a": sum(o.min_margin < 0 for o in outs),
            "loop_broke": sum(o.status != "ok" for o in outs),
            "max_depth": max((o.depth for o in outs), default=0.0), "exits_by_face": faces}


def _base_evidence(an: _Analysis, reading: HandoverReading, rr: _ReadingRun) -> dict:
    n = an.n_sel
    return {
        "scenario": an.sc.name, "reading": reading.to_json(), "hold": an.hb.hold, "dt": an.sc.dt,
        "control_period": an.sc.dt * an.sc.control_every, "limits": an.limits.tolist(),
        "limits_source": an.limits_source, "n_trajectories": len(an.camp.trajectories),
        "n_engagements": an.camp.n_handovers, "n_handover_states": n, "n_perturbations": len(an.perturbed),
        "handover_states": _counts(rr.outcomes[:n]), "perturbations": _counts(rr.outcomes[n:]),
        "trajectories": [t.to_json() for t in an.camp.trajectories[:MAX_LISTED]],
        "per_handover": [_entry(an, rr, i) for i in range(min(n, MAX_LISTED))],
        "continuous": {str(i): c.to_json() for i, c in rr.continuous.items()},
        "continuous_method": "solve_ivp DOP853 (rtol 1e-8, atol 1e-10) of the continuous controller (no hold; the "
                             "21-state loop of sim/continuous.py) from the hand-over state, exit located by an event, "
                             f"margin checked on a {H.GRID_DT * 1e3:g} ms grid and the solver's steps",
        "budget": {"samples": an.hb.samples, "states": an.hb.states, "perturbations": an.hb.perturbations,
                   "continuous": an.hb.continuous, "hold": an.hb.hold},
        "seconds": round(an.seconds + rr.seconds, 2), "cpu_seconds": round(an.cpu + rr.cpu, 2),
    }


def _describe(an: _Analysis, rr: _ReadingRun, i: int) -> str:
    s, o = an.rows[i], rr.outcomes[i]
    m0 = float(an.sc.polytope.signed_margin(s.eta[None])[0])
    what = (f"leaves P_a through {o.exit_face} {o.exit_time:.3g} s later by up to {o.depth:.3g}"
            if o.min_margin < 0 else f"breaks the autonomy's loop ({o.message})")
    if o.min_margin < 0 and o.status != "ok":
        what += f", then {o.message}"
    pert = f", perturbation {s.perturbation}" if s.perturbation else ""
    w = ", ".join(f"{x:.3g}" for x in _widths(an.sc, rr.cstates[i]))
    return (f"the hand-over at t = {s.t:.4g} s ({s.source}{pert}), {m0 * 1e3:.3g} mm inside, moving at "
            f"{np.linalg.norm(s.V):.3g} m/s, envelope restarted to widths ({w}), {what}; peak speed "
            f"{o.peak_speed:.3g} m/s, peak |tau| ({', '.join(f'{x:.4g}' for x in o.peak_tau)}) against limits "
            f"({', '.join(f'{x:g}' for x in an.limits)})")


# -- witnesses -----------------------------------------------------------------------------------------------

def _witness(cid: str, an: _Analysis, reading: HandoverReading, rr: _ReadingRun, i: int, loop: str,
             recorded: dict, shipped: bool) -> dict:
    s = an.rows[i]
    ho = {"t": s.t, "eta": s.eta.tolist(), "V": s.V.tolist(), "eta_d": s.eta_d.tolist(),
          "controller": {k: np.asarray(v).tolist() for k, v in rr.cstates[i].items()},
          "target": None if rr.targets is None else np.asarray(rr.targets[i]).tolist(),
          "switch": {k: np.asarray(v).tolist() for k, v in s.switch.items()},
          "source": s.source, "index": s.index, "perturbation": s.perturbation}
    w = {"claim_id": cid, "reading": reading.to_json(), "handover": jsonable(ho),
         "simulation": {"dt": an.sc.dt, "control_every": an.sc.control_every, "hold": an.hb.hold}, "loop": loop,
         "recorded": jsonable(recorded), "limits": an.limits.tolist(), "seed": an.hb.seed,
         "replay": f"usv-verify replay WITNESS.json  # claim {cid}"}
    if shipped:
        w["scenario"] = an.sc.name
    return w


def _witness_state(sc: Scenario, w: dict) -> tuple[H.HandoverState, dict, object]:
    ho = w["handover"]
    cs = {k: np.asarray(ho["controller"][k], dtype=float) for k in H.CSTATE_FIELDS}
    st = H.HandoverState(t=float(ho["t"]), eta=np.asarray(ho["eta"], dtype=float), V=np.asarray(ho["V"], dtype=float),
                         eta_d=np.asarray(ho["eta_d"], dtype=float), eta_d_dot=np.zeros(3), before=cs, after=cs,
                         switch={}, source=str(ho.get("source", "witness")), index=int(ho.get("index", 0)),
                         perturbation=int(ho.get("perturbation", 0)))
    tg = None if ho.get("target") is None else np.asarray(ho["target"], dtype=float)
    return st, cs, tg


def _replay_hold(sc: Scenario, reading: HandoverReading, w: dict):
    """Re-run the witness's hold in its loop: ``(exits, outcome)``."""
    st, cs, tg = _witness_state(sc, w)
    loop = w["loop"]
    if loop == "continuous":
        o = H.hold_continuous(sc, reading, st, cs, tg, float(w["simulation"]["hold"]))
        return o.exits, o
    refine = 2 if loop == "sampled-halved" else 1
    o = H.hold_sampled(sc, reading, [st], [cs], None if tg is None else tg[None], float(w["simulation"]["hold"]),
                       refine=refine)[0][0]
    return o.exits, o


def _make_replay(sc: Scenario, reading: HandoverReading, kind: str):
    def replay(w: dict) -> CheckResult:
        cid = w["claim_id"]
        exits, o = _replay_hold(sc, reading, w)
        rec = w["recorded"]
        if kind == "effort":
            ratio = float(np.max(np.asarray(o.peak_tau) / np.asarray(w["limits"], dtype=float)))
            same = math.isclose(ratio, float(rec["peak_tau_over_limit"]), rel_tol=1e-9, abs_tol=1e-12)
            ok = ratio > 1.0
            text = f"peak |tau| / limit = {ratio:.6g} (recorded {rec['peak_tau_over_limit']:.6g})"
        else:
            same = math.isclose(o.min_margin, float(rec["min_margin"]), rel_tol=1e-9, abs_tol=1e-12) and \
                o.status == rec["status"]
            ok = exits
            text = f"min margin {o.min_margin:.6g} (recorded {rec['min_margin']:.6g}), status {o.status}"
        if ok and same:
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, witness=w,
                               summary=f"replayed ({w['loop']}): {text}")
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED if not ok else Verdict.ERROR,
                           strength=Strength.SAMPLED, evidence={"n_cases": 1, "distribution": "the one witness"},
                           summary=f"replay does not reproduce the witness ({w['loop']}): {text}")
    return replay


def _make_validate(sc: Scenario, reading: HandoverReading, shipped: bool):
    """The witness's premise: its reading and simulation settings are the claim's, and its hand-over state
    is one the autonomy can take over: inside P_a, a controller state engaged at that instant (clock origin
    t, bumpless filter alpha_c = V, the reading's restart widths, kappa_hat >= 0) satisfying Remark 6."""
    design = sc.controller

    def validate(w: dict) -> None:
        rd = require(w, "reading", dict)
        if require(rd, "name", str, where="witness.reading") != reading.name:
            raise WitnessError("witness.reading.name", f"must be {reading.name!r}, got {rd['name']!r}")
        simd = require(w, "simulation", dict)
        for key, want in (("dt", sc.dt), ("control_every", sc.control_every)):
            if require(simd, key, (int, float), where="witness.simulation") != want:
                raise WitnessError(f"witness.simulation.{key}", f"must be the scenario's {want!r}")
        in_range(number(simd, "hold", where="witness.simulation"), 5.0, 1e4, "witness.simulation.hold")
        if require(w, "loop", str) not in ("sampled", "sampled-halved", "continuous"):
            raise WitnessError("witness.loop", "must be 'sampled', 'sampled-halved' or 'continuous'")
        if shipped and w.get("scenario") != sc.name:
            raise WitnessError("witness.scenario", f"must be {sc.name!r}")
        ho = require(w, "handover", dict)
        t = in_range(number(ho, "t", where="witness.handover"), 0.0, float(sc.t_final), "witness.handover.t")
        eta = np.asarray(vector(ho, "eta", 3, where="witness.handover"))
        V = np.asarray(vector(ho, "V", 3, where="witness.handover"))
        if not sc.polytope.signed_margin(eta[None])[0] > 0:
            raise WitnessError("witness.handover.eta", "must lie inside P_a (a hand-over happens before an exit)")
        _validate_controller(sc, reading, design, ho, t, eta, V)
    return validate


def _validate_controller(sc, reading, design, ho, t, eta, V) -> None:
    c = require(ho, "controller", dict, where="witness.handover")
    shapes = {"alpha_c": (3,), "kappa_hat": (3,), "Mhat": (3, 3), "t0": (), "psi0_eta": (3,), "psi0_V": (3,)}
    cs = {}
    for k, shp in shapes.items():
        arr = np.asarray(require(c, k, (list, int, float), where="witness.handover.controller"), dtype=float)
        if arr.shape != shp or not np.all(np.isfinite(arr)):
            raise WitnessError(f"witness.handover.controller.{k}", f"must be finite with shape {shp}")
        cs[k] = arr
    if cs["t0"] != t:
        raise WitnessError("witness.handover.controller.t0", f"must be the hand-over time {t!r} (restarted clock)")
    if not np.allclose(cs["alpha_c"], V, rtol=0, atol=1e-12):
        raise WitnessError("witness.handover.controller.alpha_c", "must equal V (bumpless engagement)")
    if np.any(cs["kappa_hat"] < 0):
        raise WitnessError("witness.handover.controller.kappa_hat", "must be >= 0 (Proposition 1)")
    if reading.target_shrink is not None:
        want, _ = shrunken_nearest_point(sc.polytope, eta[None], reading.target_shrink * sc.switch.b2)
        got = np.asarray(vector(ho, "target", 3, where="witness.handover"))
        if not np.allclose(got, want[0], rtol=0, atol=1e-9):
            raise WitnessError("witness.handover.target", f"must be the nearest point of the shrunken set {want[0].tolist()}")
        eta_d, eta_d_dot = want, np.zeros((1, 3))
    else:
        eta_d, eta_d_dot = sc.reference.evaluate(t)
    width = H.restart_widths_for(reading, design, eta[None], eta_d)[0]
    if not np.allclose(cs["psi0_eta"] + design.env_eta.psi_inf, width, rtol=1e-9, atol=1e-12):
        raise WitnessError("witness.handover.controller.psi0_eta", f"must give the reading's restart widths {width.tolist()}")
    if not np.allclose(cs["psi0_V"], design.env_V.psi0, rtol=1e-12, atol=0):
        raise WitnessError("witness.handover.controller.psi0_V", f"must be the design's {design.env_V.psi0!r}")
    state = H.stack_states([cs])
    out = design.output(t, eta[None], V[None], eta_d, eta_d_dot, state)
    if not bool(out.valid[0]):
        raise WitnessError("witness.handover.eta", "the autonomy's precondition fails there (Remark 6: |z| >= k)")


# -- thm3.autonomy-after-handover ----------------------------------------------------------------------------

def _where(sc: Scenario) -> str:
    return sc.polytope.name or sc.name


def _continuous_order(outs: list, n: int) -> list[int]:
    """Unperturbed holds to integrate in continuous time: those that fail first (deepest first), then the
    closest approaches."""
    fail = sorted((i for i in range(n) if outs[i].exits), key=lambda i: -outs[i].depth)
    rest = sorted((i for i in range(n) if not outs[i].exits), key=lambda i: outs[i].min_margin)
    return fail + rest


def _decisive_order(an: _Analysis, outs: list) -> list[int]:
    """Failing holds in the order their confirmation is tried: unperturbed before perturbed, set exits
    before broken loops, the own case first, deeper first."""
    fail = [i for i, o in enumerate(outs) if o.exits]
    return sorted(fail, key=lambda i: (an.rows[i].perturbation > 0, outs[i].min_margin >= 0,
                                       an.rows[i].source != "own-case", -outs[i].depth, an.rows[i].t))


def after_verdict(cid: str, sc: Scenario, reading: HandoverReading, run, shipped: bool) -> CheckResult:
    an = analysis_for(sc, run)
    where = f"{_where(sc)}, {'the paper' if reading.paper else 'reading ' + reading.name + ' (not the paper' + chr(39) + 's)'}"
    if not an.selected:
        return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED,
                           evidence={"n_trajectories": len(an.camp.trajectories), "distribution": an.distribution()},
                           summary=f"{where}: no hand-over in {len(an.camp.trajectories)} shared-mode trajectories "
                                   f"(the switch never engaged the autonomy): nothing to check")
    rr = an.run(reading)
    outs, n = rr.outcomes, an.n_sel
    for i in _continuous_order(outs, n)[: an.hb.continuous]:
        an.continuous(reading, i)
    ev = _base_evidence(an, reading, rr)
    counts = ev["handover_states"]
    head = (f"{where}: {counts['fail']} of {n} hand-over states ({len(an.camp.trajectories)} trajectories, "
            f"{an.camp.n_handovers} engagements) and {ev['perturbations']['fail']} of {len(an.perturbed)} perturbations "
            f"fail under the autonomy alone ({counts['left_P_a']} + {ev['perturbations']['left_P_a']} leave P_a, "
            f"{counts['loop_broke']} + {ev['perturbations']['loop_broke']} break its loop)")
    tried = []
    for i in _decisive_order(an, outs)[:MAX_CONFIRM]:
        half = an.halved(reading, i)
        cont = an.continuous(reading, i)
        tried.append({"row": i, "halved_step": half.to_json(), "continuous": cont.to_json()})
        if half.exits or cont.exits:
            o = outs[i]
            ev.update(decisive=_entry(an, rr, i), confirmation=tried, continuous={str(k): c.to_json() for k, c in
                                                                                  rr.continuous.items()})
            rec = {"min_margin": o.min_margin, "status": o.status, "exit_time": o.exit_time, "exit_face": o.exit_face,
                   "peak_speed": o.peak_speed, "peak_tau": o.peak_tau}
            w = _witness(cid, an, reading, rr, i, "sampled", rec, shipped)
            conf = (f"halved step: {'exits' if half.exits else 'inside'} (margin {half.min_margin:.3g}); continuous "
                    f"time: {cont.status}, margin {cont.min_margin:.3g}"
                    + (f", leaves through {cont.exit_face} {cont.exit_time:.3g} s after" if cont.exit_time else ""))
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, evidence=ev,
                               witness=w, summary=f"{head}; e.g. {_describe(an, rr, i)}; {conf}")
    if tried:
        ev["confirmation"] = tried
        return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=ev,
                           summary=f"{head}, but none of the {len(tried)} tried survives the halved plant step or "
                                   f"continuous time: an integration artefact?")
    return _no_sampled_exit(cid, an, reading, rr, ev, where, shipped)


def _no_sampled_exit(cid, an, reading, rr, ev, where, shipped) -> CheckResult:
    outs, n = rr.outcomes, an.n_sel
    cont_fail = [i for i, c in rr.continuous.items() if c.exits]
    if cont_fail:
        i = cont_fail[0]
        c = rr.continuous[i]
        rec = {"min_margin": c.min_margin, "status": c.status, "exit_time": c.exit_time, "exit_face": c.exit_face,
               "peak_speed": c.peak_speed, "peak_tau": outs[i].peak_tau}
        return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, evidence=ev,
                           witness=_witness(cid, an, reading, rr, i, "continuous", rec, shipped),
                           summary=f"{where}: no sampled hold fails, but in continuous time the hold from "
                                   f"t = {an.rows[i].t:.4g} s ({an.rows[i].source}) {c.message} (margin {c.min_margin:.3g})")
    unresolved = [i for i, o in enumerate(outs) if o.min_margin <= o.slack_at_min
                  and not (i in rr.continuous and rr.continuous[i].status == "ok")]
    closest = min(range(len(outs)), key=lambda i: outs[i].min_margin)
    if unresolved:
        ev["unresolved"] = unresolved[:MAX_LISTED]
        return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=ev,
                           summary=f"{where}: no hold leaves P_a in the sampled loop, but {len(unresolved)} come closer "
                                   f"than the motion between two plant steps and were not integrated in continuous "
                                   f"time (closest {outs[closest].min_margin * 1e3:.3g} mm)")
    ev.update(n_cases=len(outs), distribution=an.distribution())
    return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=ev,
                       summary=f"{where}: all {n} hand-over states ({len(an.camp.trajectories)} trajectories) and "
                               f"{len(an.perturbed)} perturbations ({an.hb.perturbations} each) stay in P_a under the "
                               f"autonomy alone for {an.hb.hold:g} s; closest {outs[closest].min_margin * 1e3:.3g} mm; "
                               f"{len(rr.continuous)} also in continuous time")


# -- thm3.handover-effort -------------------------------------------------------------------------------------

def effort_verdict(cid: str, sc: Scenario, reading: HandoverReading, run, shipped: bool) -> CheckResult:
    an = analysis_for(sc, run)
    where = f"{_where(sc)}, {'the paper' if reading.paper else 'reading ' + reading.name}"
    if not an.selected:
        return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED,
                           evidence={"distribution": an.distribution()},
                           summary=f"{where}: no hand-over in {len(an.camp.trajectories)} trajectories: nothing to check")
    rr = an.run(reading)
    outs, n, lim = rr.outcomes, an.n_sel, an.limits
    peak = np.array([o.peak_tau for o in outs])
    at = np.array([o.tau_at_handover for o in outs])
    ratio = np.max(peak / lim, axis=1)
    ok = np.array([o.status == "ok" for o in outs])
    dofs = ("surge", "sway", "yaw")
    ev = {"scenario": sc.name, "reading": reading.to_json(), "limits": lim.tolist(), "limits_source": an.limits_source,
          "hold": an.hb.hold, "n_handover_states": n, "n_perturbations": len(an.perturbed),
          "peak_over_limit": H.quantiles(ratio[:n]), "peak_over_limit_loop_ok": H.quantiles(ratio[:n][ok[:n]]),
          "peak_over_limit_perturbed": H.quantiles(ratio[n:]),
          "peak_tau": {d: H.quantiles(peak[:n, j]) for j, d in enumerate(dofs)},
          "tau_at_handover": {d: H.quantiles(at[:n, j]) for j, d in enumerate(dofs)},
          "over_limits": int(np.sum(ratio[:n] > 1.0)), "over_limits_perturbed": int(np.sum(ratio[n:] > 1.0)),
          "per_handover": [{"source": an.rows[i].source, "t": an.rows[i].t, "peak_tau": outs[i].peak_tau,
                            "tau_at_handover": outs[i].tau_at_handover, "peak_over_limit": float(ratio[i]),
                            "status": outs[i].status} for i in range(min(n, MAX_LISTED))],
          "seconds": round(an.seconds + rr.seconds, 2)}
    over = [i for i in range(len(outs)) if ratio[i] > 1.0]
    if over:
        i = min(over, key=lambda i: (an.rows[i].perturbation > 0, not ok[i], an.rows[i].source != "own-case", an.rows[i].t))
        q = ev["peak_over_limit"] or {}
        rec = {"peak_tau_over_limit": float(ratio[i]), "peak_tau": outs[i].peak_tau, "min_margin": outs[i].min_margin,
               "status": outs[i].status}
        return CheckResult(
            claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, evidence=ev,
            witness=_witness(cid, an, reading, rr, i, "sampled", rec, shipped),
            summary=(f"{where}: peak commanded |tau| exceeds the limits ({', '.join(f'{x:g}' for x in lim)}) at "
                     f"{ev['over_limits']} of {n} hand-overs and {ev['over_limits_perturbed']} of {len(an.perturbed)} "
                     f"perturbations; peak |tau|/limit over hand-overs: min {q.get('min', float('nan')):.3g}, median "
                     f"{q.get('median', float('nan')):.3g}, q90 {q.get('q90', float('nan')):.3g}, max "
                     f"{q.get('max', float('nan')):.3g}; e.g. t = {an.rows[i].t:.4g} s ({an.rows[i].source}): "
                     f"({', '.join(f'{x:.4g}' for x in outs[i].peak_tau)}) N, N, N m"))
    ev.update(n_cases=len(outs), distribution=an.distribution())
    return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=ev,
                       summary=f"{where}: peak |tau| within the limits at all {n} hand-overs and {len(an.perturbed)} "
                               f"perturbations (largest {float(ratio.max()):.3g} of the limit)")


# -- thm3.dwell ----------------------------------------------------------------------------------------------

def _case_doc(an: _Analysis, label: str):
    if label == "own-case":
        return "own-case"
    tr = next(t for t in an.camp.trajectories if t.label == label)
    fam = next(f for f in search_families(min(HANDOVER_HORIZON, float(an.sc.t_final))) if f.name == tr.family)
    return {"family": fam.to_json(), "x": tr.x}


def _case_problem(sc: Scenario, doc):
    if doc == "own-case":
        return sc.problem(names=("own-case",)), float(sc.t_final)
    fam = family_from_json(doc["family"])
    cases = fam.decode(sc, np.asarray(doc["x"], dtype=float)[None])
    prob = sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick, names=("case",))
    return prob, min(float(fam.horizon), float(sc.t_final))


def _slope(xs, ys) -> float | None:
    """The log-log slope between the first and last rung (None without two positive values)."""
    if len(xs) < 2 or not (ys[0] and ys[-1]) or ys[0] <= 0 or ys[-1] <= 0:
        return None
    return math.log(ys[-1] / ys[0]) / math.log(xs[-1] / xs[0])


def dwell_verdict(cid: str, sc: Scenario, run, shipped: bool) -> CheckResult:
    an = analysis_for(sc, run)
    rungs = an.dwell()
    table = []
    for r in rungs:
        q = H.quantiles(r["holds"])
        h = r["control_period"]
        table.append({"factor": r["factor"], "control_period": h, "engagements": r["engagements"],
                      "complete_holds": len(r["holds"]), "censored": len(r["censored"]), "holds": q,
                      "min_in_periods": None if q is None else q["min"] / h,
                      "median_in_periods": None if q is None else q["median"] / h, "engine": r["engine"],
                      "seconds": r["seconds"]})
    numpy_holds = sorted(d for t in an.camp.trajectories for (_a, d, c) in t.holds if not c)
    first = sorted(rungs[0]["holds"])
    agree = len(numpy_holds) == len(first) and bool(np.allclose(numpy_holds, first, rtol=0, atol=1e-9))
    hs = [row["control_period"] for row in table]
    ev = {"scenario": sc.name, "ladder": table, "n_trajectories": len(an.camp.trajectories),
          "slope_min_vs_period": _slope(hs, [row["holds"]["min"] if row["holds"] else None for row in table]),
          "slope_median_vs_period": _slope(hs, [row["holds"]["median"] if row["holds"] else None for row in table]),
          "numpy_campaign_agrees_at_h": agree, "chatter_periods": CHATTER_PERIODS,
          "switching_claim": "thm3.switching counts the switches of the four paper cases and finds the count growing "
                             "as the period halves; this claim times each autonomy hold: a shortest hold of a few "
                             "periods at every rung is the same chattering seen from the autonomy's side"}
    where = _where(sc)
    if any(row["complete_holds"] < 1 for row in table):
        return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.SAMPLED, evidence=ev,
                           summary=f"{where}: too few complete autonomy holds at some rung of the ladder "
                                   f"({[row['complete_holds'] for row in table]}) to time the dwell")
    if not agree:
        return CheckResult(claim_id=cid, verdict=Verdict.ERROR, strength=Strength.SAMPLED, evidence=ev,
                           summary=f"{where}: the hold durations at h differ between the numpy campaign "
                                   f"({len(numpy_holds)}) and the series of the {rungs[0]['engine']} engine ({len(first)})")
    short = all(row["holds"]["min"] <= CHATTER_PERIODS * row["control_period"] * (1 + 1e-9) for row in table)
    desc = "; ".join(f"h = {row['control_period'] * 1e3:.4g} ms: min {row['holds']['min'] * 1e3:.4g} ms "
                     f"({row['min_in_periods']:.3g} h), median {row['holds']['median'] * 1e3:.4g} ms "
                     f"({row['median_in_periods']:.3g} h), n {row['complete_holds']}" for row in table)
    if short:
        entries = []
        for r in rungs:
            lab, dmin = min(((lab, min(d)) for lab, (d, _c) in r["per_case"].items() if d), key=lambda x: x[1])
            entries.append({"factor": r["factor"], "case": _case_doc(an, lab), "label": lab, "min_hold": dmin})
        w = {"claim_id": cid, "case": "per rung", "ladder": jsonable(entries),
             "recorded": {"min_holds": [e["min_hold"] for e in entries]}, "seed": an.hb.seed,
             "replay": f"usv-verify replay WITNESS.json  # claim {cid}"}
        if shipped:
            w["scenario"] = sc.name
        return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED, evidence=ev, witness=w,
                           summary=f"{where}: the autonomy's shortest hold is at most {CHATTER_PERIODS} controller "
                                   f"periods at every rung ({desc}; log-log slope of the minimum "
                                   f"{ev['slope_min_vs_period']:.3g}): the hand-back follows the engagement within a few "
                                   f"periods, whatever the period (no dwell time; cf. thm3.switching)")
    ev.update(n_cases=sum(row["complete_holds"] for row in table),
              distribution=f"the autonomy holds of {an.distribution()}, at controller periods h/{list(an.hb.ladder)}")
    return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED, evidence=ev,
                       summary=f"{where}: the shortest autonomy hold stays above {CHATTER_PERIODS} periods at some "
                               f"rung ({desc})")


def _dwell_replay(sc: Scenario):
    def replay(w: dict) -> CheckResult:
        got = []
        for e in w["ladder"]:
            prob, horizon = _case_problem(sc, e["case"])
            _engine, rows = H.case_holds(sc, prob, horizon, int(e["factor"]))
            d = rows[0][0]
            got.append(min(d) if d else math.inf)
        periods = [sc.dt / int(e["factor"]) * sc.control_every for e in w["ladder"]]
        same = all(math.isclose(g, r, rel_tol=0, abs_tol=1e-9) for g, r in zip(got, w["recorded"]["min_holds"]))
        short = all(g <= CHATTER_PERIODS * h * (1 + 1e-9) for g, h in zip(got, periods))
        text = ", ".join(f"h/{e['factor']}: {g * 1e3:.4g} ms" for e, g in zip(w["ladder"], got))
        if same and short:
            return CheckResult(claim_id=w["claim_id"], verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED,
                               witness=w, summary=f"replayed: shortest holds {text}")
        return CheckResult(claim_id=w["claim_id"], verdict=Verdict.NOT_REFUTED if not short else Verdict.ERROR,
                           strength=Strength.SAMPLED, evidence={"n_cases": len(got), "distribution": "the witness's cases"},
                           summary=f"replay does not reproduce the witness: shortest holds {text}")
    return replay


def _dwell_validate(sc: Scenario, shipped: bool):
    fams = [f.to_json() for f in search_families(min(HANDOVER_HORIZON, float(sc.t_final)))]

    def validate(w: dict) -> None:
        if shipped and w.get("scenario") != sc.name:
            raise WitnessError("witness.scenario", f"must be {sc.name!r}")
        lad = require(w, "ladder", list)
        rec = vector(require(w, "recorded", dict), "min_holds", len(lad), where="witness.recorded")
        if not lad:
            raise WitnessError("witness.ladder", "must list at least one rung")
        for k, e in enumerate(lad):
            where = f"witness.ladder[{k}]"
            f = require(e, "factor", int, where=where)
            if f < 1 or f > 1000:
                raise WitnessError(f"{where}.factor", f"must be an integer in [1, 1000], got {f}")
            case = require(e, "case", (str, dict), where=where)
            if isinstance(case, str):
                if case != "own-case":
                    raise WitnessError(f"{where}.case", "must be 'own-case' or a family case")
                continue
            if require(case, "family", dict, where=f"{where}.case") not in fams:
                raise WitnessError(f"{where}.case.family", f"must be one of the search's families {fams}")
            fam = family_from_json(case["family"])
            for j, u in enumerate(vector(case, "x", fam.dimension, where=f"{where}.case")):
                in_range(u, -1.0, 1.0, f"{where}.case.x[{j}]")
            if rec[k] < 0:
                raise WitnessError(f"witness.recorded.min_holds[{k}]", "must be >= 0")
    return validate


# -- the claims of a scenario, and the shipped ones ------------------------------------------------------------

#: measured verdicts of the shipped scenarios at the ci profile (``usv-verify claims --only thm3.autonomy-after-handover
#: --profile ci`` and the same for the other two families; docs/interpretations.md I-50 .. I-54); anything not
#: listed is expected to hold (what Theorem 3 claims). Not gated: the smaller profiles hold fewer states.
EXPECTED: dict[tuple[str, str, str], Verdict] = {
    **{(FAMILY_AFTER, r, s): Verdict.FALSIFIED for r in ("paper", "capped-envelope", "saturated-antiwindup")
       for s in ("P_a1", "P_a2", "P_a3", "P_a4")},
    # nearest-shrunken: no set exit on P_a1 but barrier breaches of the sampled autonomy (they persist with
    # the plant step halved), a 0.4 um exit on P_a3 (inside in continuous time); nothing on P_a2, P_a4
    (FAMILY_AFTER, "nearest-shrunken", "P_a1"): Verdict.FALSIFIED, (FAMILY_AFTER, "nearest-shrunken", "P_a3"):
        Verdict.FALSIFIED,
    **{(FAMILY_EFFORT, r, s): Verdict.FALSIFIED for r in ("paper", "nearest-shrunken", "capped-envelope")
       for s in ("P_a1", "P_a2", "P_a3", "P_a4")},
    **{(FAMILY_DWELL, "paper", s): Verdict.FALSIFIED for s in ("P_a1", "P_a2", "P_a3", "P_a4")},
}


def _statement(family: str, sc: Scenario, reading: HandoverReading, hold: float = 5.0) -> str:
    where = _where(sc)
    tail = "" if reading.paper else f" -- under the reading {reading.name!r}, {reading.description} ({reading.label})"
    if family == FAMILY_AFTER:
        return (f"{where}: from every hand-over state the shared loop reaches (and perturbations of it), the autonomy "
                f"alone (k held at 0 for >= {hold:g} s, or until back in R_s and settled on its reference) keeps eta "
                f"in P_a, in the sampled loop and in continuous time{tail}")
    if family == FAMILY_EFFORT:
        return f"{where}: the commanded tau at and after every hand-over stays within the actuator limits{tail}"
    return (f"{where}: once engaged, the autonomy holds control for a time bounded away from 0 as the controller "
            f"period shrinks (more than {CHATTER_PERIODS} periods at some rung of the ladder)")


def _tags(family: str, where: str, reading: str) -> tuple[str, ...]:
    """A hand-over claim's tags: the claims of one set share its analysis (``share:handover/<set>``); all
    are expensive (15-20 s of CPU per set)."""
    return (f"family:{family}", "group:theorem3", "study:handover", f"set:{where}", f"reading:{reading}",
            "cost:expensive", f"share:handover/{where}")


def handover_claims(scenario: Scenario, key: str | None = None, readings=None) -> list[Claim]:
    """The hand-over claims of ``scenario`` (ids ``<family>[.<reading>]/<key>``, ``key`` the scenario's name by
    default); ``readings`` (default all of :data:`READINGS`) run beside the paper's. Not registered."""
    sc = scenario
    key = key or sc.name
    shipped = sc.name in PAPER_SCENARIOS and PAPER_SCENARIOS[sc.name] is sc
    where = _where(sc)
    rds = [PAPER_HANDOVER] + list(READINGS.values() if readings is None else readings)
    out = []
    for fam, verdict_fn, kind in ((FAMILY_AFTER, after_verdict, "after"), (FAMILY_EFFORT, effort_verdict, "effort")):
        for rd in rds:
            cid = f"{fam}/{key}" if rd.paper else f"{fam}.{rd.name}/{key}"

            def check(ctx, _rd=rd, _fn=verdict_fn):
                return _fn(ctx.claim_id, sc, _rd, ctx, shipped)

            exp = EXPECTED.get((fam, rd.name, where), Verdict.NOT_REFUTED) if shipped else Verdict.NOT_REFUTED
            src = "Theorem 3 (the hand-over step)" if rd.paper else "Theorem 3 (the hand-over step), beyond the paper"
            rdg = {"paper": ("I-21", "I-50", "I-54"), "nearest-shrunken": ("I-50", "I-51", "I-54"),
                   "capped-envelope": ("I-50", "I-52", "I-54"), "saturated-antiwindup": ("I-50", "I-53", "I-54")}
            out.append(Claim(id=cid, source=src, statement=_statement(fam, sc, rd), method=Method.SIMULATION,
                             check=check, expected=exp, reading=rdg.get(rd.name, ("I-50", "I-54")), gated=False,
                             replay=_make_replay(sc, rd, kind), tags=_tags(f"{fam}.{rd.name}" if not rd.paper
                                                                            else fam, where, rd.name),
                             validate=_make_validate(sc, rd, shipped),
                             context={"scenario": sc.name} if shipped else None, witness_shape=HANDOVER_SHAPE))
    cid = f"{FAMILY_DWELL}/{key}"
    out.append(Claim(id=cid, source="Theorem 3, eq. 47-48 (dwell of the autonomy)",
                     statement=_statement(FAMILY_DWELL, sc, PAPER_HANDOVER), method=Method.SIMULATION,
                     check=lambda ctx: dwell_verdict(ctx.claim_id, sc, ctx, shipped),
                     expected=EXPECTED.get((FAMILY_DWELL, "paper", where), Verdict.NOT_REFUTED) if shipped
                     else Verdict.NOT_REFUTED, reading=("I-27", "I-54"), gated=False, replay=_dwell_replay(sc),
                     tags=_tags(FAMILY_DWELL, where, "dwell"), validate=_dwell_validate(sc, shipped),
                     context={"scenario": sc.name} if shipped else None, witness_shape=DWELL_SHAPE))
    return out


def _shipped_claims() -> list[Claim]:
    """The hand-over claims of every shipped set (ids ``.../<set>``), built from the scenario files when the
    registry is first read (not at import)."""
    return [c for sc in PAPER_SCENARIOS.values() for c in handover_claims(sc, key=sc.polytope.name)]


defer(_shipped_claims)


# -- the figure's data ------------------------------------------------------------------------------------------

def failing_paths(sc: Scenario, run, reading: HandoverReading = PAPER_HANDOVER, max_paths: int = 8) -> dict:
    """The autonomy-only paths (eta at every control sample of the hold) from the failing unperturbed hand-over
    states of ``sc`` under ``reading`` (at most ``max_paths``: set exits first, deepest first), for
    :func:`usv_verify.output.handover_figures.handover_figure`."""
    an = analysis_for(sc, run)
    rr = an.run(reading)
    n = an.n_sel
    idx = sorted((i for i in range(n) if rr.outcomes[i].exits),
                 key=lambda i: (rr.outcomes[i].min_margin >= 0, -rr.outcomes[i].depth))[:max_paths]
    doc = {"scenario": sc.name, "set": _where(sc), "reading": reading.to_json(), "hold": an.hb.hold,
           "n_handover_states": n, "n_failing": sum(o.exits for o in rr.outcomes[:n]), "paths": []}
    if not idx:
        return doc
    tg = None if rr.targets is None else np.asarray(rr.targets)[idx]
    outs, paths = H.hold_sampled(sc, reading, [an.rows[i] for i in idx], [rr.cstates[i] for i in idx], tg,
                                 an.hb.hold, design=rr.design, keep_path=True)
    for k, i in enumerate(idx):
        s = an.rows[i]
        doc["paths"].append({"label": f"t = {s.t:.4g} s ({s.source})", "eta": paths[:, k, :], "handover": s.eta,
                             "outcome": outs[k].to_json(), "reference": None if tg is None else tg[k]})
    return doc
