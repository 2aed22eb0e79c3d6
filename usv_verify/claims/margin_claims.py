"""Linearized robustness margins of the FTPPC autonomy loop (:mod:`usv_verify.analyses.margins`).

The paper states no margins; these claims measure the classical ones on the
scenario with a time-invariant settled motion, paper-fig3-pa1 (straight line
at constant heading, 0.05 m/s), and say what they find:

* ``margins.settled-stable`` -- the loop linearized about the settled motion
  is stable (a Lyapunov certificate whose robustness radius exceeds the
  estimated central-difference error: ``not-refuted``, strength ``numerical``:
  the Jacobian error is estimated, not bounded, and the Lyapunov equation is
  solved in floating point, so this is not a proof);
* ``margins.settled`` -- loop-at-a-time at the plant input the classical
  targets hold: gain factors in [1/2, 2] (6 dB both ways) and 30 deg of
  phase margin in every channel (``falsified`` with a replayable witness when
  a target is missed);
* ``margins.frozen-time`` -- the frozen-time linearizations along the
  transient (psi, psi_dot held) are stable;
* ``margins.sampled`` -- the sampled loop the simulator runs (ZOH plant,
  Euler controller) is stable at h = 2.5, 5, 10 ms, with the margins it keeps;
* ``margins.crosscheck`` -- every gain and delay margin agrees with
  closed-loop eigenvalues within the stated tolerance.

These are computations at points, not samples of a distribution: strength
``numerical`` throughout (no ``proved``: no rounding or Jacobian error is
bounded rigorously; an interval (arb) version would be needed for that), ``falsified`` with a witness that replays by
recomputing eigenvalues, ``not-refuted`` (``n_cases`` = the points or checks
computed) otherwise. Every check takes the design under test as a keyword
argument, so tests can inject a destabilized design.

Why one file (about 800 lines): the margins claims share one operating point, one linearization and one
loop model per call (cached in the run context), and each claim is a reading of the same
:mod:`usv_verify.analyses.margins` results; the analyses themselves live in that package.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from usv_verify.analyses.margins.crosscheck import DELAY_TOL, GAIN_SCAN_LIMIT, GAIN_TOL, CrossCheck, crosscheck
from usv_verify.analyses.margins.delays import PADE_ORDER
from usv_verify.analyses.margins.frequency_margins import LoopMargins, json_margin, loop_margins, sorted_poles
from usv_verify.analyses.margins.linearization import Linearization, linearize
from usv_verify.analyses.margins.loops import (CHANNELS, LoopModel, continuous_loop, is_stable, sampled_loop,
                                              stability_measure)
from usv_verify.analyses.margins.lyapunov import LyapunovCertificate, lyapunov_certificate
from usv_verify.analyses.margins.operating_point import OperatingPoint, equilibrium_point, trajectory_points
from usv_verify import scenarios as _scenarios
from usv_verify.model.controller import PAPER_DESIGN, FtppcDesign
from usv_verify.sim.simulator import Mode, SimOptions, simulate
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .context import RunContext, as_context
from .registry import Method, claim
from .runner import jsonable

__all__ = [
    "SCENARIO", "SETTLED_T", "PERIODS", "FROZEN_TIMES", "FROZEN_SCAN", "GAIN_TARGET", "PHASE_TARGET_DEG",
    "SettledStudy", "FrozenStudy", "FrozenRow", "settled_study", "frozen_study",
    "check_settled_stable", "check_settled_targets", "check_frozen_time", "check_sampled", "check_crosscheck",
]

SCENARIO = "paper-fig3-pa1"
#: the settled operating time (s): well after T = 9.18 s, where psi = psi_T and the line is straight
SETTLED_T = 30.0
#: sampling periods (s): the implementation's 2.5 ms and the two the prototype tried (I-19)
PERIODS = (0.0025, 0.005, 0.01)
#: frozen times with full margins, and the scan of frozen-time stability (s)
FROZEN_TIMES = (0.0, 3.0, 6.0, 9.0)
FROZEN_SCAN = tuple(float(t) for t in np.round(np.arange(0.0, 10.0, 0.25), 2))
#: the classical targets: gain factors in [1/GAIN_TARGET, GAIN_TARGET] (6 dB) and 30 deg of phase
GAIN_TARGET = 2.0
PHASE_TARGET_DEG = 30.0
#: horizon (s) of the simulations that accompany the sampled loops
SIM_T_FINAL = 15.0
READING = ("I-08", "I-11", "I-14", "I-15", "I-19", "I-32")


# -- the studies, computed once per design ---------------------------------------------------


@dataclass(frozen=True, kw_only=True, eq=False)
class SettledStudy:
    """Everything about the settled operating point: continuous and sampled loops.

    Only the linearization is computed up front; each loop, margin, check and
    certificate is computed the first time it is read and then kept (the
    claims need different parts: ``margins.settled`` only the continuous
    margins, ``margins.sampled`` the sampled loops, ``margins.crosscheck`` the
    eigenvalue checks), so a process that runs one claim pays for its part only.
    """

    point: OperatingPoint
    linearization: Linearization
    continuous: LoopModel
    #: the sampling periods of the sampled loops (a scenario file's: its controller period, twice, four times)
    periods: tuple[float, ...] = PERIODS

    @cached_property
    def continuous_margins(self) -> LoopMargins:
        return loop_margins(self.continuous)

    @cached_property
    def continuous_check(self) -> CrossCheck | None:
        cm = self.continuous_margins
        return crosscheck(self.continuous, cm) if cm.stable else None

    @cached_property
    def certificate(self) -> LyapunovCertificate:
        return lyapunov_certificate(self.continuous)

    @cached_property
    def sampled(self) -> tuple[LoopModel, ...]:
        return tuple(sampled_loop(self.linearization, h) for h in self.periods)

    @cached_property
    def sampled_margins(self) -> tuple[LoopMargins, ...]:
        return tuple(loop_margins(s) for s in self.sampled)

    @cached_property
    def sampled_checks(self) -> tuple[CrossCheck | None, ...]:
        return tuple(crosscheck(s, m) if m.stable else None for s, m in zip(self.sampled, self.sampled_margins))

    @cached_property
    def sampled_certificates(self) -> tuple[LyapunovCertificate, ...]:
        return tuple(lyapunov_certificate(s) for s in self.sampled)


@dataclass(frozen=True, kw_only=True)
class FrozenRow:
    """Stability of the frozen-time loops at one trajectory point.

    Measures as :func:`usv_verify.analyses.margins.loops.stability_measure` (continuous: max
    Re lambda, 1/s; sampled: max |z| - 1); ``*_kappa_frozen``: the continuous
    loop with the adaptation of eq. 22 switched off (``kappa_hat`` rows reduced
    to ``-b_bar kappa_hat``), which attributes an instability to it.
    """

    t: float
    continuous: float
    sampled: float
    continuous_kappa_frozen: float
    stable_continuous: bool
    stable_sampled: bool
    stable_kappa_frozen: bool
    worst_pole: complex


@dataclass(frozen=True, kw_only=True)
class FrozenStudy:
    """Frozen-time linearizations along the autonomy-mode transient (h = 2.5 ms)."""

    points: tuple[OperatingPoint, ...]
    rows: tuple[FrozenRow, ...]
    margins: tuple[tuple[LoopMargins, LoopMargins], ...]  # at FROZEN_TIMES: continuous, sampled 2.5 ms
    checks: tuple[tuple[CrossCheck | None, CrossCheck | None], ...]


#: the scenario the studies linearize (None: paper-fig3-pa1); set by :func:`using_scenario`
_ACTIVE = contextvars.ContextVar("usv_verify_margins_scenario", default=None)


@contextlib.contextmanager
def using_scenario(scenario):
    """Within this context the margin studies, checks and replays run on ``scenario`` (a user file's:
    its reference, vessel, design) instead of paper-fig3-pa1; ``None`` keeps the paper's."""
    token = _ACTIVE.set(scenario)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


def _on_scenario(fn):
    """``fn(..., scenario=None)``: run ``fn`` inside :func:`using_scenario` (default: the paper's)."""
    @functools.wraps(fn)
    def wrapper(*args, scenario=None, **kwargs):
        if scenario is None:
            return fn(*args, **kwargs)
        with using_scenario(scenario):
            return fn(*args, **kwargs)
    return wrapper


def _periods() -> tuple[float, ...]:
    """The sampling periods studied: :data:`PERIODS`, or a scenario file's controller period h, 2h and 4h."""
    sc = _ACTIVE.get()
    if sc is None:
        return PERIODS
    h = sc.dt * sc.control_every
    return (h, 2.0 * h, 4.0 * h)


def _sim_step() -> float:
    """The plant step of the accompanying simulations: 2.5 ms, or a scenario file's ``dt``."""
    sc = _ACTIVE.get()
    return 0.0025 if sc is None else sc.dt


def _active_design() -> FtppcDesign:
    sc = _ACTIVE.get()
    return PAPER_DESIGN if sc is None else sc.controller


def _cached(ctx: RunContext | None, kind: str, design, build):
    """``build()`` memoised in the run context ``ctx`` by kind, design and active scenario (by value); built
    afresh without a context (a replay) or for a design that cannot be keyed by value."""
    if ctx is None:
        return build()
    return ctx.cached(f"margins:{kind}", (design, _ACTIVE.get()), build)


def _scenario():
    sc = _ACTIVE.get()
    return _scenarios.get_scenario(SCENARIO) if sc is None else sc


def settled_study(design: FtppcDesign = PAPER_DESIGN, ctx: RunContext | None = None) -> SettledStudy:
    """Linearize paper-fig3-pa1 at its settled motion; margins follow on demand (cached per design in the
    run context ``ctx``, when one is given)."""

    def build():
        point = equilibrium_point(_scenario(), SETTLED_T, design=design)
        lin = linearize(point)
        return SettledStudy(point=point, linearization=lin, continuous=continuous_loop(lin), periods=_periods())

    return _cached(ctx, "settled", design, build)


def _kappa_frozen(A: np.ndarray, b_bar: float) -> np.ndarray:
    """``A`` with the adaptation of eq. 22 switched off (kappa rows: ``-b_bar kappa`` only)."""
    A = A.copy()
    A[9:12, :] = 0.0
    A[9:12, 9:12] = -b_bar * np.eye(3)
    return A


def frozen_study(design: FtppcDesign = PAPER_DESIGN, ctx: RunContext | None = None) -> FrozenStudy:
    """Frozen-time linearizations on the paper-fig3-pa1 transient (cached per design)."""

    def build():
        sc = _scenario()
        times = sorted(set(FROZEN_SCAN) | set(FROZEN_TIMES))
        active = _ACTIVE.get()
        opts = None if active is None else SimOptions(t_final=max(times), dt=active.dt,
                                                      control_every=active.control_every)
        pts = trajectory_points(sc, times, design=design, options=opts)
        rows, margins, checks = [], [], []
        for p in pts:
            lin = linearize(p)
            A = lin.closed_loop
            ev = np.linalg.eigvals(A)
            samp = sampled_loop(lin, _periods()[0])
            Ak = _kappa_frozen(A, design.filt.b_bar)
            rows.append(FrozenRow(
                t=p.t, continuous=float(ev.real.max()), sampled=stability_measure(samp.closed_loop(), samp.dt),
                continuous_kappa_frozen=stability_measure(Ak, 0.0), stable_continuous=is_stable(A, 0.0),
                stable_sampled=is_stable(samp.closed_loop(), samp.dt), stable_kappa_frozen=is_stable(Ak, 0.0),
                worst_pole=complex(ev[int(np.argmax(ev.real))])))
            if any(abs(p.t - t) < 1e-9 for t in FROZEN_TIMES):
                cont = continuous_loop(lin)
                pair = (loop_margins(cont, multiloop=False), loop_margins(samp, multiloop=False))
                margins.append(pair)
                checks.append(tuple(crosscheck(mod, m) if m.stable else None
                                    for mod, m in zip((cont, samp), pair)))
        return FrozenStudy(points=tuple(pts), rows=tuple(rows), margins=tuple(margins), checks=tuple(checks))

    return _cached(ctx, "frozen", design, build)


# -- JSON helpers ----------------------------------------------------------------------------


def _point_json(p: OperatingPoint) -> dict:
    return jsonable({
        "label": p.label, "kind": p.kind.value, "t": p.t, "e_eta": p.e_eta, "V": p.V,
        "e_V": p.V - p.alpha_c, "kappa_hat": p.kappa_hat, "Mhat_max_abs": float(np.abs(p.Mhat).max()),
        "tau": p.tau, "psi_eta": p.psi_eta, "psi_eta_dot": p.psi_eta_dot, "psi_V": p.psi_V,
        "residual": p.residual, "notes": list(p.notes),
    })


def _pole(z: complex) -> list[float]:
    return [float(z.real), float(z.imag)]


def _margin_row(m: LoopMargins) -> dict:
    """The per-channel numbers a reader wants first."""
    return {
        "loop": m.label, "stable": m.stable, "stability_measure": m.stability_measure,
        "min_damping": m.min_damping, "w_min_damping": m.w_min_damping,
        "channels": {c.channel: {
            "gain_margin": json_margin(c.gain_margin), "gain_margin_low": json_margin(c.gain_margin_low),
            "gain_margin_low_db": json_margin(c.gain_margin_low_db), "phase_margin_deg": json_margin(c.phase_margin_deg),
            "w_gain_cross": c.w_gain_cross, "w_phase_cross_low": c.w_phase_cross_low,
            "delay_margin_ms": json_margin(c.delay_margin_s * 1e3), "delay_margin_samples": json_margin(c.delay_margin_samples),
            "disk_alpha": c.disk_margin_alpha, "disk_gain_range": [json_margin(g) for g in c.disk_gain_range],
            "disk_phase_deg": json_margin(c.disk_phase_deg),
        } for c in m.channels},
        "multiloop_disk_alpha": None if m.multiloop_disk is None else
        [m.multiloop_disk.alpha_lower, m.multiloop_disk.alpha_upper],
    }


#: why a Lyapunov certificate here is numerical evidence, not a proof (said in the summary and evidence)
NUMERICAL_ONLY = ("numerical, not proved: the Jacobian comes from central differences whose error is "
                  "estimated, not bounded, and P is computed in floating point without interval enclosure")


def _result(claim_id: str, verdict: Verdict, summary: str, evidence: dict, witness: dict | None = None) -> CheckResult:
    """A CheckResult whose evidence and witness are plain JSON (numpy scalars, inf and tuples converted);
    strength ``numerical`` (nothing here is a validated computation)."""
    return CheckResult(claim_id=claim_id, verdict=verdict, summary=summary, evidence=jsonable(evidence),
                       witness=None if witness is None else jsonable(witness), strength=Strength.NUMERICAL)


def _witness(claim_id: str, inp: dict, message: str) -> dict:
    return {"claim_id": claim_id, "input": jsonable(inp), "message": message,
            "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"}


# -- margins.settled-stable ------------------------------------------------------------------


@_on_scenario
def check_settled_stable(run=None, *, design: FtppcDesign = PAPER_DESIGN, trajectory: bool = True) -> CheckResult:
    ctx = as_context(run)
    cid = ctx.claim_id or "margins.settled-stable"
    st = settled_study(design, ctx)
    cm, cert = st.continuous_margins, st.certificate
    poles = sorted_poles(cm.closed_loop_poles)
    ev = {
        "operating_point": _point_json(st.point),
        "closed_loop_poles": [_pole(z) for z in poles],
        "spectral_abscissa": cm.stability_measure, "min_damping": cm.min_damping,
        "w_min_damping": cm.w_min_damping, "certificate": cert.to_json(),
        "jacobian_step_rel": st.linearization.step, "n_cases": 1,
        "domain": f"{_scenario().name}, relative equilibrium at t = {SETTLED_T:g} s (psi = psi_T), 21 states",
    }
    if trajectory:
        ev["trajectory_check"] = _cached(ctx, "trajectory", design, lambda: _trajectory_distance(design, st.point))
    if not cm.stable:
        z = poles[0]
        return _result(cid, Verdict.FALSIFIED,
                       summary=f"the settled linearized loop is unstable: eigenvalue {z.real:+.4g} {z.imag:+.4g}j 1/s",
                       evidence=ev,
                       witness=_witness(cid, {"design": design.name, "t": SETTLED_T, "eigenvalue": _pole(z)},
                                        "closed-loop eigenvalue in the closed right half plane"))
    summary = (f"stable: spectral abscissa {cm.stability_measure:.4f} 1/s, least damping "
               f"{cm.min_damping:.3f} at {cm.w_min_damping:.2f} rad/s; Lyapunov radius {cert.radius:.2e} vs "
               f"estimated Jacobian error {cert.jacobian_error:.1e}")
    if cert.certified:
        return _result(cid, Verdict.NOT_REFUTED, summary=f"{summary} [{NUMERICAL_ONLY}]",
                       evidence={**ev, "strength_note": NUMERICAL_ONLY})
    return _result(cid, Verdict.INCONCLUSIVE,
                   summary=summary + " (radius not above the safety factor: not certified)", evidence=ev)


def _trajectory_distance(design: FtppcDesign, point: OperatingPoint) -> dict:
    """How far the simulated trajectory (h = 2.5 ms) is from the equilibrium at SETTLED_T."""
    sc = _scenario()
    every = 1 if _ACTIVE.get() is None else sc.control_every
    res = simulate(sc.problem(controller=design), Mode.AUTO,
                   SimOptions(t_final=SETTLED_T, dt=_sim_step(), control_every=every, keep_series=False))
    if res.status[0].value != "ok":
        return {"status": res.status[0].value, "message": res.messages[0]}
    eta, V = res.summary.final_eta[0], res.summary.final_V[0]
    e_sim = eta - point.eta_d
    e_sim[2] = (e_sim[2] + np.pi) % (2 * np.pi) - np.pi
    return jsonable({
        "status": "ok", "t": SETTLED_T, "e_eta_simulated": e_sim, "e_eta_equilibrium": point.e_eta,
        "max_abs_difference_over_psi": float(np.max(np.abs(e_sim - point.e_eta) / point.psi_eta)),
        "V_difference_max": float(np.max(np.abs(V - point.V))),
        "note": "the simulated error decays towards the equilibrium at the slowest closed-loop rate "
                "(spectral abscissa); it is not there yet, only close relative to psi_T",
    })


@_on_scenario
def _replay_settled_stable(witness: dict) -> CheckResult:
    """Recompute the settled linearization's closed-loop eigenvalues (the active scenario's design)."""
    cid = witness["claim_id"]
    cm = settled_study(_active_design()).continuous_margins
    z = sorted_poles(cm.closed_loop_poles)[0]
    if cm.stable:
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                           evidence={"n_cases": 1, "spectral_abscissa": cm.stability_measure},
                           summary=f"replayed: the settled loop is stable (spectral abscissa {cm.stability_measure:+.4g})")
    return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                       evidence={"spectral_abscissa": cm.stability_measure},
                       summary=f"replayed: the settled linearized loop is unstable: eigenvalue {z.real:+.4g} "
                               f"{z.imag:+.4g}j 1/s")


@claim(group="margins", cost="medium", tags=("share:margins",), id="margins.settled-stable", source="Theorem 1 (linearized about the settled motion of paper-fig3-pa1)",
       statement="the closed loop of plant and FTPPC controller (21 states), linearized about the settled "
                 "straight-line motion of paper-fig3-pa1 (t = 30 s > T, psi = psi_T), is asymptotically "
                 "stable; a Lyapunov certificate covers every matrix within its radius of the computed Jacobian",
       method=Method.LINEARIZATION, expected=Verdict.NOT_REFUTED, reading=READING, replay=_replay_settled_stable)
def _settled_stable(ctx):
    return check_settled_stable(ctx)


# -- margins.settled --------------------------------------------------------------------------


@_on_scenario
def _replay_gain(witness: dict) -> CheckResult:
    """Recompute the closed-loop eigenvalues with one channel's loop gain scaled (paper design)."""
    inp = witness["input"]
    st = settled_study(_active_design())
    ch = st.continuous.channel(CHANNELS.index(inp["channel"]))
    k = float(inp["gain_factor"])
    A = ch.closed_loop(k)
    meas = stability_measure(A, 0.0)
    cid = witness["claim_id"]
    if is_stable(A, 0.0):
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                           evidence={"n_cases": 1, "measure": meas},
                           summary=f"replayed: gain factor {k:g} on {inp['channel']} keeps the loop stable")
    return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                       evidence={"measure": meas},
                       summary=f"replayed: gain factor {k:g} on {inp['channel']}: spectral abscissa {meas:+.4g} 1/s")


@_on_scenario
def check_settled_targets(run=None, *, design: FtppcDesign = PAPER_DESIGN) -> CheckResult:
    ctx = as_context(run)
    cid = ctx.claim_id or "margins.settled"
    st = settled_study(design, ctx)
    cm = st.continuous_margins
    ev = {
        "targets": {"gain_factor_range": [1.0 / GAIN_TARGET, GAIN_TARGET],
                    "gain_margin_db": 20 * math.log10(GAIN_TARGET),
                    "phase_margin_deg": PHASE_TARGET_DEG,
                    "reading": "6 dB both ways (the cut channels of sway and yaw, and surge with its integrator, are "
                               "conditionally stable, so a gain drop matters as much as a rise)"},
        "convention": "loop broken at the plant input, L = K P, negative feedback u = -y = tau; loop-at-a-time",
        "continuous": cm.to_json(), "summary_table": _margin_row(cm),
        "n_cases": 3, "domain": f"{_scenario().name} settled at t = {SETTLED_T:g} s, 3 channels (surge, sway, yaw)",
    }
    if not cm.stable:
        return _result(cid, Verdict.FALSIFIED, evidence=ev,
                       summary="the nominal settled loop is unstable: no margin at all",
                       witness=_witness(cid, {"channel": CHANNELS[0], "gain_factor": 1.0},
                                        "nominal loop unstable"))
    misses = []
    for c in cm.channels:
        if c.gain_margin_low > 1.0 / GAIN_TARGET:
            misses.append((c.gain_margin_low * GAIN_TARGET, c, "low", 1.0 / GAIN_TARGET))
        if c.gain_margin < GAIN_TARGET:
            misses.append((GAIN_TARGET / c.gain_margin, c, "high", GAIN_TARGET))
        if c.phase_margin_deg < PHASE_TARGET_DEG:
            misses.append((math.inf, c, "phase", None))
    table = "; ".join(f"{c.channel}: GM [{c.gain_margin_low:.3f}, {c.gain_margin:.3g}] "
                      f"({c.gain_margin_low_db:+.2f} dB), PM {c.phase_margin_deg:.1f} deg, "
                      f"disk {c.disk_gain_range[0]:.3f}..{c.disk_gain_range[1]:.3f} / {c.disk_phase_deg:.1f} deg"
                      for c in cm.channels)
    if not misses:
        return _result(cid, Verdict.NOT_REFUTED, evidence=ev,
                       summary=f"targets met in every channel: {table}")
    _, worst, kind, k = max(misses, key=lambda m: m[0])
    if kind == "phase":
        return _result(cid, Verdict.FALSIFIED, evidence=ev,
                       summary=f"phase margin below {PHASE_TARGET_DEG:g} deg: {table}",
                       witness=_witness(cid, {"channel": worst.channel, "phase_margin_deg": worst.phase_margin_deg},
                                        "phase margin below target"))
    ch = st.continuous.channel(CHANNELS.index(worst.channel))
    A = ch.closed_loop(k)
    z = sorted_poles(np.linalg.eigvals(A))[0]
    ev["witness_eigenvalue"] = _pole(z)
    lows = ", ".join(f"{c.channel} {c.gain_margin_low:.3f} ({c.gain_margin_low_db:+.2f} dB)" for c in cm.channels)
    summary = (f"a gain factor of {k:g} in the {worst.channel} channel alone destabilizes the settled loop "
               f"(eigenvalue {z.real:+.3g} {z.imag:+.3g}j); lower gain margins {lows}; {table}")
    return _result(cid, Verdict.FALSIFIED, summary, ev,
                   _witness(cid, {"channel": worst.channel, "gain_factor": k, "design": design.name},
                            f"closed-loop eigenvalue {z.real:+.4g} {z.imag:+.4g}j at gain factor {k:g}"))


@claim(group="margins", cost="medium", tags=("share:margins",), id="margins.settled", source="not in the paper (classical engineering targets; Skogestad & Postlethwaite 2.4)",
       statement="loop-at-a-time at the plant input, the settled continuous loop of paper-fig3-pa1 tolerates gain "
                 "factors in [1/2, 2] (6 dB both ways) and has at least 30 deg of phase margin in every channel",
       method=Method.LINEARIZATION, expected=Verdict.FALSIFIED, reading=READING, replay=_replay_gain)
def _settled_targets(ctx):
    return check_settled_targets(ctx)


# -- margins.frozen-time ----------------------------------------------------------------------


@_on_scenario
def _replay_frozen(witness: dict) -> CheckResult:
    inp = witness["input"]
    cid = witness["claim_id"]
    active = _ACTIVE.get()
    opts = None if active is None else SimOptions(t_final=max(float(inp["t"]), 0.01), dt=active.dt,
                                                  control_every=active.control_every)
    p, = trajectory_points(_scenario(), [float(inp["t"])], options=opts)
    lin = linearize(p)
    dt = float(inp["dt"])
    A = lin.closed_loop if dt == 0 else sampled_loop(lin, dt).closed_loop()
    meas = stability_measure(A, dt)
    if is_stable(A, dt):
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                           evidence={"n_cases": 1, "measure": meas},
                           summary=f"replayed: the frozen loop at t = {p.t:g} s is stable")
    return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                       evidence={"measure": meas},
                       summary=f"replayed: the frozen loop at t = {p.t:g} s (dt = {dt:g}) has measure {meas:+.4g}")


@_on_scenario
def check_frozen_time(run=None, *, design: FtppcDesign = PAPER_DESIGN) -> CheckResult:
    ctx = as_context(run)
    cid = ctx.claim_id or "margins.frozen-time"
    fs = frozen_study(design, ctx)
    rows = []
    for p, r in zip(fs.points, fs.rows):
        rows.append({"t": r.t, "psi_eta": float(p.psi_eta[0]),
                     "max_abs_z_eta": float(np.max(np.abs(np.tan(0.5 * np.pi * p.e_eta / p.psi_eta)))),
                     "continuous_abscissa": r.continuous, "sampled_2p5ms_measure": r.sampled,
                     "continuous_abscissa_kappa_frozen": r.continuous_kappa_frozen,
                     "stable": [r.stable_continuous, r.stable_sampled, r.stable_kappa_frozen],
                     "worst_pole": _pole(r.worst_pole), "residual": p.residual})
    bad_c = [row for row, r in zip(rows, fs.rows) if not r.stable_continuous]
    bad_s = [row for row, r in zip(rows, fs.rows) if not r.stable_sampled]
    bad_k = [row for row, r in zip(rows, fs.rows) if not r.stable_kappa_frozen]
    at_times = [{"t": m_c.operating_point.t, "continuous": _margin_row(m_c), "sampled_2p5ms": _margin_row(m_s),
                 "crosscheck_agrees": [None if c is None else c.agrees for c in chk]}
                for (m_c, m_s), chk in zip(fs.margins, fs.checks)]
    n = len(rows)
    ev = {
        "n_cases": 2 * n, "domain": f"{_scenario().name} autonomy-mode trajectory (h = 2.5 ms), frozen times "
                                    f"{FROZEN_SCAN[0]:g}..{FROZEN_SCAN[-1]:g} s every 0.25 s; continuous and sampled",
        "scan": rows, "margins_at": at_times,
        "unstable_continuous_times": [r["t"] for r in bad_c],
        "unstable_sampled_times": [r["t"] for r in bad_s],
        "unstable_with_kappa_adaptation_frozen": [r["t"] for r in bad_k],
        "caveat": "frozen-time stability neither implies nor is implied by stability of the time-varying, "
                  "nonlinear loop; the simulated trajectory itself stays inside the funnel at 2.5 ms",
    }
    if not bad_c and not bad_s:
        return _result(cid, Verdict.NOT_REFUTED, evidence=ev,
                       summary=f"every frozen-time loop stable at {n} times (continuous and 2.5 ms)")
    first = (bad_c or bad_s)[0]
    dt = 0.0 if bad_c else _periods()[0]
    z = first["worst_pole"]
    summary = (f"frozen-time loops unstable at {len(bad_c)}/{n} times (continuous: {_span(bad_c)}) and "
               f"{len(bad_s)}/{n} (2.5 ms: {_span(bad_s)}); first at t = {first['t']:g} s, eigenvalue "
               f"{z[0]:+.3g} {z[1]:+.3g}j; with the kappa adaptation of eq. 22 frozen {len(bad_k)} unstable. "
               f"Not a contradiction of Theorem 1 (time-varying loop), but no frozen-time argument backs the transient")
    return _result(cid, Verdict.FALSIFIED, summary, ev,
                   _witness(cid, {"t": first["t"], "dt": dt, "design": design.name},
                            f"frozen-time linearization unstable at t = {first['t']:g} s"))


def _span(rows) -> str:
    if not rows:
        return "none"
    return ", ".join(f"{r['t']:g}" for r in rows) + " s"


@claim(group="margins", cost="expensive", tags=("share:margins",), id="margins.frozen-time", source="Theorem 1 (frozen-time linearizations on the shrinking envelope)",
       statement="along the autonomy-mode transient of paper-fig3-pa1 (h = 2.5 ms), the loop linearized at "
                 "frozen times (psi, psi_dot held; every 0.25 s on [0, 9.75] s) is stable, continuous and "
                 "sampled; margins at t = 0, 3, 6, 9 s are in the evidence",
       method=Method.LINEARIZATION, expected=Verdict.FALSIFIED, reading=READING + ("I-06",),
       replay=_replay_frozen)
def _frozen_time(ctx):
    return check_frozen_time(ctx)


# -- margins.sampled --------------------------------------------------------------------------


def _critical_period(lin: Linearization, lo: float, hi: float) -> float | None:
    """The sampling period at which the settled sampled loop loses stability (bisection), None if above ``hi``."""
    def stable(h):
        return is_stable(sampled_loop(lin, h).closed_loop(), h)

    if not stable(lo):
        return lo
    if stable(hi):
        return None
    while hi - lo > 1e-7:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def _costs(cont: LoopMargins, samp: LoopMargins) -> dict:
    out = {}
    for c, s in zip(cont.channels, samp.channels):
        out[c.channel] = {
            "phase_margin_lost_deg": c.phase_margin_deg - s.phase_margin_deg,
            "gain_margin_low_change": s.gain_margin_low - c.gain_margin_low,
            "gain_margin_high": [json_margin(c.gain_margin), json_margin(s.gain_margin)],
            "delay_margin_lost_ms": (c.delay_margin_s - s.delay_margin_s) * 1e3,
            "disk_alpha_lost": c.disk_margin_alpha - s.disk_margin_alpha,
        }
    out["spectral_abscissa_equivalent"] = [cont.stability_measure,
                                           math.log1p(samp.stability_measure) / samp.dt]
    return out


@_on_scenario
def check_sampled(run=None, *, design: FtppcDesign = PAPER_DESIGN, simulations: bool = True) -> CheckResult:
    ctx = as_context(run)
    cid = ctx.claim_id or "margins.sampled"
    st = settled_study(design, ctx)
    per = []
    periods = st.periods
    for h, m, cert in zip(periods, st.sampled_margins, st.sampled_certificates):
        per.append({"h_ms": h * 1e3, "stable": m.stable, "certificate": cert.to_json(), "margins": _margin_row(m),
                    "cost_vs_continuous": _costs(st.continuous_margins, m)})
    h_crit = _critical_period(st.linearization, periods[-1], max(0.1, 2 * periods[-1]))
    ev = {"n_cases": len(periods), "domain": f"{_scenario().name} settled at t = {SETTLED_T:g} s, h in "
                                             f"{[h * 1e3 for h in periods]} ms",
          "loop": "ZOH plant (exact exp(A_p h)), controller states Euler-updated, tau from the sampled state "
                  "without computational delay (the simulator's loop)",
          "continuous": _margin_row(st.continuous_margins), "sampled": per,
          "critical_period_ms": None if h_crit is None else h_crit * 1e3}
    if simulations:
        ev["simulations"] = _cached(ctx, "simulations", design, lambda: _simulations(design))
        ev["frozen_near_T_at_5ms"] = _cached(ctx, "frozen-5ms", design, lambda: _frozen_near_T(design))
    bad = [i for i, p in enumerate(per) if not p["stable"]]
    if bad:
        h, m = periods[bad[0]], st.sampled_margins[bad[0]]
        z = m.closed_loop_poles[int(np.argmax(np.abs(m.closed_loop_poles)))]
        return _result(cid, Verdict.FALSIFIED, evidence=ev,
                       summary=f"the settled sampled loop is unstable at h = {h * 1e3:g} ms (|z| = {abs(z):.6f})",
                       witness=_witness(cid, {"h": h, "design": design.name, "pole": _pole(z)},
                                        "sampled loop unstable"))
    c0 = st.continuous_margins.channels
    s0 = st.sampled_margins[0].channels
    sims = ev.get("simulations", {})
    sim_txt = "; simulator: " + ", ".join(f"{k} {v['status']}" + (f" at {v['t_stop']:.3f} s" if v.get("t_stop") else "")
                                          for k, v in sims.items()) if sims else ""
    summary = ("stable at h = " + ", ".join(f"{h * 1e3:g}" for h in periods) + " ms (critical period "
               + ("> 100 ms" if h_crit is None else f"{h_crit * 1e3:.2f} ms") + "); at 2.5 ms sampling costs "
               + ", ".join(f"{c.channel} {c.phase_margin_deg - s.phase_margin_deg:.1f} deg PM, lower GM "
                           f"{c.gain_margin_low:.3f}->{s.gain_margin_low:.3f}" for c, s in zip(c0, s0))
               + sim_txt)
    certified = all(c.certified for c in st.sampled_certificates)
    if certified:
        return _result(cid, Verdict.NOT_REFUTED, evidence={**ev, "strength_note": NUMERICAL_ONLY},
                       summary=summary + " (linear stability of the settled loop only: the barrier breach "
                                         f"at 5/10 ms is a transient, nonlinear effect) [{NUMERICAL_ONLY}]")
    return _result(cid, Verdict.INCONCLUSIVE, evidence=ev,
                   summary=summary + " (a Lyapunov certificate did not clear its safety factor)")


def _simulations(design: FtppcDesign) -> dict:
    sc = _scenario()
    out = {}
    dt = _sim_step()
    t_final = SIM_T_FINAL if _ACTIVE.get() is None else sc.t_final
    for h in _periods():
        every = max(1, int(round(h / dt)))
        r = simulate(sc.problem(controller=design), Mode.AUTO,
                     SimOptions(t_final=t_final, dt=dt, control_every=every, keep_series=False))
        t_stop = float(r.t_stop[0])
        out[f"{h * 1e3:g} ms"] = jsonable({
            "status": r.status[0].value, "message": r.messages[0],
            "t_stop": t_stop if math.isfinite(t_stop) else None,
            "max_abs_z_eta": float(r.summary.max_abs_z_eta[0]),
        })
    return out


def _frozen_near_T(design: FtppcDesign) -> dict:
    """Frozen-time stability on the 5 ms trajectory just before its breach (I-19: 9.645 s)."""
    sc = _scenario()
    times = [round(t, 2) for t in np.arange(8.8, 9.61, 0.1)]
    try:
        pts = trajectory_points(sc, times, design=design,
                                   options=SimOptions(t_final=times[-1], control_every=2))
    except Exception as err:  # the trajectory may stop earlier for another design: report, do not fail
        return {"error": f"{type(err).__name__}: {err}"}
    rows = []
    for p in pts:
        lin = linearize(p)
        s5 = sampled_loop(lin, 0.005)
        rows.append({"t": p.t, "max_e_over_psi": float(np.max(np.abs(p.e_eta / p.psi_eta))),
                     "continuous_abscissa": stability_measure(lin.closed_loop, 0.0),
                     "sampled_5ms_measure": stability_measure(s5.closed_loop(), 0.005)})
    return {"rows": rows, "note": "frozen-time linearizations about the 5 ms trajectory near T; "
                                  "positive measures: the local loop is unstable where |e|/psi grows"}


@_on_scenario
def _replay_sampled(witness: dict) -> CheckResult:
    """Re-sample the settled linearization at the witness's period ``h`` and test stability again."""
    cid = witness["claim_id"]
    h = float(witness["input"]["h"])
    st = settled_study(_active_design())
    A = sampled_loop(st.linearization, h).closed_loop()
    meas = stability_measure(A, h)
    if is_stable(A, h):
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                           evidence={"n_cases": 1, "measure": meas},
                           summary=f"replayed: the settled sampled loop is stable at h = {h * 1e3:g} ms")
    return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                       evidence={"measure": meas},
                       summary=f"replayed: the settled sampled loop is unstable at h = {h * 1e3:g} ms "
                               f"(max |z| - 1 = {meas:+.4g})")


@_on_scenario
def _replay_crosscheck(witness: dict) -> CheckResult:
    """Recompute every cross-check and look for the witness's disagreement (loop, channel, quantity)."""
    cid = witness["claim_id"]
    inp = witness["input"]
    again = check_crosscheck(None, design=_active_design())
    rows = again.evidence.get("disagreements", []) if again.verdict is Verdict.FALSIFIED else []
    hit = [r for r in rows if (r.get("loop"), r.get("channel"), r.get("quantity")) ==
           (inp.get("loop"), inp.get("channel"), inp.get("quantity"))]
    if hit:
        return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                           evidence={"disagreement": hit[0]},
                           summary=f"replayed: {inp.get('loop')} {inp.get('channel')} {inp.get('quantity')} still "
                                   f"disagrees with the eigenvalues")
    return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                       evidence={"n_cases": 1}, summary="replayed: that margin now agrees with the eigenvalues")


@claim(group="margins", cost="medium", tags=("share:margins",), id="margins.sampled", source="implementation (I-19: sampled at 2.5 ms, ZOH, Euler)",
       statement="the loop the simulator runs (ZOH plant, Euler-updated controller), linearized about the settled "
                 "straight line of paper-fig3-pa1, is stable at h = 2.5, 5 and 10 ms; the evidence gives its "
                 "margins and what sampling costs against the continuous loop",
       method=Method.LINEARIZATION, expected=Verdict.NOT_REFUTED, reading=READING, replay=_replay_sampled)
def _sampled(ctx):
    return check_sampled(ctx)


# -- margins.crosscheck -----------------------------------------------------------------------


@_on_scenario
def check_crosscheck(run=None, *, design: FtppcDesign = PAPER_DESIGN, frozen: bool = True) -> CheckResult:
    ctx = as_context(run)
    cid = ctx.claim_id or "margins.crosscheck"
    st = settled_study(design, ctx)
    checks = [st.continuous_check, *st.sampled_checks]
    if frozen:
        fs = frozen_study(design, ctx)
        checks += [c for pair in fs.checks for c in pair]
    done = [c for c in checks if c is not None]
    skipped = len(checks) - len(done)
    flat = [(c, k) for c in done for k in c.checks]
    bad = [(c, k) for c, k in flat if not k.agrees]
    ev = {
        "n_cases": len(flat), "domain": f"{len(done)} stable loops x 3 channels x (upper gain, lower gain, delay); "
                                        f"{skipped} nominally unstable loops skipped",
        "tolerance": {"gain": GAIN_TOL, "delay_continuous": DELAY_TOL, "delay_sampled": "one sample",
                      "pade_order": PADE_ORDER, "gain_scan_limit": GAIN_SCAN_LIMIT,
                      "stability": "eigenvalues more than 1e3 eps ||A||_F inside the boundary"},
        "max_relative_gain_disagreement": max((abs(k.eigen_value - k.value) / k.value for _, k in flat
                                               if k.quantity.startswith("gain") and 0 < k.value < math.inf
                                               and math.isfinite(k.eigen_value)), default=0.0),
        "max_relative_delay_disagreement": max((abs(k.eigen_value - k.value) / k.value for c, k in flat
                                                if k.quantity == "delay_margin" and c.dt == 0
                                                and math.isfinite(k.value)), default=0.0),
        "max_pade_phase_error_rad": max((c.pade_phase_error for c in done if c.pade_phase_error is not None),
                                        default=None),
        "loops": [{"label": c.label, "agrees": c.agrees} for c in done],
    }
    if not flat:
        return _result(cid, Verdict.INCONCLUSIVE, "no nominally stable loop: no margin to cross-check", ev)
    if bad:
        c, k = bad[0]
        ev["disagreements"] = [dict(loop=c.label, **k.to_json()) for c, k in bad]
        summary = (f"{len(bad)}/{len(flat)} margins disagree with eigenvalues; first: {c.label}, "
                   f"{k.channel} {k.quantity}: {k.detail}")
        inp = {"loop": c.label, "channel": k.channel, "quantity": k.quantity, "value": k.value,
               "eigen_value": k.eigen_value}
        return _result(cid, Verdict.FALSIFIED, summary, ev, _witness(cid, inp, k.detail))
    summary = (f"all {len(flat)} margins of {len(done)} loops agree with closed-loop eigenvalues (gain probes "
               f"x(1 -+ {GAIN_TOL:g}), delays x(1 -+ {DELAY_TOL:g}) with Pade({PADE_ORDER}) or +-1 "
               f"sample); eigenvalue-only boundaries within {ev['max_relative_gain_disagreement']:.1e} (gain), "
               f"{ev['max_relative_delay_disagreement']:.1e} (delay)")
    return _result(cid, Verdict.NOT_REFUTED, summary, ev)


@claim(group="margins", cost="expensive", tags=("share:margins",), id="margins.crosscheck", source="consistency of usv_verify.analyses.margins (no paper statement)",
       statement="every loop-at-a-time gain and delay margin computed from the frequency response (settled "
                 "continuous and sampled loops, stable frozen-time loops) agrees with closed-loop eigenvalues: "
                 "stable just inside the margin, on or over the boundary just outside, and the eigenvalue-only "
                 "boundary within the stated tolerance",
       method=Method.LINEARIZATION, expected=Verdict.NOT_REFUTED, reading=(), replay=_replay_crosscheck)
def _crosscheck(ctx):
    return check_crosscheck(ctx)
