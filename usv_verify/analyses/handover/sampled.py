"""Sampled holds: the switch held on the autonomy from each hand-over state, in the sampled loop.

:func:`hold_sampled` holds k = 0 for ``hold`` seconds or until the vessel is back in R_s and settled on its
reference (:func:`_settled`), the margin to P_a evaluated after every plant step, each row on its own clock
(:func:`_shifted_reference`, :class:`_ShiftedDisturbance`): compiled (:mod:`usv_verify.sim.compiled_sampled`)
where it can, else the numpy :class:`_HoldLoop`. One :class:`HoldOutcome` per hold.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from usv_verify.errors import coerce_enum
from usv_verify.model.controller import ControllerState
from usv_verify.model.handover_readings import HandoverReading, NearestShrunkenTarget
from usv_verify.model.plant import body_to_earth
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw
from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim import compiled_sampled as _CS
from usv_verify.sim.compiled import requested_engine
from usv_verify.sim.simulator import ClockMode, Mode, Status, _NumpyLoop

from .budget import actuator_limits, face_label, safe_set_test
from .states import HandoverState, _per_row, _run, stack_states

__all__ = ["HoldOutcome", "hold_sampled"]


@dataclass(frozen=True, eq=False)
class _ShiftedDisturbance:
    """A disturbance on each row's own clock: ``d(t + shift_row)``, shape (B, 3)."""

    base: Any
    shift: np.ndarray

    @property
    def is_zero(self) -> bool:
        return self.base.is_zero

    def evaluate(self, t: float) -> np.ndarray:
        b = self.base
        return b.constant + b.amplitude * np.sin(b.omega * (t + self.shift[:, None]) + b.phase)


def _shifted_reference(ref: Reference, t_h: np.ndarray) -> Reference:
    """``eta_d(t_h + s)`` as a function of ``s``, one row per hand-over time."""
    B = len(t_h)
    c0, c1, A, w, ph = (np.broadcast_to(getattr(ref, k)[:1], (B, 3)) for k in ("c0", "c1", "A", "w", "phase"))
    return Reference(c0=c0 + c1 * t_h[:, None], c1=c1, A=A, w=w, phase=ph + w * t_h[:, None])


def _settled(e_eta, e_rate, psi_inf: float, psi_inf_V: float) -> np.ndarray:
    """Inside the steady-state tube of the reference: ``|e_eta| <= psi_inf`` and ``|J V - eta_d_dot| <=
    psi_inf_V`` per DOF (passing through the reference at speed is not settled)."""
    return np.all(np.abs(e_eta) <= psi_inf, axis=-1) & np.all(np.abs(e_rate) <= psi_inf_V, axis=-1)


class _HoldLoop(_NumpyLoop):
    """The numpy loop in autonomy mode from given controller states, with the hold's own metrics."""

    def __init__(self, sc: Scenario, problem, options, cstate: ControllerState):
        B = problem.batch
        super().__init__(problem, _per_row(Mode.AUTO, B), options, _per_row(ClockMode.RESTART, B),
                         _per_row(BlendLaw.CONSISTENT, B))
        self.sc, self._cs = sc, cstate
        self.in_rs = safe_set_test(sc)
        self.psi_inf = float(problem.controller.env_eta.psi_inf)
        self.psi_inf_V = float(problem.controller.env_V.psi_inf)
        rm = sc.polytope.row_margins(self.eta)
        self.active = np.ones(B, dtype=bool)
        self.min_m = rm.min(axis=1)
        self.t_min = np.zeros(B)
        self.face_min = rm.argmin(axis=1)
        self.exit_t = np.full(B, np.nan)
        self.exit_face = np.full(B, -1)
        self.speed = np.linalg.norm(self.V, axis=1)
        self.slack = np.zeros(B)
        self.tau_peak = np.zeros((B, 3))
        self.tau0 = np.full((B, 3), np.nan)
        self.recovered = np.full(B, np.nan)
        self.path: list | None = None
        self._first = True

    def engage_phase(self, just_engaged, t, eta_d, eta_d_dot):
        if just_engaged.any():  # Mode.AUTO engages every row at n = 0: install the hand-over states instead
            self.cstate = self._cs

    def control_law_phase(self, just_engaged, t, eta_d, eta_d_dot):
        tau, out = super().control_law_phase(just_engaged, t, eta_d, eta_d_dot)
        act = self.active & self.alive
        if self._first:  # the commanded tau at the hand-over itself
            self.tau0 = np.where(act[:, None], np.abs(tau), np.nan)
            self._first = False
        self.tau_peak = np.where(act[:, None], np.fmax(self.tau_peak, np.abs(tau)), self.tau_peak)
        if out is not None and act.any():
            with np.errstate(invalid="ignore"):
                tight = _settled(out.e_eta, body_to_earth(self.eta[:, 2], self.V) - eta_d_dot, self.psi_inf,
                                 self.psi_inf_V)
            back = act & tight & self.in_rs(self.eta, self.V)
            self.recovered = np.where(back, t, self.recovered)
            self.active &= ~back
        if self.path is not None:
            self.path.append(np.where(self.alive[:, None], self.eta, np.nan))
        return tau, out

    def plant_step(self, t):
        V_prev = self.V
        super().plant_step(t)
        act = self.active & self.alive
        rm = self.sc.polytope.row_margins(self.eta)
        m = rm.min(axis=1)
        new = act & (m < self.min_m)
        self.min_m = np.where(new, m, self.min_m)
        self.t_min = np.where(new, t + self.options.dt, self.t_min)
        self.face_min = np.where(new, rm.argmin(axis=1), self.face_min)
        step = self.options.dt * np.maximum(np.linalg.norm(V_prev, axis=1), np.linalg.norm(self.V, axis=1))
        self.slack = np.where(new, step, self.slack)
        ex = act & (m < 0) & np.isnan(self.exit_t)
        self.exit_t = np.where(ex, t + self.options.dt, self.exit_t)
        self.exit_face = np.where(ex, rm.argmin(axis=1), self.exit_face)
        self.speed = np.where(act, np.fmax(self.speed, np.linalg.norm(self.V, axis=1)), self.speed)


@dataclass(frozen=True)
class HoldOutcome:
    """One autonomy-only hold in the sampled loop (times relative to the hand-over, s; m or rad; N, N m)."""

    min_margin: float
    t_min: float
    face_min: str
    exit_time: float | None
    exit_face: str | None
    peak_speed: float
    peak_tau: list
    tau_at_handover: list
    recovered_at: float | None
    status: Status
    message: str
    slack_at_min: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    @property
    def exits(self) -> bool:
        """Left P_a, or the autonomy's closed loop broke (barrier breached, diverged, precondition failed)."""
        return self.min_margin < 0 or self.status is not Status.OK

    @property
    def depth(self) -> float:
        return max(0.0, -self.min_margin)

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in ("min_margin", "t_min", "face_min", "exit_time", "exit_face", "peak_speed",
                                           "peak_tau", "tau_at_handover", "recovered_at", "status", "message",
                                           "slack_at_min")}
        d["status"], d["depth"] = self.status.value, self.depth
        return d


def hold_sampled(sc: Scenario, reading: HandoverReading, states: list[HandoverState], cstates: list[dict],
                 targets, hold: float, *, refine: int = 1, design=None, keep_path: bool = False,
                 engine: str | None = None):
    """Hold k = 0 from each state (batched): ``(outcomes, paths)`` with ``paths`` (N, B, 3) of eta at every
    control sample if ``keep_path``. ``cstates`` are the engaged controller states (absolute clock).

    ``engine`` (None: the enclosing :func:`usv_verify.sim.compiled.preferred_engine`, else ``auto``): the
    compiled loop (:mod:`usv_verify.sim.compiled_sampled`) where it can run the hold and no path is kept,
    else (or with ``numpy``) the numpy loop :class:`_HoldLoop`."""
    limits, _ = actuator_limits(sc)
    design = reading.wrap(sc.controller, limits) if design is None else design
    t_h = np.array([s.t for s in states])
    cs = stack_states(cstates)
    cs = replace(cs, t0=cs.t0 - t_h)
    ref = _shifted_reference(sc.reference, t_h) if targets is None else NearestShrunkenTarget(np.asarray(targets))
    dist = sc.disturbance if sc.disturbance.is_zero else _ShiftedDisturbance(sc.disturbance, t_h)
    problem = sc.problem(controller=design, eta0=np.stack([s.eta for s in states]), V0=np.stack([s.V for s in states]),
                         reference=ref, disturbance=dist, names=tuple(f"{s.source}@{s.t:.4f}" for s in states))
    opts = sc.sim_options(t_final=hold, dt=sc.dt / refine, control_every=sc.control_every * refine,
                          keep_series=False, engine="numpy")
    if not keep_path and requested_engine(engine or "auto") != "numpy" and _CS.unsupported_reason(problem, opts) is None:
        return _sampled_outcomes(sc, _CS.run_sampled_holds(problem, opts, cs)), None
    loop = _HoldLoop(sc, problem, opts, cs)
    if keep_path:
        loop.path = []
    _run(loop, opts)
    out = []
    for i in range(problem.batch):
        ex = loop.exit_t[i]
        out.append(HoldOutcome(
            min_margin=float(loop.min_m[i]), t_min=float(loop.t_min[i]), face_min=face_label(sc, int(loop.face_min[i])),
            exit_time=None if np.isnan(ex) else float(ex),
            exit_face=None if loop.exit_face[i] < 0 else face_label(sc, int(loop.exit_face[i])),
            peak_speed=float(loop.speed[i]), peak_tau=loop.tau_peak[i].tolist(),
            tau_at_handover=np.nan_to_num(loop.tau0[i]).tolist(),
            recovered_at=None if np.isnan(loop.recovered[i]) else float(loop.recovered[i]),
            status=loop.status[i], message=loop.messages[i] or "completed",
            slack_at_min=float(loop.slack[i])))
    paths = np.asarray(loop.path) if keep_path else None
    return out, paths


def _sampled_outcomes(sc: Scenario, r) -> list[HoldOutcome]:
    """The :class:`HoldOutcome` of each row of :func:`usv_verify.sim.compiled_sampled.run_sampled_holds`."""
    out = []
    for i in range(len(r.status)):
        ex, face = r.exit_time[i], int(r.exit_face[i])
        out.append(HoldOutcome(
            min_margin=float(r.min_margin[i]), t_min=float(r.t_min[i]), face_min=face_label(sc, int(r.face_min[i])),
            exit_time=None if np.isnan(ex) else float(ex), exit_face=None if face < 0 else face_label(sc, face),
            peak_speed=float(r.peak_speed[i]), peak_tau=r.peak_tau[i].tolist(),
            tau_at_handover=np.nan_to_num(r.tau0[i]).tolist(),
            recovered_at=None if np.isnan(r.recovered[i]) else float(r.recovered[i]),
            status=r.status[i], message=r.messages[i] or "completed", slack_at_min=float(r.slack[i])))
    return out
