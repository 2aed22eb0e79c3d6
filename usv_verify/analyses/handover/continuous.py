"""Continuous-time holds: the same hold integrated by DOP853 with the controller inside the right-hand side.

:func:`hold_continuous` (and :func:`hold_continuous_many`, batched) integrates the 21-state loop of
:class:`usv_verify.sim.continuous.ClosedLoop` from each hand-over state, the first exit located by an event:
compiled (:func:`usv_verify.sim.compiled_holds.run_holds`, read back by :func:`_outcome_of`) or, as the
reference, ``solve_ivp`` (:func:`_hold_continuous_ivp`). One :class:`ContinuousOutcome` per hold; the
limits of the check are :data:`GRID_DT`, :data:`MAX_NFEV` and :data:`AFTER_EXIT` (read here at call time:
patch them on this module).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from usv_verify.errors import coerce_enum
from usv_verify.model.controller import tracking_error
from usv_verify.model.handover_readings import HandoverReading, NearestShrunkenTarget
from usv_verify.model.plant import body_to_earth
from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim import compiled_holds as _CH
from usv_verify.sim.closed_loop import pack
from usv_verify.sim.compiled_holds import choose_integrator, run_holds
from usv_verify.sim.continuous import ClosedLoop
from usv_verify.sim.simulator import Status

from .budget import actuator_limits, face_label, safe_set_test
from .sampled import _settled
from .states import HandoverState, stack_states

__all__ = ["ContinuousOutcome", "GRID_DT", "MAX_NFEV", "AFTER_EXIT", "hold_continuous", "hold_continuous_many"]


@dataclass(frozen=True)
class ContinuousOutcome:
    """One hold integrated in continuous time (DOP853, rtol 1e-8: compiled or ``solve_ivp``); times relative (s).

    ``status``: ``OK``, ``BARRIER_BREACHED``, ``PRECONDITION_FAILED`` or ``SOLVER_FAILED``."""

    status: Status
    message: str
    min_margin: float
    t_min: float
    face_min: str
    exit_time: float | None
    exit_face: str | None
    peak_speed: float
    recovered_at: float | None
    t_end: float
    nfev: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    @property
    def exits(self) -> bool:
        return self.min_margin < 0 or self.status is Status.BARRIER_BREACHED

    @property
    def depth(self) -> float:
        return max(0.0, -self.min_margin)

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in ("status", "message", "min_margin", "t_min", "face_min", "exit_time",
                                           "exit_face", "peak_speed", "recovered_at", "t_end", "nfev")}
        d["status"], d["depth"] = self.status.value, self.depth
        return d


class _TooManyEvaluations(RuntimeError):
    pass


#: spacing (s) of the grid on which the continuous solution is checked (beside the solver's own steps)
GRID_DT = 0.0005
#: the continuous check stops after this many right-hand-side evaluations (status ``solver_failed``)
MAX_NFEV = 20_000
#: after its first exit a continuous hold runs on at most this long (s) for the depth of the excursion
AFTER_EXIT = 1.0


def hold_continuous(sc: Scenario, reading: HandoverReading, state: HandoverState, cstate: dict, target,
                    hold: float, *, design=None, integrator: str | None = None) -> ContinuousOutcome:
    """The hold of one state in continuous time, in chunks of 0.5 s; it stops at the horizon, when the
    vessel has recovered, once it has left P_a and is back inside at the end of a chunk, or
    :data:`AFTER_EXIT` s after its first exit (the depth is that of the excursion up to there), or after
    :data:`MAX_NFEV` right-hand-side evaluations (``solver_failed``).

    ``integrator`` (:data:`usv_verify.sim.compiled_holds.INTEGRATORS`; None: the enclosing
    :func:`~usv_verify.sim.compiled_holds.preferred_integrator`, else ``auto``): ``compiled`` runs the
    same algorithm in machine code (:func:`hold_continuous_many`), ``solve_ivp`` is the reference."""
    tg = None if target is None else np.asarray(target)[None]
    return hold_continuous_many(sc, reading, [state], [cstate], tg, hold, design=design, integrator=integrator)[0]


def hold_continuous_many(sc: Scenario, reading: HandoverReading, states: list[HandoverState], cstates: list[dict],
                         targets, hold: float, *, design=None, integrator: str | None = None) -> list[ContinuousOutcome]:
    """:func:`hold_continuous` of each state (``targets`` (B, 3) or None), the compiled ones in one batch."""
    limits, _ = actuator_limits(sc)
    design = reading.wrap(sc.controller, limits) if design is None else design
    ref = sc.reference if targets is None else NearestShrunkenTarget(np.asarray(targets))
    problem = sc.problem(controller=design, eta0=np.stack([s.eta for s in states]),
                         V0=np.stack([s.V for s in states]), reference=ref,
                         names=tuple(f"{s.source}@{s.t:.4f}" for s in states))
    which, _ = choose_integrator(problem, integrator)
    if which == "solve_ivp":
        return [_hold_continuous_ivp(sc, design, s, c, None if targets is None else targets[i], hold)
                for i, (s, c) in enumerate(zip(states, cstates))]
    clock = stack_states(cstates)
    y0 = pack(problem.eta0, problem.V0, clock.alpha_c, clock.kappa_hat, clock.Mhat)
    r = run_holds(problem, clock, y0, np.array([s.t for s in states]), hold, grid_dt=GRID_DT,
                  after_exit=AFTER_EXIT, max_nfev=MAX_NFEV)
    return [_outcome_of(sc, r, i, hold) for i in range(len(states))]


def _outcome_of(sc: Scenario, r, i: int, hold: float) -> ContinuousOutcome:
    """The :class:`ContinuousOutcome` of hold ``i`` of :func:`usv_verify.sim.compiled_holds.run_holds`, with
    the messages of the ``solve_ivp`` path."""
    code, t_end, nfev = int(r.status[i]), float(r.t_end[i]), int(r.nfev[i])
    face = face_label(sc, int(r.face_min[i]))
    ex = None if np.isnan(r.exit_time[i]) else float(r.exit_time[i])
    ex_face = None if ex is None else face_label(sc, int(r.exit_face[i]))
    rec = None if np.isnan(r.recovered_at[i]) else float(r.recovered_at[i])
    mm, speed = float(r.min_margin[i]), float(r.peak_speed[i])
    if code == _CH.PRECONDITION:
        return ContinuousOutcome(Status.PRECONDITION_FAILED, "|z| >= k at the hand-over (Remark 6)", mm, 0.0, face,
                                 None, None, speed, None, 0.0, 0)
    if code == _CH.FAILED_NFEV:
        status, msg = (Status.SOLVER_FAILED, f"solve_ivp stopped after t = {t_end:.4f} s: more than {MAX_NFEV} "
                       f"right-hand-side evaluations")
    elif code == _CH.FAILED_STEP:
        status, msg = (Status.SOLVER_FAILED, f"solve_ivp stopped at t = {float(r.t_fail[i]):.4f} s (Required step "
                       f"size is less than spacing between numbers., {nfev} evaluations)")
    elif code == _CH.BREACHED:
        status, msg = Status.BARRIER_BREACHED, f"the barrier |z| = k is reached {t_end:.4f} s after the hand-over"
    else:
        status = Status.OK
        msg = {_CH.MSG_INSIDE: f"inside P_a for the {hold:g} s hold",
               _CH.MSG_RECOVERED: "recovered (in R_s, settled on the reference)",
               _CH.MSG_BACK: "left P_a and came back",
               _CH.MSG_STILL_OUT: f"left P_a and still outside {AFTER_EXIT:g} s later (integration stopped there)",
               _CH.MSG_OUT_AT_END: f"left P_a and still outside at the end of the {hold:g} s hold",
               _CH.MSG_OUTSIDE: f"outside P_a during the {hold:g} s hold (smallest margin {mm:.3g})"}[int(r.message[i])]
    return ContinuousOutcome(status, msg, mm, float(r.t_min[i]), face, ex, ex_face, speed, rec, t_end, nfev)


def _hold_continuous_ivp(sc: Scenario, design, state: HandoverState, cstate: dict, target,
                         hold: float) -> ContinuousOutcome:
    """:func:`hold_continuous` by ``solve_ivp`` (DOP853), the right-hand side and the events in Python."""
    ref = sc.reference if target is None else NearestShrunkenTarget(np.asarray(target)[None])
    problem = sc.problem(controller=design, eta0=state.eta[None], V0=state.V[None], reference=ref)
    ode = ClosedLoop(problem, state0=stack_states([cstate]))
    P = sc.polytope
    tol = 1e-4

    def barrier(t, y):
        out = ode.output(t, y)
        if not out.valid[0]:
            return -1.0
        with np.errstate(invalid="ignore"):
            m = min(ode.k_eta * (1 - tol) - float(np.max(np.abs(out.z_eta[0]))),
                    ode.k_V * (1 - tol) - float(np.max(np.abs(out.z_V[0]))))
        return m if np.isfinite(m) else -1.0

    def leave(t, y):
        return float(P.signed_margin(y[None, 0:3])[0])

    def rhs(t, y):
        ode.nfev += 1
        if ode.nfev > MAX_NFEV:
            raise _TooManyEvaluations(f"more than {MAX_NFEV} right-hand-side evaluations")
        return ode.rhs(t, y)

    barrier.terminal, barrier.direction = True, -1.0
    leave.terminal, leave.direction = False, -1.0
    t0, y = state.t, ode.y0
    m0 = P.row_margins(state.eta[None])[0]
    best = (float(m0.min()), 0.0, int(m0.argmin()))
    exit_t, exit_face, speed, rec = None, None, float(np.linalg.norm(state.V)), None
    status, msg, t = Status.OK, f"inside P_a for the {hold:g} s hold", t0
    if barrier(t0, y) <= 0:
        return ContinuousOutcome(Status.PRECONDITION_FAILED, "|z| >= k at the hand-over (Remark 6)", best[0], 0.0,
                                 face_label(sc, best[2]), None, None, speed, None, 0.0, 0)
    while t < t0 + hold - 1e-12:
        t1 = min(t + 0.5, t0 + hold)
        try:
            sol = solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=1e-8, atol=1e-10, events=(barrier, leave),
                            dense_output=True)
        except _TooManyEvaluations as err:
            status, msg = Status.SOLVER_FAILED, f"solve_ivp stopped after t = {t - t0:.4f} s: {err}"
            break
        t_stop = float(sol.t[-1])
        ts = np.unique(np.concatenate([np.arange(t, t_stop, GRID_DT), sol.t, [t_stop]]))
        ys = sol.sol(ts)
        rm = P.row_margins(ys[0:3].T)
        m = rm.min(axis=1)
        j = int(np.argmin(m))
        if m[j] < best[0]:
            best = (float(m[j]), float(ts[j] - t0), int(rm[j].argmin()))
        speed = max(speed, float(np.linalg.norm(ys[3:6], axis=0).max()))
        if exit_t is None and len(sol.t_events[1]):
            te = float(sol.t_events[1][0])
            exit_t = te - t0
            exit_face = face_label(sc, int(P.row_margins(sol.sol(te)[0:3][None])[0].argmin()))
        if rec is None:
            rec = _recovered_on(sc, design, ref, ts, ys)
            rec = None if rec is None else rec - t0
        t, y = t_stop, sol.y[:, -1]
        if sol.status < 0:
            status = Status.SOLVER_FAILED
            msg = f"solve_ivp stopped at t = {t:.4f} s ({sol.message}, {ode.nfev} evaluations)"
            break
        if sol.status == 1 and len(sol.t_events[0]):
            status, msg = Status.BARRIER_BREACHED, f"the barrier |z| = k is reached {t - t0:.4f} s after the hand-over"
            break
        if rec is not None or (exit_t is not None and m[-1] > 0):
            msg = "recovered (in R_s, settled on the reference)" if rec is not None else "left P_a and came back"
            break
        if exit_t is not None and t - t0 >= exit_t + AFTER_EXIT:
            msg = f"left P_a and still outside {AFTER_EXIT:g} s later (integration stopped there)"
            break
    else:  # reached the end of the hold: "inside P_a" only if it never was outside
        if exit_t is not None:  # within AFTER_EXIT of its exit, and outside at the end of the last chunk
            msg = f"left P_a and still outside at the end of the {hold:g} s hold"
        elif best[0] < 0:
            msg = f"outside P_a during the {hold:g} s hold (smallest margin {best[0]:.3g})"
    return ContinuousOutcome(status, msg, best[0], best[1], face_label(sc, best[2]), exit_t, exit_face, speed, rec,
                             t - t0, int(ode.nfev))


def _recovered_on(sc, design, ref, ts, ys) -> float | None:
    """The first time on the grid at which the state is in R_s and settled on its reference."""
    eta, V = ys[0:3].T, ys[3:6].T
    for j in np.flatnonzero(safe_set_test(sc)(eta, V)):
        eta_d, eta_d_dot = ref.evaluate(float(ts[j]))
        rate = body_to_earth(eta[j:j + 1, 2], V[j:j + 1]) - eta_d_dot[:1]
        if _settled(tracking_error(eta[j:j + 1], eta_d[:1]), rate, design.env_eta.psi_inf, design.env_V.psi_inf)[0]:
            return float(ts[j])
    return None
