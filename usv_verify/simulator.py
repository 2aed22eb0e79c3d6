"""The one place that integrates: B scenarios advance together in vectorized numpy.

This is the reference engine. :mod:`usv_verify.compiled` runs the same loop as a numba
kernel and is used in its place wherever it applies (``SimOptions.engine``, default ``auto``).

* The plant (eq. 2, 17) is integrated with classical RK4 at a fixed step ``dt``.
* The controller and the shared-control switch are sampled every
  ``control_every`` steps (period ``h = control_every * dt``) and their output
  is held (zero-order hold) in between, as on a real vessel; the controller's
  own states (filter, adaptive estimates) advance by explicit Euler over ``h``.
* Per scenario a :class:`Status`: ``ok``, ``diverged`` (non-finite state),
  ``barrier_breached`` (``|z| >= k`` while the autonomy is engaged) or
  ``precondition_failed`` (``|z| >= k`` at the moment the autonomy engages,
  Remark 6). A scenario that stops is frozen from then on and its series are
  NaN after ``t_stop`` (they end early when every scenario has stopped); the
  status and ``message`` say why. Nothing crashes.
* Running summaries (:class:`Summary`) are always kept; full series
  (:class:`Series`) only when ``keep_series`` is set, so a sweep's memory stays
  flat in B apart from O(B) summaries.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._fast import lastall, lastmax, lastmin
from . import _validate as v
from .constraints import Polytope, constraint_groups
from .controller import FilterInit, tracking_error
from .disturbance import NO_DISTURBANCE, Disturbance
from .errors import InvalidParameter
from .human import DEFAULT_GAIN, Joystick, joystick_force
from .plant import CYBERSHIP2, VesselParams, body_to_earth, derivatives
from .reference import Reference
from .shared import BlendLaw, SwitchParams, blend, row_conditions, switch_update_rows
from .compiled import ENGINES, choose_engine, run_compiled, snapshot_mirrored

__all__ = [
    "Mode",
    "ClockMode",
    "Status",
    "SimOptions",
    "Problem",
    "Summary",
    "Series",
    "SimResult",
    "simulate",
    "rk4_step",
]


class Mode(str, enum.Enum):
    """Who drives: the autonomy alone, the human alone, or the shared law (eq. 46)."""

    AUTO = "auto"
    HUMAN = "human"
    SHARED = "shared"


class ClockMode(str, enum.Enum):
    """Envelope clock when the autonomy takes over (see docs/interpretations.md)."""

    RESTART = "restart"  # envelope restarts at the handover (our consistent reading)
    GLOBAL = "global"  # paper-literal: psi(t) runs from t = 0 regardless of handovers


class Status(str, enum.Enum):
    OK = "ok"
    DIVERGED = "diverged"
    BARRIER_BREACHED = "barrier_breached"
    PRECONDITION_FAILED = "precondition_failed"


def _enum(cls, name, value):
    try:
        return cls(value)
    except ValueError as err:
        raise InvalidParameter(name, value, f"must be one of {[m.value for m in cls]}") from err


MAX_STEPS = 20_000_000


@dataclass(frozen=True, kw_only=True)
class SimOptions:
    """How to simulate.

    ``t_final`` (s) horizon; ``dt`` (s) plant step; ``control_every`` plant
    steps per controller sample; ``clock`` and ``blend`` select readings;
    ``keep_series`` keeps full time series, decimated by ``record_every``
    control samples; ``settle_after`` (s) start of the window of
    ``max_abs_error_after_settling`` (default: the controller's settling time).
    """

    t_final: float
    dt: float = 0.0025
    control_every: int = 1
    clock: ClockMode = ClockMode.RESTART
    blend: BlendLaw = BlendLaw.CONSISTENT
    keep_series: bool = True
    record_every: int = 1
    settle_after: float | None = None
    engine: str = "auto"

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_final", v.positive("t_final", self.t_final))
        object.__setattr__(self, "dt", v.positive("dt", self.dt))
        for key in ("control_every", "record_every"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                raise InvalidParameter(key, val, "must be an integer >= 1")
        steps = self.t_final / self.dt
        if steps > MAX_STEPS:
            raise InvalidParameter(
                "t_final", self.t_final,
                f"t_final/dt = {steps:.3g} steps exceeds the limit {MAX_STEPS:.0e}; raise dt or shorten the horizon",
            )
        object.__setattr__(self, "clock", _enum(ClockMode, "clock", self.clock))
        object.__setattr__(self, "blend", _enum(BlendLaw, "blend", self.blend))
        if self.settle_after is not None:
            object.__setattr__(self, "settle_after", v.nonnegative("settle_after", self.settle_after))
        if self.engine not in ENGINES:
            raise InvalidParameter("engine", self.engine, f"must be one of {list(ENGINES)}")

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.t_final / self.dt - 1e-9))

    @property
    def control_period(self) -> float:
        return self.control_every * self.dt


@dataclass(frozen=True, kw_only=True)
class Problem:
    """A batch of B scenarios that share plant, controller, set and switch.

    Per-scenario data (batched): ``reference`` (B), ``joystick`` (B), initial
    state ``eta0``, ``V0`` (B, 3) in (m, m, rad) and (m/s, m/s, rad/s).
    ``actuator_limits`` (N, N, N m): if given, the applied input ``u_s`` is
    clipped to ``[-limit, limit]`` per DOF (thruster saturation); the
    controller does not know about it.
    """

    controller: Any
    polytope: Polytope
    switch: SwitchParams
    reference: Reference
    joystick: Joystick
    eta0: np.ndarray
    V0: np.ndarray
    plant: VesselParams = CYBERSHIP2
    joystick_gain: np.ndarray = field(default_factory=lambda: DEFAULT_GAIN.copy())
    disturbance: Disturbance = NO_DISTURBANCE
    actuator_limits: np.ndarray | None = None
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        eta0 = v.finite_array("eta0", np.atleast_2d(self.eta0))
        V0 = v.finite_array("V0", np.atleast_2d(self.V0))
        if eta0.ndim != 2 or eta0.shape[1] != 3:
            raise InvalidParameter("eta0", eta0.shape, "must have shape (3,) or (B, 3)")
        B = eta0.shape[0]
        if V0.shape != (B, 3):
            raise InvalidParameter("V0", V0.shape, f"must have shape ({B}, 3) like eta0")
        for name, n in (("reference", self.reference.batch), ("joystick", self.joystick.batch)):
            if n not in (1, B):
                raise InvalidParameter(name, f"batch {n}", f"must have batch 1 or {B} (the batch of eta0)")
        object.__setattr__(self, "eta0", eta0)
        object.__setattr__(self, "V0", V0)
        object.__setattr__(self, "joystick_gain", v.finite_array("joystick_gain", self.joystick_gain, (3,)))
        if self.actuator_limits is not None:
            lim = v.finite_array("actuator_limits", self.actuator_limits, (3,))
            if not np.all(lim > 0):
                raise InvalidParameter("actuator_limits", lim.tolist(), "every limit must be > 0 (N, N, N m)")
            object.__setattr__(self, "actuator_limits", lim)
        names = tuple(self.names) or tuple(f"scenario-{i}" for i in range(B))
        if len(names) != B:
            raise InvalidParameter("names", names, f"must name each of the {B} scenarios")
        object.__setattr__(self, "names", names)

    @property
    def batch(self) -> int:
        return self.eta0.shape[0]


@dataclass(frozen=True)
class Summary:
    """Running per-scenario summaries, each array of length B (units of the quantity).

    ``min_margin`` signed margin to P_a (m or rad, positive inside) minimum
    over all plant steps; ``max_abs_error_after_settling`` max over DOF and
    control samples with ``t >= settle_after`` of ``|e_eta|``; ``funnel_violations``
    control samples with some ``|e_i| >= psi_i`` while the autonomy is engaged;
    ``handovers`` changes of ``k``; ``peak_tau``/``peak_u_s`` (B, 3) max
    ``|tau|``/``|u_s|`` per DOF (tau only while engaged); ``autonomy_time``
    seconds with ``k = 0``; ``first_exit_time`` first plant time outside P_a
    (NaN if never); ``max_abs_z_eta``/``max_abs_z_V`` while engaged;
    ``min_dwell`` shortest time between two consecutive switches of ``k``
    (NaN with fewer than two); ``last_switch_time``; ``max_speed`` max of
    ``||V||`` over the plant steps (bounds the motion between steps:
    ``dt * max_speed``).
    """

    min_margin: np.ndarray
    t_min_margin: np.ndarray
    max_abs_error_after_settling: np.ndarray
    funnel_violations: np.ndarray
    handovers: np.ndarray
    peak_tau: np.ndarray
    peak_u_s: np.ndarray
    autonomy_time: np.ndarray
    first_exit_time: np.ndarray
    max_abs_z_eta: np.ndarray
    max_abs_z_V: np.ndarray
    min_dwell: np.ndarray
    last_switch_time: np.ndarray
    max_speed: np.ndarray
    final_eta: np.ndarray
    final_V: np.ndarray


@dataclass(frozen=True)
class Series:
    """Time series at the recorded control samples: ``t`` (N,), others (N, B, ...)."""

    t: np.ndarray
    eta: np.ndarray
    V: np.ndarray
    eta_d: np.ndarray
    tau: np.ndarray
    u_h: np.ndarray
    u_s: np.ndarray
    k: np.ndarray
    psi_eta: np.ndarray
    psi_V: np.ndarray
    e_eta: np.ndarray
    e_V: np.ndarray
    z_eta: np.ndarray
    z_V: np.ndarray
    margin: np.ndarray
    engaged: np.ndarray


@dataclass(frozen=True)
class SimResult:
    """Everything a simulation produced. Analyses and reports only read it."""

    names: tuple[str, ...]
    modes: tuple[Mode, ...]
    clocks: tuple[ClockMode, ...]
    blends: tuple[BlendLaw, ...]
    options: SimOptions
    status: tuple[Status, ...]
    t_stop: np.ndarray
    messages: tuple[str, ...]
    settling_time: float
    summary: Summary
    series: Series | None
    engine: str = "numpy"

    @property
    def mode(self) -> Mode:
        """The batch's mode (all scenarios share it; see ``modes`` otherwise)."""
        if any(m is not self.modes[0] for m in self.modes):
            raise InvalidParameter("mode", [m.value for m in self.modes], "differs between scenarios; use modes")
        return self.modes[0]

    def scenario_summary(self, i: int) -> dict[str, Any]:
        """The JSON summary of scenario ``i`` (keys documented in the README)."""
        s = self.summary

        def f(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "scenario": self.names[i],
            "mode": self.modes[i].value,
            "status": self.status[i].value,
            "message": self.messages[i],
            "t_final": self.options.t_final,
            "t_stop": f(self.t_stop[i]),
            "dt": self.options.dt,
            "control_period": self.options.control_period,
            "clock": self.clocks[i].value,
            "blend": self.blends[i].value,
            "settling_time": f(self.settling_time),
            "max_abs_error_after_settling": f(s.max_abs_error_after_settling[i]),
            "funnel_violations": int(s.funnel_violations[i]),
            "min_constraint_margin": f(s.min_margin[i]),
            "t_min_constraint_margin": f(s.t_min_margin[i]),
            "first_exit_time": f(s.first_exit_time[i]),
            "handovers": int(s.handovers[i]),
            "autonomy_time": f(s.autonomy_time[i]),
            "peak_tau": [f(x) for x in s.peak_tau[i]],
            "peak_u_s": [f(x) for x in s.peak_u_s[i]],
            "max_abs_z_eta": f(s.max_abs_z_eta[i]),
            "max_abs_z_V": f(s.max_abs_z_V[i]),
            "min_dwell": f(s.min_dwell[i]),
        }


def rk4_step(eta, V, u, dt, t, plant: VesselParams, disturbance: Disturbance):
    """One classical RK4 step of eq. 2 with the input ``u`` held over the step."""
    if disturbance.is_zero:
        d0 = dh = d1 = None
    else:
        d0, dh, d1 = (disturbance.evaluate(t + c * dt) for c in (0.0, 0.5, 1.0))
    k1e, k1v = derivatives(eta, V, u, plant, d0)
    k2e, k2v = derivatives(eta + 0.5 * dt * k1e, V + 0.5 * dt * k1v, u, plant, dh)
    k3e, k3v = derivatives(eta + 0.5 * dt * k2e, V + 0.5 * dt * k2v, u, plant, dh)
    k4e, k4v = derivatives(eta + dt * k3e, V + dt * k3v, u, plant, d1)
    c = dt / 6.0
    return eta + c * (k1e + 2.0 * (k2e + k3e) + k4e), V + c * (k1v + 2.0 * (k2v + k3v) + k4v)


def _describe_failure(out, controller, rows) -> list[str]:
    """One-line reasons for the rows whose controller output is invalid."""
    g = getattr(controller, "gains", None)
    msgs = []
    for i in np.flatnonzero(rows):
        msgs.append(_failure_reason(out, g, i) if g is not None else "non-finite control output")
    return msgs


def _failure_reason(out, g, i: int) -> str:
    dof = {"eta": "x y phi".split(), "V": "u v r".split()}
    for level, e, psi in (("eta", out.e_eta[i], out.psi_eta[i]), ("V", out.e_V[i], out.psi_V[i])):
        outside = np.flatnonzero(~(np.abs(e) < psi))
        if outside.size:
            j = int(outside[0])
            return (f"outside the funnel: |e_{level}[{dof[level][j]}]| = {abs(e[j]):.4g} "
                    f">= psi_{level} = {psi[j]:.4g}")
    for level, z, k, e, psi in (("eta", out.z_eta[i], g.k_eta, out.e_eta[i], out.psi_eta[i]),
                                ("V", out.z_V[i], g.k_V, out.e_V[i], out.psi_V[i])):
        over = np.flatnonzero(np.abs(z) >= k)
        if over.size:
            j = int(over[np.argmax(np.abs(z[over]))])
            return (f"|z_{level}[{dof[level][j]}]| = {abs(z[j]):.4g} >= k_{level} = {k:g} "
                    f"(|e| = {abs(e[j]):.4g}, psi = {psi[j]:.4g})")
    return "non-finite control output"


def _per_row(name: str, cls, value, B: int) -> np.ndarray:
    if isinstance(value, (str, cls)):
        return np.array([_enum(cls, name, value)] * B, dtype=object)
    vals = [_enum(cls, name, x) for x in value]
    if len(vals) != B:
        raise InvalidParameter(name, f"{len(vals)} values", f"needs one per scenario ({B})")
    return np.array(vals, dtype=object)


def simulate(problem: Problem, mode, options: SimOptions, *, clocks=None, blends=None) -> SimResult:
    """Simulate every scenario of ``problem``; see the module docstring.

    ``mode`` is one :class:`Mode` for the whole batch or one per scenario;
    ``clocks``/``blends`` (optional, one per scenario) override
    ``options.clock``/``options.blend`` row by row, so that several readings
    of the shared law run in one batched simulation.
    """
    ctrl = problem.controller
    B = problem.batch
    modes = _per_row("mode", Mode, mode, B)
    row_clocks = _per_row("clock", ClockMode, options.clock if clocks is None else clocks, B)
    row_blends = _per_row("blend", BlendLaw, options.blend if blends is None else blends, B)
    if choose_engine(problem, options)[0] == "compiled":
        return run_compiled(problem, modes, options, row_clocks, row_blends)
    def rows_where(values, member):  # (numpy compares str-enums as plain strings: test identity)
        return np.array([x is member for x in values], dtype=bool)

    shared_rows = rows_where(modes, Mode.SHARED)
    auto_rows = rows_where(modes, Mode.AUTO)
    human_rows = rows_where(modes, Mode.HUMAN)
    any_shared, any_auto, all_human = bool(shared_rows.any()), bool(auto_rows.any()), bool(human_rows.all())
    uniform_mode = modes[0] if all(m is modes[0] for m in modes) else None
    restart_rows = shared_rows & rows_where(row_clocks, ClockMode.RESTART)
    printed_rows = rows_where(row_blends, BlendLaw.PRINTED_EQ46)
    any_printed, any_consistent = bool((printed_rows & shared_rows).any()), bool((~printed_rows).any())
    dt, h = options.dt, options.control_period
    n_steps = options.n_steps
    settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
    groups = constraint_groups(problem.polytope)
    S_T = problem.polytope.S.T  # x_dot = S J(phi) V, per row (eq. 19)

    eta, V = problem.eta0.copy(), problem.V0.copy()
    cstate = ctrl.initial_state(B)
    alive = np.ones(B, dtype=bool)
    status = np.array([Status.OK] * B, dtype=object)
    messages = [""] * B
    t_stop = np.full(B, np.nan)
    engaged = np.zeros(B, dtype=bool)
    k_groups = np.ones((B, groups.n_groups))
    k_agg = np.ones(B)

    # summaries
    margin0 = problem.polytope.signed_margin(eta)
    min_margin, t_min_margin = margin0.copy(), np.zeros(B)
    first_exit = np.where(margin0 < 0, 0.0, np.nan)
    max_err = np.full(B, np.nan)
    funnel_viol = np.zeros(B, dtype=np.int64)
    handovers = np.zeros(B, dtype=np.int64)
    peak_tau = np.zeros((B, 3))
    peak_u = np.zeros((B, 3))
    autonomy_time = np.zeros(B)
    max_z_eta = np.zeros(B)
    max_z_V = np.zeros(B)
    last_switch = np.full(B, np.nan)
    max_speed = np.linalg.norm(V, axis=1)
    min_dwell = np.full(B, np.nan)

    rec = [] if options.keep_series else None
    sample_idx = 0
    nan3 = np.full((B, 3), np.nan)

    def stop(rows, new_status, t, reasons):
        for i, msg in zip(np.flatnonzero(rows), reasons):
            status[i] = new_status
            messages[i] = f"{new_status.value} at t = {t:.4f} s: {msg}"
            t_stop[i] = t
        alive[rows] = False

    u_s = np.zeros((B, 3))
    for n in range(n_steps + 1):
        t = n * dt
        if n % options.control_every == 0:
            eta_d, eta_d_dot = problem.reference.evaluate(t)
            eta_d = np.broadcast_to(eta_d, (B, 3))
            eta_d_dot = np.broadcast_to(eta_d_dot, (B, 3))
            u_h = np.broadcast_to(joystick_force(problem.joystick.evaluate(t), problem.joystick_gain), (B, 3))
            just_engaged = np.zeros(B, dtype=bool)
            engaged_now = np.zeros(B, dtype=bool)
            if any_shared:
                row_safe, row_dangerous = row_conditions(
                    problem.polytope.values(eta), body_to_earth(eta[:, 2], V) @ S_T, problem.switch
                )
                k_new = switch_update_rows(k_groups, row_safe, row_dangerous, groups.rows)
                k_new = np.where((alive & shared_rows)[:, None], k_new, k_groups)
                k_new_agg = lastmin(k_new)
                switched = (k_new_agg != k_agg) & alive & shared_rows
                if switched.any():
                    handovers += switched
                    dwell = t - last_switch
                    min_dwell = np.where(switched, np.fmin(min_dwell, dwell), min_dwell)
                    last_switch = np.where(switched, t, last_switch)
                on = (k_new_agg == 0.0) & alive & shared_rows
                just_engaged = on & ~engaged
                engaged_now = on
                k_groups, k_agg = k_new, k_new_agg
            if any_auto:
                if n == 0:
                    just_engaged = just_engaged | (alive & auto_rows)
                engaged_now = engaged_now | (alive & auto_rows)
                k_agg = np.where(auto_rows, 0.0, k_agg)
                k_groups = np.where(auto_rows[:, None], 0.0, k_groups)
            engaged = engaged_now

            if just_engaged.any():
                for rows, init, restart in ((just_engaged & auto_rows, FilterInit.ALPHA, False),
                                            (just_engaged & shared_rows, FilterInit.VELOCITY, restart_rows)):
                    if rows.any():
                        cstate = ctrl.engage(cstate, rows, t, eta, V, eta_d, eta_d_dot,
                                             restart_clock=restart, init=init)
            tau = np.zeros((B, 3))
            out = None
            if not all_human:
                out = ctrl.output(t, eta, V, eta_d, eta_d_dot, cstate)
                bad = engaged & alive & ~out.valid
                if bad.any():
                    pre = bad & just_engaged
                    if pre.any():
                        stop(pre, Status.PRECONDITION_FAILED, t, _describe_failure(out, ctrl, pre))
                    brk = bad & ~just_engaged
                    if brk.any():
                        nonfinite = brk & out.barrier_ok  # inside the barrier, yet tau not finite
                        if nonfinite.any():
                            stop(nonfinite, Status.DIVERGED, t, _describe_failure(out, ctrl, nonfinite))
                        brk &= ~nonfinite
                        stop(brk, Status.BARRIER_BREACHED, t, _describe_failure(out, ctrl, brk))
                    # |z| < k implies |e| < psi, so only rows that just failed can be outside
                    funnel_viol += bad & ~np.all(np.abs(out.e_eta) < out.psi_eta, axis=1)
                    engaged &= alive
                tau = out.tau if engaged.all() else np.where(engaged[:, None], out.tau, 0.0)
                cstate = ctrl.advance(cstate, out, h, engaged)
                zeabs = lastmax(np.abs(out.z_eta))
                zvabs = lastmax(np.abs(out.z_V))
                if engaged.all():
                    max_z_eta = np.fmax(max_z_eta, zeabs)
                    max_z_V = np.fmax(max_z_V, zvabs)
                elif engaged.any():
                    max_z_eta = np.where(engaged, np.fmax(max_z_eta, zeabs), max_z_eta)
                    max_z_V = np.where(engaged, np.fmax(max_z_V, zvabs), max_z_V)
            if uniform_mode is Mode.AUTO:
                u_s = tau
            elif uniform_mode is Mode.HUMAN:
                u_s = u_h.copy()
            else:
                u_s = blend(k_groups, u_h, tau, BlendLaw.CONSISTENT)[0] if any_consistent else None
                if any_printed:
                    printed = blend(k_groups, u_h, tau, BlendLaw.PRINTED_EQ46)[0]
                    u_s = printed if u_s is None else np.where(printed_rows[:, None], printed, u_s)
                if uniform_mode is None:
                    u_s = np.where(auto_rows[:, None], tau, np.where(human_rows[:, None], u_h, u_s))
            if problem.actuator_limits is not None:
                u_s = np.clip(u_s, -problem.actuator_limits, problem.actuator_limits)
            all_alive = alive.all()
            if not all_alive:
                u_s = np.where(alive[:, None], u_s, 0.0)
            # tau is 0 where not engaged and u_s 0 where stopped: no masks needed
            peak_tau = np.fmax(peak_tau, np.abs(tau))
            peak_u = np.fmax(peak_u, np.abs(u_s))
            if n < n_steps:
                autonomy_time += h * (alive & (k_agg == 0.0))
            e_eta = tracking_error(eta, eta_d) if out is None else out.e_eta
            if t >= settle_after - 1e-12:
                err = lastmax(np.abs(e_eta))
                max_err = np.fmax(max_err, err) if all_alive else np.where(alive, np.fmax(max_err, err), max_err)

            if rec is not None and sample_idx % options.record_every == 0:
                live3 = alive[:, None]
                rec.append((
                    t, np.where(live3, eta, np.nan), np.where(live3, V, np.nan),
                    eta_d.copy(), np.where(live3, tau, np.nan), u_h.copy(),
                    np.where(live3, u_s, np.nan), np.where(alive, k_agg, np.nan),
                    out.psi_eta if out is not None else nan3, out.psi_V if out is not None else nan3,
                    np.where(live3, e_eta, np.nan),
                    out.e_V if out is not None else nan3,
                    np.where(engaged[:, None], out.z_eta, np.nan) if out is not None else nan3,
                    np.where(engaged[:, None], out.z_V, np.nan) if out is not None else nan3,
                    np.where(alive, problem.polytope.signed_margin(eta), np.nan), engaged.copy(),
                ))
            sample_idx += 1

        if n == n_steps:
            break
        if not alive.any():  # every scenario has stopped: nothing left to integrate
            break
        with np.errstate(over="ignore", invalid="ignore"):
            eta_new, V_new = rk4_step(eta, V, u_s, dt, t, problem.plant, problem.disturbance)
        finite = lastall(np.isfinite(eta_new)) & lastall(np.isfinite(V_new))
        div = alive & ~finite
        if div.any():  # keep the last finite state; the status says why it stopped
            stop(div, Status.DIVERGED, t + dt, ["non-finite plant state"] * int(div.sum()))
        if alive.all():
            eta, V = eta_new, V_new
        else:
            eta = np.where(alive[:, None], eta_new, eta)
            V = np.where(alive[:, None], V_new, V)
        m = problem.polytope.signed_margin(eta)
        max_speed = np.fmax(max_speed, np.sqrt(np.einsum("bi,bi->b", V, V)))
        newmin = alive & (m < min_margin)
        if newmin.any():
            min_margin = np.where(newmin, m, min_margin)
            t_min_margin = np.where(newmin, t + dt, t_min_margin)
            exits = newmin & (m < 0) & np.isnan(first_exit)
            if exits.any():
                first_exit = np.where(exits, t + dt, first_exit)

    summary = Summary(
        min_margin=min_margin,
        t_min_margin=t_min_margin,
        max_abs_error_after_settling=max_err,
        funnel_violations=funnel_viol,
        handovers=handovers,
        peak_tau=peak_tau,
        peak_u_s=peak_u,
        autonomy_time=autonomy_time,
        first_exit_time=first_exit,
        max_abs_z_eta=max_z_eta,
        max_abs_z_V=max_z_V,
        min_dwell=min_dwell,
        last_switch_time=last_switch,
        max_speed=max_speed,
        final_eta=eta,
        final_V=V,
    )
    series = None
    if rec is not None:
        cols = list(zip(*rec))
        series = Series(*(np.asarray(c) for c in cols))
    return SimResult(
        names=problem.names,
        modes=tuple(modes),
        clocks=tuple(row_clocks),
        blends=tuple(row_blends),
        options=options,
        status=tuple(status),
        t_stop=t_stop,
        messages=tuple(m or "completed" for m in messages),
        settling_time=float(settle_after),
        summary=summary,
        series=series,
    )


# the compiled engine runs only while the functions it mirrors are these ones (see compiled.py)
snapshot_mirrored()
