"""Closed-loop claims: Theorem 1 in autonomy mode and the tracking errors of Fig. 5-6.

* ``thm1.autonomy`` (objectives (1)-(2), Theorem 1, Remark 6): random initial
  states that satisfy Remark 6 at both levels and random admissible references;
  the error must stay inside psi for all t, inside psi_T after T, and every
  signal must stay finite. One Hypothesis example is one batch of
  ``budget.sim_batch`` scenarios simulated together.
* ``fig5.*`` (section IV text on Fig. 5-6): the four paper scenarios in
  autonomy mode with the FTPPC, the classic PPC and the no-PPC stand-ins of
  :mod:`usv_verify.model.baselines`; deterministic, no Hypothesis.

Every check takes the design under test as a keyword argument (the registered
check uses the default), so the planted-fault tests inject broken or repaired
designs without touching the registry.

Why one file (about 890 lines): Theorem 1 and Fig. 5-6 are checked on the same closed-loop runs (the
autonomy-mode batches and their evidence records); the continuous-time re-run lives in
:mod:`usv_verify.claims.continuous_claims`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import Phase
from hypothesis import strategies as st

from usv_verify import scenarios as _scenarios
from usv_verify.model.baselines import BacksteppingDesign, classic_ppc_design
from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import PAPER_DESIGN, FilterInit, FtppcDesign, FtppcGains, tracking_error
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import Joystick
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import CYBERSHIP2, VesselParams, earth_to_body
from usv_verify.profiles import Budget
from usv_verify.model.reference import Reference
from usv_verify.sim.simulator import Mode, Problem, SimOptions, SimResult, Status, simulate
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .context import RunContext, as_context
from .registry import Method, claim
from .runner import PropertyFailed, jsonable, property_check
from .witness import PROPERTY_SHAPE, WitnessError, WitnessShape, in_range, number, require, vector

__all__ = [
    "THM1_T_FINAL", "FIG5_T_FINAL", "DT", "PPC_DESIGN", "NO_PPC_DESIGN",
    "thm1_autonomy", "fig5_ftppc", "fig5_ppc", "fig5_no_ppc", "fig5_ordering",
    "design_to_json", "design_from_json", "clear_fig5_cache",
]

#: horizons (s): both cover T = 9.18 s of the paper's envelope with ~6 s to spare
THM1_T_FINAL = 15.0
FIG5_T_FINAL = 15.0
#: plant step and controller period (s), the simulator's default (I-19)
DT = 0.0025

PPC_DESIGN = classic_ppc_design()
NO_PPC_DESIGN = BacksteppingDesign()

#: autonomy mode never reads the set; a box wide enough that margins stay positive
_FREE_SET = Polytope.box([-1e3, -1e3, -1e3], [1e3, 1e3, 1e3], name="unconstrained (autonomy mode)")
_NO_HUMAN = Joystick(kind="constant", level=(0.0, 0.0, 0.0))


# -- designs to and from witness JSON -----------------------------------------------------


def _env_to_json(env) -> dict:
    if isinstance(env, FixedTimeEnvelope):
        return {"type": "FixedTimeEnvelope", "psi0": env.psi0, "psi_inf": env.psi_inf, "lam": env.lam,
                "p": int(env.p), "d": int(env.d)}
    if isinstance(env, ExponentialEnvelope):
        return {"type": "ExponentialEnvelope", "psi0": env.psi0, "psi_inf": env.psi_inf, "rate_l": env.rate_l}
    raise TypeError(f"cannot write envelope {env!r} to a witness")


def _env_from_json(doc: dict):
    kind = doc["type"]
    fields = {k: v for k, v in doc.items() if k != "type"}
    if kind == "FixedTimeEnvelope":
        return FixedTimeEnvelope(**fields)
    if kind == "ExponentialEnvelope":
        return ExponentialEnvelope(**fields)
    raise ValueError(f"unknown envelope type {kind!r} in witness")


def _init_fields(obj) -> dict:
    return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}


def design_to_json(design) -> dict:
    """Everything needed to rebuild ``design`` (FTPPC, classic PPC or no-PPC) from JSON."""
    if isinstance(design, BacksteppingDesign):
        return {"type": "BacksteppingDesign", "name": design.name, "K1": design.K1, "K2": design.K2,
                "settling_time": design.settling_time, "filt": _init_fields(design.filt),
                "model": _init_fields(design.model)}
    if isinstance(design, FtppcDesign):
        return {"type": "FtppcDesign", "name": design.name, "gains": _init_fields(design.gains),
                "env_eta": _env_to_json(design.env_eta), "env_V": _env_to_json(design.env_V),
                "filt": _init_fields(design.filt), "model": _init_fields(design.model),
                "Mhat0": None if design.Mhat0 is None else jsonable(np.asarray(design.Mhat0))}
    raise TypeError(f"cannot write design {design!r} to a witness")


def design_from_json(doc: dict):
    """Inverse of :func:`design_to_json`."""
    model = VesselParams(**doc["model"])
    model = CYBERSHIP2 if model == CYBERSHIP2 else model
    filt = FilterParams(**doc["filt"])
    if doc["type"] == "BacksteppingDesign":
        return BacksteppingDesign(K1=doc["K1"], K2=doc["K2"], settling_time=doc["settling_time"], filt=filt,
                                  model=model, name=doc["name"])
    if doc["type"] == "FtppcDesign":
        return FtppcDesign(gains=FtppcGains(**doc["gains"]), env_eta=_env_from_json(doc["env_eta"]),
                           env_V=_env_from_json(doc["env_V"]), filt=filt, model=model,
                           Mhat0=None if doc["Mhat0"] is None else np.asarray(doc["Mhat0"], dtype=float),
                           name=doc["name"])
    raise ValueError(f"unknown design type {doc['type']!r} in witness")


def _reference_json(ref: Reference, i: int) -> dict:
    return {k: jsonable(getattr(ref, k)[i]) for k in ("c0", "c1", "A", "w", "phase")}


def _replay_result(claim_id: str, witness: dict, failure: str | None, summary_ok: str, evidence: dict) -> CheckResult:
    if failure is not None:
        return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, summary=f"replayed: {failure}",
                           evidence=evidence, witness=witness, strength=Strength.SAMPLED)
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
                       summary=f"replayed: the witness no longer fails ({summary_ok})",
                       evidence={"n_cases": 1, "distribution": "the one replayed witness", **evidence},
                       strength=Strength.SAMPLED)


# == Theorem 1, autonomy mode =================================================================

#: full ranges of the sampled domain; each batch draws a scale in [0.1, 1] per range
POS_OFFSET_MAX = 0.05  # m, |x(0) - x_d(0)|, |y(0) - y_d(0)|
HEADING_OFFSET_MAX = 0.05  # rad
VEL_OFFSET_MAX = 0.05  # m/s, m/s, rad/s around V = J^T eta_d_dot(0) (moving with the reference)
SPEED_MAX = 0.1  # m/s, the straight-line part c1 of the path
HEADING_RATE_MAX = 0.02  # rad/s, c1 of the heading reference
AMPLITUDE_MAX = 0.3  # m, m, rad
FREQUENCY_MAX = 0.3  # rad/s
START_BOX = 2.0  # m, c0 of the path (the loop is translation invariant; kept for realism)
HEADING_START_MAX = 1.2  # rad

THM1_DOMAIN = (
    f"autonomy mode, CyberShip II, t_final = {THM1_T_FINAL} s, dt = {DT} s; per scenario: position offsets "
    f"|dx|, |dy| <= s_pos {POS_OFFSET_MAX} m, heading offset <= s_head {HEADING_OFFSET_MAX} rad, velocity "
    f"offset <= s_vel {VEL_OFFSET_MAX} (m/s, m/s, rad/s) from J^T eta_d_dot(0); reference c0 in "
    f"[-{START_BOX}, {START_BOX}]^2 x [-{HEADING_START_MAX}, {HEADING_START_MAX}], path speed <= s_speed "
    f"{SPEED_MAX} m/s in any direction, heading rate <= {HEADING_RATE_MAX} rad/s, sinusoid amplitudes <= "
    f"s_amp {AMPLITUDE_MAX} (m, m, rad), frequencies <= s_freq {FREQUENCY_MAX} rad/s, any phase; the scales "
    "s in [0.1, 1] and the numpy seed of each batch drawn by Hypothesis; Remark 6 at both levels "
    "(|z_eta(0)|, |z_V(0)| < k with alpha_c(0) = alpha(0)) enforced by redrawing"
)

_SCALES = ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")

#: how thm1.autonomy draws its cases (what its 95 % violation bound is about); n_cases = scenarios simulated
THM1_DISTRIBUTION = (
    "per batch, Hypothesis picks a numpy seed and six scales s in [0.1, 1] (favouring the ends); given those, "
    "each scenario is i.i.d.: reference start c0 uniform in the box above, course uniform in [0, 2 pi), path "
    "speed uniform in [0, s_speed * 0.1] m/s, heading rate uniform in [-0.02, 0.02] rad/s, amplitudes and "
    "frequencies uniform in [0, s * max], phases uniform; offsets of eta(0) and V(0) from the reference uniform "
    "in [-s max, s max] per component; candidates violating Remark 6 redrawn (so the draw is conditioned on "
    "Remark 6). Scenarios of one batch share the scales, so they are not i.i.d. across batches"
)


def thm1_batches() -> st.SearchStrategy:
    """One batch's draw: a numpy seed and the scale of each sampled range.

    The per-scenario values come from ``numpy.random.default_rng(seed)``: a
    Hypothesis list of ~20 floats per scenario would overrun its choice
    buffer (8 KiB) for the dev and thorough batch sizes. Hypothesis picks the
    scales (including its boundary values 0.1 and 1), so batches range from
    near-nominal to the edges of the domain.
    """
    scale = st.floats(0.1, 1.0, allow_nan=False)
    return st.fixed_dictionaries({"seed": st.integers(0, 2**32 - 1), **{k: scale for k in _SCALES}})


@dataclass(frozen=True)
class Thm1Batch:
    """Scenarios that satisfy Remark 6, with how many candidates were redrawn."""

    eta0: np.ndarray
    V0: np.ndarray
    reference: Reference
    n_candidates: int
    n_rejected_eta: int
    n_rejected_V: int

    @property
    def batch(self) -> int:
        return self.eta0.shape[0]


def _candidates(rng: np.random.Generator, n: int, draw: dict):
    u = lambda *shape: rng.uniform(-1.0, 1.0, shape)  # noqa: E731
    speed = SPEED_MAX * draw["s_speed"] * rng.uniform(0.0, 1.0, n)
    course = rng.uniform(0.0, 2.0 * np.pi, n)
    c0 = np.column_stack([START_BOX * u(n), START_BOX * u(n), HEADING_START_MAX * u(n)])
    c1 = np.column_stack([speed * np.cos(course), speed * np.sin(course), HEADING_RATE_MAX * u(n)])
    A = AMPLITUDE_MAX * draw["s_amp"] * rng.uniform(0.0, 1.0, (n, 3))
    w = FREQUENCY_MAX * draw["s_freq"] * rng.uniform(0.0, 1.0, (n, 3))
    phase = rng.uniform(0.0, 2.0 * np.pi, (n, 3))
    ref = Reference(c0=c0, c1=c1, A=A, w=w, phase=phase)
    eta_d, eta_d_dot = ref.evaluate(0.0)
    d_eta = np.column_stack([POS_OFFSET_MAX * draw["s_pos"] * u(n, 2),
                             HEADING_OFFSET_MAX * draw["s_head"] * u(n)])
    eta0 = eta_d + d_eta
    V0 = earth_to_body(eta0[:, 2], eta_d_dot) + VEL_OFFSET_MAX * draw["s_vel"] * u(n, 3)
    return eta0, V0, ref


def initial_z(design: FtppcDesign, eta0, V0, reference: Reference):
    """``(z_eta(0), z_V(0))`` as the simulator engages the autonomy at t = 0 (alpha_c(0) = alpha(0))."""
    B = eta0.shape[0]
    eta_d, eta_d_dot = reference.evaluate(0.0)
    eta_d, eta_d_dot = np.broadcast_to(eta_d, (B, 3)), np.broadcast_to(eta_d_dot, (B, 3))
    state = design.engage(design.initial_state(B), np.ones(B, dtype=bool), 0.0, eta0, V0, eta_d, eta_d_dot,
                          restart_clock=False, init=FilterInit.ALPHA)
    out = design.output(0.0, eta0, V0, eta_d, eta_d_dot, state)
    return out.z_eta, out.z_V


def remark6_rows(design: FtppcDesign, eta0, V0, reference: Reference):
    """Masks (B,) of the rows with ``|z_eta(0)| < k_eta`` and with ``|z_V(0)| < k_V`` (NaN fails)."""
    z_eta, z_V = initial_z(design, eta0, V0, reference)
    g = design.gains
    with np.errstate(invalid="ignore"):
        return (np.abs(z_eta) < g.k_eta).all(axis=1), (np.abs(z_V) < g.k_V).all(axis=1)


def thm1_scenarios(draw: dict, n: int, design: FtppcDesign, max_rounds: int = 50) -> Thm1Batch:
    """``n`` scenarios of the batch ``draw`` that satisfy Remark 6, redrawing the others."""
    rng = np.random.default_rng(draw["seed"])
    keep: list[tuple] = []
    n_cand = rej_eta = rej_V = 0
    got = 0
    for _ in range(max_rounds):
        eta0, V0, ref = _candidates(rng, n, draw)
        ok_eta, ok_V = remark6_rows(design, eta0, V0, ref)
        ok = ok_eta & ok_V
        n_cand += n
        rej_eta += int((~ok_eta).sum())
        rej_V += int((ok_eta & ~ok_V).sum())
        rows = np.flatnonzero(ok)[: n - got]
        if rows.size:
            keep.append((eta0[rows], V0[rows], ref.take(rows)))
            got += rows.size
        if got == n:
            break
    if not keep:
        return Thm1Batch(np.zeros((0, 3)), np.zeros((0, 3)), Reference(c0=np.zeros((0, 3))), n_cand, rej_eta, rej_V)
    ref = Reference(**{k: np.concatenate([getattr(r, k) for *_, r in keep]) for k in ("c0", "c1", "A", "w", "phase")})
    return Thm1Batch(np.concatenate([e for e, _, _ in keep]), np.concatenate([v for _, v, _ in keep]), ref,
                     n_cand, rej_eta, rej_V)


def _thm1_problem(design, eta0, V0, reference: Reference, scenario=None) -> Problem:
    """The autonomy-mode batch; with a ``scenario`` (a user file) on its vessel, actuator limits and
    disturbance (its set, switch and joystick play no part in autonomy mode)."""
    extra = {} if scenario is None else dict(plant=scenario.plant, actuator_limits=scenario.actuator_limits,
                                             disturbance=scenario.disturbance)
    return Problem(controller=design, polytope=_FREE_SET, switch=_scenarios.PAPER_SWITCH, reference=reference,
                   joystick=_NO_HUMAN, eta0=eta0, V0=V0, **extra)


def _thm1_options(t_final: float, dt: float, control_every: int = 1) -> SimOptions:
    return SimOptions(t_final=t_final, dt=dt, control_every=control_every, keep_series=False)


def _thm1_row_failure(res: SimResult, i: int, design: FtppcDesign) -> str | None:
    """Why scenario ``i`` breaks Theorem 1 (objectives (1)-(2)), or None."""
    s = res.summary
    g = design.gains
    psi_T = design.env_eta.psi_inf
    if res.status[i] is not Status.OK:
        return res.messages[i]
    if s.funnel_violations[i] != 0:
        return f"{int(s.funnel_violations[i])} samples with |e| >= psi"
    if not (s.max_abs_z_eta[i] < g.k_eta and s.max_abs_z_V[i] < g.k_V):
        return f"max |z_eta| = {s.max_abs_z_eta[i]:.4g}, max |z_V| = {s.max_abs_z_V[i]:.4g} reach k"
    err = float(s.max_abs_error_after_settling[i])
    if not err < psi_T:
        return f"max |e_eta| after T = {err:.4g} >= psi_T = {psi_T:g}"
    finite = (np.isfinite(s.final_eta[i]).all() and np.isfinite(s.final_V[i]).all()
              and np.isfinite(s.peak_tau[i]).all())
    if not finite:
        return "a signal is not finite (final state or peak tau)"
    return None


def _thm1_witness_input(design, eta0, V0, reference: Reference, i: int, t_final: float, dt: float,
                        control_every: int = 1) -> dict:
    out = {"eta0": jsonable(eta0[i]), "V0": jsonable(V0[i]), "reference": _reference_json(reference, i),
           "design": design_to_json(design), "t_final": t_final, "dt": dt}
    if control_every != 1:  # the controller period of the run (plant steps per sample); 1 when absent
        out["control_every"] = int(control_every)
    return out


def _breach_detail(res: SimResult, i: int, reference: Reference, design: FtppcDesign) -> dict:
    """Where a stopped scenario stopped: time relative to T, |e| against the guaranteed bound."""
    t = float(res.t_stop[i])
    eta_d, _ = reference.take([i]).evaluate(t)
    e = np.abs(tracking_error(res.summary.final_eta[i][None, :], eta_d))[0]
    psi = float(design.env_eta.value(t))
    frac = (2.0 / np.pi) * math.atan(design.gains.k_eta)
    msg = res.messages[i]
    return {"t_stop": t, "t_stop_minus_T": t - design.settling_time,
            # which bound the simulator's stop message names (|z_eta| >= k, |z_V| >= k, or |e| >= psi)
            "level": ("funnel" if "outside the funnel" in msg else "V" if "z_V" in msg
                      else "eta" if "z_eta" in msg else "other"),
            "abs_e_eta": jsonable(e), "psi_eta": psi, "guaranteed_bound": frac * psi,
            "abs_e_over_psi": float(e.max() / psi), "guaranteed_fraction": frac}


def thm1_autonomy(budget: Budget, design: FtppcDesign = PAPER_DESIGN, *, t_final: float = THM1_T_FINAL,
                  dt: float = DT, refine: bool = True, claim_id: str = "thm1.autonomy", scenario=None,
                  control_every: int = 1) -> CheckResult:
    """Theorem 1 for ``design`` over :data:`THM1_DOMAIN` (one Hypothesis example = one batch).

    A falsifying batch yields its first failing scenario as the witness; with
    ``refine`` that scenario is also re-simulated alone at ``dt / 2`` (evidence
    ``witness_at_half_dt``), to tell a sampling artefact from a property of the
    continuous-time loop. ``scenario`` (a user file) supplies the vessel, actuator
    limits and disturbance (:func:`_thm1_problem`); ``control_every`` the controller period.
    """
    B = budget.sim_batch
    T = design.settling_time
    stats: dict[tuple, dict] = {}  # per distinct batch (Hypothesis replays a failing one)
    first_failure: dict[str, Any] = {}

    def predicate(draw: dict) -> None:
        key = tuple(sorted(draw.items()))
        sc = thm1_scenarios(draw, B, design)
        rec = {"n_candidates": sc.n_candidates, "n_rejected_eta": sc.n_rejected_eta,
               "n_rejected_V": sc.n_rejected_V, "n_simulated": sc.batch, "status": {}, "failed": [],
               "breaches": [], "err_ok": [], "peak_tau": 0.0}
        stats[key] = rec
        if sc.batch == 0:
            return
        res = simulate(_thm1_problem(design, sc.eta0, sc.V0, sc.reference, scenario), Mode.AUTO,
                       _thm1_options(t_final, dt, control_every))
        pre = [i for i, s_ in enumerate(res.status) if s_ is Status.PRECONDITION_FAILED]
        if pre:  # the same design decided Remark 6 above: a disagreement is a bug of this check
            raise RuntimeError(f"Remark 6 filter and simulator disagree on scenario {pre[0]}: {res.messages[pre[0]]}")
        fails = []
        for i in range(sc.batch):
            st_ = res.status[i].value
            rec["status"][st_] = rec["status"].get(st_, 0) + 1
            why = _thm1_row_failure(res, i, design)
            if why is None:
                rec["err_ok"].append(float(res.summary.max_abs_error_after_settling[i]))
                rec["peak_tau"] = max(rec["peak_tau"], float(np.max(res.summary.peak_tau[i])))
            else:
                fails.append((i, why))
                if res.status[i] is not Status.OK:
                    rec["breaches"].append(_breach_detail(res, i, sc.reference, design))
        rec["failed"] = [i for i, _ in fails]
        if fails:
            i, why = fails[0]
            first_failure.clear()
            first_failure.update(
                input=_thm1_witness_input(design, sc.eta0, sc.V0, sc.reference, i, t_final, dt, control_every),
                status=res.status[i].value, message=why, batch_index=i, batch_draw=draw,
                detail=_breach_detail(res, i, sc.reference, design) if res.status[i] is not Status.OK else None,
                max_abs_z_eta=float(res.summary.max_abs_z_eta[i]), max_abs_z_V=float(res.summary.max_abs_z_V[i]))
            raise PropertyFailed(f"scenario {i} of a batch of {sc.batch}: {why} ({len(fails)} of {sc.batch} "
                                 f"scenarios fail)")

    def evidence() -> dict:
        recs = list(stats.values())
        errs = [e for r in recs for e in r["err_ok"]]
        breaches = [b for r in recs for b in r["breaches"]]
        status: dict[str, int] = {}
        for r in recs:
            for k, v in r["status"].items():
                status[k] = status.get(k, 0) + v
        ev = {
            "n_cases": sum(r["n_simulated"] for r in recs), "n_batches": len(recs), "batch_size": B,
            "n_candidates": sum(r["n_candidates"] for r in recs),
            "n_rejected_remark6_eta": sum(r["n_rejected_eta"] for r in recs),
            "n_rejected_remark6_V": sum(r["n_rejected_V"] for r in recs),
            "n_scenarios": sum(r["n_simulated"] for r in recs),
            "n_failed": sum(len(r["failed"]) for r in recs), "status_counts": status,
            "settling_time_T": T, "psi_T": design.env_eta.psi_inf,
            "guaranteed_bound_after_T": (2.0 / np.pi) * math.atan(design.gains.k_eta) * design.env_eta.psi_inf,
            "max_err_after_T_passing": {"min": min(errs), "max": max(errs)} if errs else None,
            "peak_tau_passing_max": max((r["peak_tau"] for r in recs), default=None),
            "t_final": t_final, "dt": dt, "control_every": control_every, "design": design_to_json(design),
            "shrinking": "off (phases explicit, reuse, generate): a batch is one costly simulation",
            "per_batch": [{"draw": dict(k), "n_simulated": r["n_simulated"], "n_failed": len(r["failed"]),
                           "n_redrawn": r["n_rejected_eta"] + r["n_rejected_V"]} for k, r in stats.items()],
        }
        if breaches:
            ev["breaches"] = {
                "n": len(breaches),
                "t_stop_minus_T": {"min": min(b["t_stop_minus_T"] for b in breaches),
                                   "max": max(b["t_stop_minus_T"] for b in breaches)},
                "levels": {lv: sum(b["level"] == lv for b in breaches) for lv in ("eta", "V", "funnel", "other")},
                "abs_e_over_psi": {"min": min(b["abs_e_over_psi"] for b in breaches),
                                   "max": max(b["abs_e_over_psi"] for b in breaches)},
                "guaranteed_fraction": breaches[0]["guaranteed_fraction"],
            }
        return ev

    result = property_check(
        claim_id, thm1_batches(), predicate, budget, domain=THM1_DOMAIN, simulation=True, evidence=evidence,
        distribution=THM1_DISTRIBUTION,
        phases=(Phase.explicit, Phase.reuse, Phase.generate),
    )
    if result.verdict is Verdict.FALSIFIED and first_failure:
        f = first_failure
        witness = dict(result.witness or {})
        witness.update(input=f["input"], batch_draw=jsonable(f["batch_draw"]), batch_index=f["batch_index"],
                       status=f["status"], message=f["message"], breach=jsonable(f["detail"]),
                       max_abs_z_eta=f["max_abs_z_eta"], max_abs_z_V=f["max_abs_z_V"])
        ev = result.evidence
        summary = f"counterexample: {f['message']}"
        if f["detail"] is not None:
            d = f["detail"]
            summary += (f" [t - T = {d['t_stop_minus_T']:+.3f} s; |e|/psi = {d['abs_e_over_psi']:.4f} vs "
                        f"guaranteed {d['guaranteed_fraction']:.4f}]")
        summary += f"; {ev['n_failed']} of {ev['n_scenarios']} simulated scenarios fail"
        if refine:
            half = dict(witness, input=dict(f["input"], dt=dt / 2.0))
            rr = replay_thm1(half, scenario=scenario, claim_id=claim_id)
            ev = dict(ev, witness_at_half_dt={"dt": dt / 2.0, "verdict": rr.verdict.value,
                                              "status": rr.evidence.get("status"),
                                              "message": rr.evidence.get("message")})
            summary += f"; at dt/2 the witness is {rr.verdict.value} ({rr.evidence.get('message')})"
        return CheckResult(claim_id=claim_id, verdict=result.verdict, summary=summary, evidence=ev, witness=witness)
    if result.verdict is Verdict.NOT_REFUTED:
        ev = result.evidence
        if not ev.get("n_scenarios"):
            return CheckResult(claim_id=claim_id, verdict=Verdict.INCONCLUSIVE,
                               summary="every candidate violated Remark 6: nothing was simulated", evidence=ev)
        rng = ev["max_err_after_T_passing"]
        summary = (f"no counterexample in {ev['n_scenarios']} scenarios ({ev['n_batches']} batches, "
                   f"{ev['n_rejected_remark6_eta'] + ev['n_rejected_remark6_V']} candidates redrawn for Remark 6); "
                   f"max |e| after T in [{rng['min']:.3g}, {rng['max']:.3g}] < psi_T = {ev['psi_T']:g}")
        return dataclasses.replace(result, summary=summary)
    return result


def replay_thm1(witness: dict, scenario=None, claim_id: str = "thm1.autonomy") -> CheckResult:
    """Re-simulate the witness scenario alone (a batch of one), at the witness's own step and controller
    period; ``scenario`` (a user file's claim) supplies the vessel, limits and disturbance."""
    w = witness["input"]
    design = design_from_json(w["design"])
    eta0 = np.asarray(w["eta0"], dtype=float)[None, :]
    V0 = np.asarray(w["V0"], dtype=float)[None, :]
    ref = Reference(**{k: np.asarray(v, dtype=float) for k, v in w["reference"].items()})
    ok_eta, ok_V = remark6_rows(design, eta0, V0, ref)
    if not (ok_eta[0] and ok_V[0]):
        raise ValueError("the witness's initial state violates Remark 6: it is not in the claim's domain")
    res = simulate(_thm1_problem(design, eta0, V0, ref, scenario), Mode.AUTO,
                   _thm1_options(w["t_final"], w["dt"], int(w.get("control_every", 1))))
    why = _thm1_row_failure(res, 0, design)
    ev = {"status": res.status[0].value, "message": res.messages[0],
          "max_abs_error_after_settling": jsonable(res.summary.max_abs_error_after_settling[0])}
    if res.status[0] is not Status.OK:
        ev["breach"] = _breach_detail(res, 0, ref, design)
    return _replay_result(claim_id, witness, why, "status ok, inside psi, inside psi_T after T", ev)


_REFERENCE_KEYS = ("c0", "c1", "A", "w", "phase")
_THM1_INPUT_KEYS = {"eta0", "V0", "reference", "design", "t_final", "dt"}
#: thm1.autonomy witnesses: what property_check writes plus the failing scenario's details
THM1_SHAPE = PROPERTY_SHAPE.extend({"batch_draw", "batch_index", "status", "breach", "max_abs_z_eta", "max_abs_z_V"})


def _decode_design(doc: Any, field: str):
    if not isinstance(doc, dict):
        raise WitnessError(field, f"must be a design object written by the suite, got {type(doc).__name__}")
    try:
        return design_from_json(doc)
    except (KeyError, TypeError, ValueError) as err:
        raise WitnessError(field, f"must be a design written by the suite ({type(err).__name__}: {err})") from None


def validate_thm1_input(inp: Any, *, where: str = "witness.input", t_final_max: float = THM1_T_FINAL,
                        dt_max: float = DT, design_required: FtppcDesign | None = PAPER_DESIGN):
    """The premise and domain of a Theorem 1 witness input; returns ``(design, eta0, V0, reference)``.

    Rules: exactly the fields ``eta0, V0`` (3 finite numbers each), ``reference``
    (``c0, c1, A, w, phase``, 3 finite numbers each; amplitudes and frequencies
    >= 0), ``design`` (the claim's design), ``t_final`` in (0, t_final_max] s,
    ``dt`` in (0, dt_max] s with at most 10^7 steps, and the initial state
    satisfies Remark 6 at both levels (|z_eta(0)| < k_eta, |z_V(0)| < k_V, with
    alpha_c(0) = alpha(0), as the simulator engages).
    """
    if not isinstance(inp, dict):
        raise WitnessError(where, f"must be an object, got {type(inp).__name__}")
    for key in sorted(_THM1_INPUT_KEYS):
        require(inp, key, where=where)
    unknown = sorted(set(inp) - _THM1_INPUT_KEYS - {"control_every"})
    if unknown:
        raise WitnessError(f"{where}.{unknown[0]}", "is not a field of a Theorem 1 witness input")
    if "control_every" in inp:
        every = require(inp, "control_every", int, where=where)
        if every < 1:
            raise WitnessError(f"{where}.control_every", f"must be an integer >= 1, got {every}")
    eta0 = vector(inp, "eta0", 3, where=where)
    V0 = vector(inp, "V0", 3, where=where)
    ref_doc = require(inp, "reference", dict, where=where)
    unknown = sorted(set(ref_doc) - set(_REFERENCE_KEYS))
    if unknown:
        raise WitnessError(f"{where}.reference.{unknown[0]}", "is not a field of a reference (c0, c1, A, w, phase)")
    ref_vals = {k: vector(ref_doc, k, 3, where=f"{where}.reference") for k in _REFERENCE_KEYS}
    for k in ("A", "w"):
        for i, x in enumerate(ref_vals[k]):
            in_range(x, 0.0, math.inf, f"{where}.reference.{k}[{i}]")
    t_final = in_range(number(inp, "t_final", where=where), 0.0, t_final_max, f"{where}.t_final", lo_open=True)
    dt = in_range(number(inp, "dt", where=where), 0.0, dt_max, f"{where}.dt", lo_open=True)
    if t_final / dt > 1e7:
        raise WitnessError(f"{where}.dt", f"gives {t_final / dt:.3g} steps over t_final; at most 1e7")
    design = _decode_design(inp["design"], f"{where}.design")
    if design_required is not None and design_to_json(design) != design_to_json(design_required):
        raise WitnessError(f"{where}.design", f"must be the claim's design {design_required.name!r}, got "
                                              f"{getattr(design, 'name', '?')!r} with other parameters")
    if not isinstance(design, FtppcDesign):
        raise WitnessError(f"{where}.design", "must be an FTPPC design (Theorem 1 is about the FTPPC loop)")
    ref = Reference(**{k: np.asarray(v, dtype=float)[None, :] for k, v in ref_vals.items()})
    e0, v0 = np.asarray(eta0)[None, :], np.asarray(V0)[None, :]
    z_eta, z_V = initial_z(design, e0, v0, ref)
    g = design.gains
    def got(z) -> str:
        z = np.abs(np.asarray(z, dtype=float))
        return ("a non-finite z (the error is outside the envelope)" if not np.all(np.isfinite(z))
                else f"max |z| = {float(np.max(z)):.4g}")

    with np.errstate(invalid="ignore"):
        if not np.all(np.abs(z_eta) < g.k_eta):
            raise WitnessError(f"{where}.eta0", f"must satisfy Remark 6, |z_eta(0)| < k_eta = {g.k_eta:g}; got "
                                                f"{got(z_eta)}")
        if not np.all(np.abs(z_V) < g.k_V):
            raise WitnessError(f"{where}.V0", f"must satisfy Remark 6, |z_V(0)| < k_V = {g.k_V:g} (z_V(0) depends "
                                              f"on eta0 and V0 through alpha(0)); got {got(z_V)}")
    return design, e0, v0, ref


def validate_thm1_witness(w: dict) -> None:
    """``Claim.validate`` of thm1.autonomy (see :func:`validate_thm1_input`)."""
    validate_thm1_input(w["input"])


@claim(group="theorem1", cost="medium", id="thm1.autonomy", source="control objectives (1)-(2), Theorem 1, Remark 6",
       statement="in autonomy mode, from every initial state with |z_eta(0)|, |z_V(0)| < k (Remark 6) and for "
                 "every admissible reference, the tracking error stays inside psi for all t (|z| < k), inside "
                 "psi_T = 0.02 after T = 9.18 s, and all signals stay finite (checked on the implementation: "
                 "controller sampled at 2.5 ms)",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=("I-18", "I-19", "I-20", "I-36"),
       replay=replay_thm1, validate=validate_thm1_witness, witness_shape=THM1_SHAPE)
def check_thm1(ctx: RunContext) -> CheckResult:
    return thm1_autonomy(ctx.budget, claim_id=ctx.claim_id)


# == Fig. 5-6 ==================================================================================

#: Fig. 5 is read as the straight-line runs of Fig. 3, Fig. 6 as the curves of Fig. 4
PPC_BOUND = {"Fig. 3": 0.015, "Fig. 4": 0.018}
FTPPC_BOUND = 0.001
NO_PPC_BOUND = 0.025

def ppc_bound(sc) -> float:
    """The classic-PPC bound of a scenario: by its figure (Fig. 5 = the Fig. 3 lines, Fig. 6 = the Fig. 4
    curves); a user file's scenario without one of those figures by its reference (a straight line
    takes the Fig. 5 bound, anything else the Fig. 6 one; ledger I-63)."""
    if sc.figure in PPC_BOUND:
        return PPC_BOUND[sc.figure]
    ref = sc.reference
    straight = bool(np.all(ref.A == 0.0) or np.all(ref.w == 0.0))
    return PPC_BOUND["Fig. 3"] if straight else PPC_BOUND["Fig. 4"]


def fig5_metrics(scenario_name: str, design, *, t_final: float = FIG5_T_FINAL, dt: float = DT,
                 settle_after: float | None = None, ctx: RunContext | None = None, scenario=None,
                 control_every: int = 1) -> dict:
    """Run one paper scenario in autonomy mode with ``design``; the tracking-error numbers of Fig. 5-6.

    ``settle_after`` (default: the paper FTPPC's T) starts the "after T"
    window. Position errors (m) are per component (max of |e_x|, |e_y|) and as
    the Euclidean norm; the heading error (rad) is reported on its own and
    never compared with the metre bounds. ``scenario`` (a user file's) replaces the shipped scenario
    of that name; ``control_every`` is the controller period in plant steps. With a run context
    ``ctx`` the run is memoised there, by the value of everything it depends on (the Fig. 5 claims of one
    run share their simulations).
    """
    settle = PAPER_DESIGN.settling_time if settle_after is None else settle_after
    if ctx is not None:
        return ctx.cached("fig5", (scenario_name, scenario, design, t_final, dt, control_every, settle),
                          lambda: fig5_metrics(scenario_name, design, t_final=t_final, dt=dt, settle_after=settle,
                                               scenario=scenario, control_every=control_every))
    sc = _scenarios.get_scenario(scenario_name) if scenario is None else scenario
    res = simulate(sc.problem(controller=design), Mode.AUTO,
                   SimOptions(t_final=t_final, dt=dt, control_every=control_every, keep_series=True,
                              settle_after=settle))
    se = res.series
    e = se.e_eta[:, 0, :]
    after = se.t >= settle - 1e-12
    pos = np.abs(e[:, :2]).max(axis=1)
    norm = np.hypot(e[:, 0], e[:, 1])
    head = np.abs(e[:, 2])

    def nanmax(x):
        x = x[np.isfinite(x)]
        return float(x.max()) if x.size else float("nan")

    def argmax_t(x, mask):
        x = np.where(mask & np.isfinite(x), x, -np.inf)
        return float(se.t[int(np.argmax(x))]) if np.isfinite(x).any() else float("nan")

    out = {
        "scenario": scenario_name, "figure": sc.figure, "controller": design.name,
        "status": res.status[0].value, "message": res.messages[0], "t_final": t_final, "dt": dt,
        "control_every": control_every, "settle_after": settle,
        "max_pos_after_T": nanmax(pos[after]), "t_max_pos_after_T": argmax_t(pos, after),
        "max_pos_norm_after_T": nanmax(norm[after]), "max_heading_after_T": nanmax(head[after]),
        "max_pos_all": nanmax(pos), "max_pos_norm_all": nanmax(norm),
        "t_max_pos_norm_all": argmax_t(norm, np.ones_like(after)),
        "max_heading_all": nanmax(head),
    }
    return out


def _fig5_domain(t_final: float, dt: float = DT, scenarios=None) -> str:
    which = "the four paper scenarios" if scenarios is None else "the scenario file(s) " + ", ".join(scenarios)
    return f"{which}, autonomy mode, t_final = {t_final} s, dt = {dt} s"


#: the fig. 5 claims run a fixed list, not a random draw (what their 95 % bound can mean)
FIG5_DISTRIBUTION = ("each of the four paper scenarios exactly once (a fixed list, not a random draw: the 95 % "
                     "bound is for a scenario picked uniformly from these four, nothing beyond them)")


def _fig5_witness(claim_id: str, scenario: str, designs: dict, metrics: dict, bound, message: str,
                  t_final: float, dt: float, settle_after: float | None, control_every: int = 1) -> dict:
    inp = {"scenario": scenario, "designs": {k: design_to_json(d) for k, d in designs.items()},
           "t_final": t_final, "dt": dt, "settle_after": settle_after}
    if control_every != 1:
        inp["control_every"] = int(control_every)
    return {"claim_id": claim_id, "message": message, "bound": bound, "measured": jsonable(metrics),
            "input": inp, "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"}


def _fig5_result(claim_id: str, fails: list, per: dict, ok_summary: str, t_final: float, extra: dict | None = None,
                 dt: float = DT, scenarios=None):
    ev = {"n_cases": len(per), "domain": _fig5_domain(t_final, dt, scenarios),
          "distribution": FIG5_DISTRIBUTION if scenarios is None else
          "each scenario file exactly once (a fixed list, not a random draw)",
          "per_scenario": jsonable(per), **(extra or {})}
    if fails:
        first = fails[0]
        summary = (f"{first['message']}" + (f" (fails on {len(fails)} of {len(per)} scenarios: "
                                             f"{', '.join(f['scenario'] for f in fails)})"))
        ev["failing_scenarios"] = [f["scenario"] for f in fails]
        return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, summary=summary, evidence=ev,
                           witness=first["witness"], strength=Strength.SAMPLED)
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, summary=ok_summary, evidence=ev,
                       strength=Strength.SAMPLED)


def _check_below(claim_id: str, design, bound_of, label: str, *, t_final: float, dt: float,
                 settle_after: float | None, ctx: RunContext | None, scenarios=None, control_every: int = 1) -> CheckResult:
    """Every scenario runs to the end with max position error after T below ``bound_of(scenario)``."""
    per, fails = {}, []
    for name, sc in (_scenarios.PAPER_SCENARIOS if scenarios is None else scenarios).items():
        m = fig5_metrics(name, design, t_final=t_final, dt=dt, settle_after=settle_after, ctx=ctx,
                         scenario=None if scenarios is None else sc, control_every=control_every)
        bound = bound_of(sc)
        per[name] = {k: m[k] for k in ("status", "max_pos_after_T", "t_max_pos_after_T", "max_pos_norm_after_T",
                                        "max_heading_after_T", "max_pos_all")} | {"bound": bound}
        msg = None
        if m["status"] != Status.OK.value:
            msg = f"{name}, {label}: the run stopped ({m['message']}), no error after T to compare with {bound} m"
        elif not m["max_pos_after_T"] < bound:
            msg = (f"{name}, {label}: max |e_x|, |e_y| after T = {m['max_pos_after_T']:.4g} m "
                   f"(at t = {m['t_max_pos_after_T']:.2f} s) >= {bound} m")
        if msg is not None:
            fails.append({"scenario": name, "message": msg, "witness": _fig5_witness(
                claim_id, name, {label: design}, m, bound, msg, t_final, dt, settle_after, control_every)})
    worst = max(per.values(), key=lambda p: p["max_pos_after_T"] if p["status"] == "ok" else math.inf)
    which = "paper scenarios" if scenarios is None else "scenario file(s)"
    ok = (f"{label}: max |e| after T <= {worst['max_pos_after_T']:.3g} m on all {len(per)} {which}, "
          f"below the bound(s)")
    return _fig5_result(claim_id, fails, per, ok, t_final, dt=dt, scenarios=scenarios)


def fig5_ftppc(run: RunContext | Budget | None = None, design: FtppcDesign = PAPER_DESIGN, *, t_final: float = FIG5_T_FINAL,
               dt: float = DT, scenarios=None, control_every: int = 1,
               claim_id: str = "fig5.ftppc") -> CheckResult:
    """Fig. 5-6, FTPPC: max |e_eta| (position) after T below 0.001 m on every paper scenario (or on
    ``scenarios``, a name -> Scenario mapping of scenario files)."""
    ctx = as_context(run)
    return _check_below(claim_id, design, lambda sc: FTPPC_BOUND, "FTPPC", t_final=t_final, dt=dt,
                        settle_after=design.settling_time, ctx=ctx, scenarios=scenarios,
                        control_every=control_every)


def fig5_ppc(run: RunContext | Budget | None = None, design: FtppcDesign = PPC_DESIGN, *, t_final: float = FIG5_T_FINAL,
             dt: float = DT, scenarios=None, control_every: int = 1,
             claim_id: str = "fig5.ppc", settle_after: float | None = None) -> CheckResult:
    """Fig. 5-6, classic PPC: below 0.015 m (Fig. 5 = Fig. 3 runs) / 0.018 m (Fig. 6 = Fig. 4 runs) after T
    (:func:`ppc_bound`); ``settle_after`` the FTPPC's T (default: the paper design's)."""
    ctx = as_context(run)
    settle = PAPER_DESIGN.settling_time if settle_after is None else settle_after
    return _check_below(claim_id, design, ppc_bound, "classic PPC", t_final=t_final,
                        dt=dt, settle_after=settle, ctx=ctx, scenarios=scenarios,
                        control_every=control_every)


def fig5_no_ppc(run: RunContext | Budget | None = None, design=NO_PPC_DESIGN, *, t_final: float = FIG5_T_FINAL, dt: float = DT,
                scenarios=None, control_every: int = 1, claim_id: str = "fig5.no-ppc",
                settle_after: float | None = None) -> CheckResult:
    """Fig. 5-6, no PPC: the largest position error over the whole run exceeds 0.025 m on every scenario.

    The largest reading is used (Euclidean norm, whole run including t = 0),
    so a ``falsified`` holds under every narrower reading too.
    """
    ctx = as_context(run)
    settle = PAPER_DESIGN.settling_time if settle_after is None else settle_after
    per, fails = {}, []
    for name, sc in (_scenarios.PAPER_SCENARIOS if scenarios is None else scenarios).items():
        m = fig5_metrics(name, design, t_final=t_final, dt=dt, settle_after=settle,
                         ctx=ctx, scenario=None if scenarios is None else sc, control_every=control_every)
        per[name] = {k: m[k] for k in ("status", "max_pos_norm_all", "t_max_pos_norm_all", "max_pos_all",
                                        "max_pos_after_T", "max_heading_all")} | {"bound": NO_PPC_BOUND}
        msg = None
        if m["status"] != Status.OK.value:
            msg = f"{name}, no PPC: the run stopped ({m['message']})"
        elif not m["max_pos_norm_all"] > NO_PPC_BOUND:
            # at t = 0 the error is the scenario's initial offset, not anything the controller did
            what = " = the initial offset, so this rests on the scenario, not on the controller" \
                if m["t_max_pos_norm_all"] == 0.0 else ""
            msg = (f"{name}, no PPC: max |e_eta| (position norm, whole run) = {m['max_pos_norm_all']:.4g} m "
                   f"(at t = {m['t_max_pos_norm_all']:.2f} s{what}) <= {NO_PPC_BOUND} m")
        if msg is not None:
            fails.append({"scenario": name, "message": msg, "witness": _fig5_witness(
                claim_id, name, {"no PPC": design}, m, NO_PPC_BOUND, msg, t_final, dt, settle, control_every)})
    least = min(p["max_pos_norm_all"] for p in per.values())
    which = "paper scenarios" if scenarios is None else "scenario file(s)"
    ok = f"no PPC: max |e_eta| >= {least:.3g} m > {NO_PPC_BOUND} m on all {len(per)} {which}"
    return _fig5_result(claim_id, fails, per, ok, t_final, dt=dt, scenarios=scenarios)


def fig5_ordering(run: RunContext | Budget | None = None, ftppc: FtppcDesign = PAPER_DESIGN, ppc: FtppcDesign = PPC_DESIGN,
                  no_ppc=NO_PPC_DESIGN, *, t_final: float = FIG5_T_FINAL, dt: float = DT,
                  scenarios=None, control_every: int = 1,
                  claim_id: str = "fig5.ordering") -> CheckResult:
    """FTPPC < classic PPC < no PPC for max |e_eta| (position) after the FTPPC's T, on every scenario."""
    ctx = as_context(run)
    settle = ftppc.settling_time
    designs = {"FTPPC": ftppc, "classic PPC": ppc, "no PPC": no_ppc}
    per, fails = {}, []
    for name, sc in (_scenarios.PAPER_SCENARIOS if scenarios is None else scenarios).items():
        ms = {k: fig5_metrics(name, d, t_final=t_final, dt=dt, settle_after=settle, ctx=ctx,
                              scenario=None if scenarios is None else sc, control_every=control_every)
              for k, d in designs.items()}
        errs = {k: m["max_pos_after_T"] if m["status"] == Status.OK.value else math.inf for k, m in ms.items()}
        per[name] = {"max_pos_after_T": errs, "status": {k: m["status"] for k, m in ms.items()}}
        if not (errs["FTPPC"] < errs["classic PPC"] < errs["no PPC"]):
            order = " < ".join(f"{k} {errs[k]:.3g} m" for k in sorted(errs, key=errs.get))
            msg = f"{name}: max |e| after T orders as {order}, not FTPPC < classic PPC < no PPC"
            fails.append({"scenario": name, "message": msg, "witness": _fig5_witness(
                claim_id, name, designs, {k: m for k, m in ms.items()}, None, msg, t_final, dt, settle,
                control_every)})
    which = "paper scenarios" if scenarios is None else "scenario file(s)"
    ok = f"FTPPC < classic PPC < no PPC after T on all {len(per)} {which}"
    return _fig5_result(claim_id, fails, per, ok, t_final, dt=dt, scenarios=scenarios)


def _replay_fig5(claim_id: str, scenarios=None, family: str | None = None):
    """``replay`` of a fig. 5 claim (``family`` its paper id when ``claim_id`` is a user file's;
    ``scenarios`` the user files' name -> Scenario), at the witness's own step and controller period."""
    family = family or claim_id

    def replay(witness: dict) -> CheckResult:
        w = witness["input"]
        name = w["scenario"]
        sc = None if scenarios is None else scenarios[name]
        designs = {k: design_from_json(d) for k, d in w["designs"].items()}
        ms = {k: fig5_metrics(name, d, t_final=w["t_final"], dt=w["dt"], settle_after=w["settle_after"],
                              scenario=sc, control_every=int(w.get("control_every", 1)))
              for k, d in designs.items()}
        ok_ = lambda m: m["status"] == Status.OK.value  # noqa: E731
        if family == "fig5.ordering":
            errs = {k: m["max_pos_after_T"] if ok_(m) else math.inf for k, m in ms.items()}
            failure = None if errs["FTPPC"] < errs["classic PPC"] < errs["no PPC"] else (
                f"{name}: max |e| after T " + ", ".join(f"{k} {v:.4g} m" for k, v in errs.items()))
            return _replay_result(claim_id, witness, failure, "ordered", {"max_pos_after_T": jsonable(errs)})
        (label, m), = ms.items()
        bound = witness["bound"]
        if family == "fig5.no-ppc":
            value = m["max_pos_norm_all"]
            holds = ok_(m) and value > bound
        else:
            value = m["max_pos_after_T"]
            holds = ok_(m) and value < bound
        failure = None if holds else f"{name}, {label}: status {m['status']}, measured {value:.4g} m vs {bound} m"
        return _replay_result(claim_id, witness, failure, f"measured {value:.4g} m",
                              {"measured": value, "status": m["status"], "message": m["message"]})
    return replay


_FIG5_READING = ("I-18", "I-19", "I-32", "I-33")
FIG5_SHAPE = WitnessShape.of({"claim_id", "input", "bound"}, {"message", "measured", "replay"})
_FIG5_INPUT_KEYS = {"scenario", "designs", "t_final", "dt", "settle_after"}


def _validate_fig5(claim_id: str, labels: tuple[str, ...], scenarios=None, t_final_max: float = FIG5_T_FINAL,
                   dt_max: float = DT, family: str | None = None):
    """``Claim.validate`` of a fig. 5 claim: a paper scenario (or one of ``scenarios``), the claim's designs
    (by label), its horizon and step (t_final in (0, t_final_max] s, dt in (0, dt_max] s, an optional
    ``control_every`` >= 1), a finite bound (except fig5.ordering)."""
    family = family or claim_id
    names = _scenarios.PAPER_SCENARIOS if scenarios is None else scenarios

    def validate(w: dict) -> None:
        where = "witness.input"
        inp = require(w, "input", dict)
        for key in sorted(_FIG5_INPUT_KEYS):
            require(inp, key, where=where)
        unknown = sorted(set(inp) - _FIG5_INPUT_KEYS - {"control_every"})
        if unknown:
            raise WitnessError(f"{where}.{unknown[0]}", f"is not a field of a {claim_id} witness input")
        if "control_every" in inp and require(inp, "control_every", int, where=where) < 1:
            raise WitnessError(f"{where}.control_every", "must be an integer >= 1")
        name = require(inp, "scenario", str, where=where)
        if name not in names:
            raise WitnessError(f"{where}.scenario", f"must be one of the claim's scenarios "
                                                   f"({', '.join(names)}), got {name!r}")
        designs = require(inp, "designs", dict, where=where)
        if sorted(designs) != sorted(labels):
            raise WitnessError(f"{where}.designs", f"must hold the designs {list(labels)}, got {sorted(designs)}")
        for k, d in designs.items():
            _decode_design(d, f"{where}.designs.{k}")
        in_range(number(inp, "t_final", where=where), 0.0, t_final_max, f"{where}.t_final", lo_open=True)
        in_range(number(inp, "dt", where=where), 0.0, dt_max, f"{where}.dt", lo_open=True)
        if inp["settle_after"] is not None:
            in_range(number(inp, "settle_after", where=where), 0.0, t_final_max, f"{where}.settle_after")
        if family != "fig5.ordering":
            number(w, "bound")
    return validate


@claim(group="fig5-6", cost="heavy", tags=("share:fig5",), id="fig5.ftppc", source="Fig. 5-6, section IV",
       statement="with FTPPC, |e_eta| < 0.001 m (position, after T = 9.18 s) on the paper scenarios in autonomy mode",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=_FIG5_READING, replay=_replay_fig5("fig5.ftppc"),
       validate=_validate_fig5("fig5.ftppc", ("FTPPC",)), witness_shape=FIG5_SHAPE)
def check_fig5_ftppc(ctx: RunContext) -> CheckResult:
    return fig5_ftppc(ctx, claim_id=ctx.claim_id)


@claim(group="fig5-6", cost="heavy", tags=("share:fig5",), id="fig5.ppc", source="Fig. 5-6, section IV",
       statement="with classic PPC [18], |e_eta| < 0.015 m (Fig. 5: the Fig. 3 straight lines) and < 0.018 m "
                 "(Fig. 6: the Fig. 4 curves), position, after the FTPPC's T",
       method=Method.SIMULATION, expected=Verdict.NOT_REFUTED, reading=_FIG5_READING, replay=_replay_fig5("fig5.ppc"),
       validate=_validate_fig5("fig5.ppc", ("classic PPC",)), witness_shape=FIG5_SHAPE)
def check_fig5_ppc(ctx: RunContext) -> CheckResult:
    return fig5_ppc(ctx, claim_id=ctx.claim_id)


@claim(group="fig5-6", cost="expensive", tags=("share:fig5",), id="fig5.no-ppc", source="Fig. 5-6, section IV",
       statement="without PPC [19], |e_eta|_max > 0.025 m on the paper scenarios (largest reading: position norm "
                 "over the whole run)",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=_FIG5_READING,
       replay=_replay_fig5("fig5.no-ppc"),
       validate=_validate_fig5("fig5.no-ppc", ("no PPC",)), witness_shape=FIG5_SHAPE)
def check_fig5_no_ppc(ctx: RunContext) -> CheckResult:
    return fig5_no_ppc(ctx, claim_id=ctx.claim_id)


@claim(group="fig5-6", cost="expensive", tags=("share:fig5",), id="fig5.ordering", source="Fig. 5-6, section IV (conclusion)",
       statement="on each paper scenario the position error after T orders FTPPC < classic PPC < no PPC",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=_FIG5_READING,
       replay=_replay_fig5("fig5.ordering"),
       validate=_validate_fig5("fig5.ordering", ("FTPPC", "classic PPC", "no PPC")), witness_shape=FIG5_SHAPE)
def check_fig5_ordering(ctx: RunContext) -> CheckResult:
    return fig5_ordering(ctx, claim_id=ctx.claim_id)
