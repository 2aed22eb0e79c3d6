"""The one place that integrates: B scenarios advance together in vectorized numpy.

This is the reference engine. :mod:`usv_verify.sim.compiled` runs the same loop as a numba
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

import numpy as np

from usv_verify._fast import lastall, lastmax, lastmin
from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.constraints import constraint_groups
from usv_verify.model.controller import FilterInit, tracking_error  # noqa: F401 (a step, see _steps)
from usv_verify.model.disturbance import Disturbance
from usv_verify.model.human import joystick_force, policy_levers  # noqa: F401
from usv_verify.model.plant import VesselParams, body_to_earth, derivatives  # noqa: F401
from usv_verify.model.shared import BlendLaw, blend, row_conditions, switch_update_rows  # noqa: F401

from .compiled import choose_engine, run_compiled
from .types import (
    COMPLETED,
    ENGINES,
    FAULTABLE_STEPS,
    MAX_STEPS,
    NON_FINITE_PLANT,
    Accumulators,
    ClockMode,
    Faults,
    Mode,
    Problem,
    Series,
    SimOptions,
    SimResult,
    Status,
    Summary,
    failure_reason,
    initial_accumulators,
    make_result,
    stop_message,
)

__all__ = [
    "ENGINES",
    "MAX_STEPS",
    "Mode",
    "ClockMode",
    "Status",
    "Faults",
    "SimOptions",
    "Problem",
    "Summary",
    "Series",
    "SimResult",
    "simulate",
    "rk4_step",
]


def rk4_step(eta, V, u, dt, t, plant: VesselParams, disturbance: Disturbance, rhs=None):
    """One classical RK4 step of eq. 2 with the input ``u`` held over the step (``rhs``: the plant's
    right-hand side, :func:`usv_verify.model.plant.derivatives` unless a fault replaces it)."""
    if rhs is None:
        rhs = derivatives
    if disturbance.is_zero:
        d0 = dh = d1 = None
    else:
        d0, dh, d1 = (disturbance.evaluate(t + c * dt) for c in (0.0, 0.5, 1.0))
    k1e, k1v = rhs(eta, V, u, plant, d0)
    k2e, k2v = rhs(eta + 0.5 * dt * k1e, V + 0.5 * dt * k1v, u, plant, dh)
    k3e, k3v = rhs(eta + 0.5 * dt * k2e, V + 0.5 * dt * k2v, u, plant, dh)
    k4e, k4v = rhs(eta + dt * k3e, V + dt * k3v, u, plant, d1)
    c = dt / 6.0
    return eta + c * (k1e + 2.0 * (k2e + k3e) + k4e), V + c * (k1v + 2.0 * (k2v + k3v) + k4v)


def _describe_failure(out, controller, rows) -> list[str]:
    """One-line reasons for the rows whose controller output is invalid."""
    g = getattr(controller, "gains", None)
    msgs = []
    for i in np.flatnonzero(rows):
        msgs.append(failure_reason(out, g, i) if g is not None else "non-finite control output")
    return msgs


def _per_row(name: str, cls, value, B: int) -> np.ndarray:
    if isinstance(value, (str, cls)):
        return np.array([coerce_enum(cls, name, value)] * B, dtype=object)
    vals = [coerce_enum(cls, name, x) for x in value]
    if len(vals) != B:
        raise InvalidParameter(name, f"{len(vals)} values", f"needs one per scenario ({B})")
    return np.array(vals, dtype=object)


def simulate(problem: Problem, mode, options: SimOptions, *, clocks=None, blends=None) -> SimResult:
    """Simulate every scenario of ``problem``; see the module docstring.

    ``mode`` is one :class:`Mode` for the whole batch or one per scenario;
    ``clocks``/``blends`` (optional, one per scenario) override
    ``options.clock``/``options.blend`` row by row, so that several readings
    of the shared law run in one batched simulation.

    The numpy loop runs in phases, each a method of :class:`_NumpyLoop`: per control sample the
    switch (eq. 47-48), engagement, the control law (eq. 25-37) with stop handling, blending and
    saturation (eq. 46), the running summaries and the series; per plant step one RK4 step.
    """
    B = problem.batch
    modes = _per_row("mode", Mode, mode, B)
    row_clocks = _per_row("clock", ClockMode, options.clock if clocks is None else clocks, B)
    row_blends = _per_row("blend", BlendLaw, options.blend if blends is None else blends, B)
    if choose_engine(problem, options)[0] == "compiled":
        return run_compiled(problem, modes, options, row_clocks, row_blends)
    loop = _NumpyLoop(problem, modes, options, row_clocks, row_blends)
    n_steps = options.n_steps
    for n in range(n_steps + 1):
        t = n * options.dt
        if n % options.control_every == 0:
            loop.control_sample(n, t)
        if n == n_steps or not loop.alive.any():  # the horizon, or every scenario has stopped
            break
        loop.plant_step(t)
    return loop.result()


def _steps(faults: Faults | None) -> dict:
    """The module-level steps the loop calls (:data:`FAULTABLE_STEPS`): this module's functions of
    those names, looked up by name when the loop starts, each replaced where ``faults`` gives one."""
    mod = globals()
    return {name: (getattr(faults, name, None) if faults else None) or mod[name] for name in FAULTABLE_STEPS}


def _rows_where(values, member) -> np.ndarray:
    """Rows whose value is ``member`` (numpy compares str-enums as plain strings: test identity)."""
    return np.array([x is member for x in values], dtype=bool)


class _NumpyLoop:
    """The state of one numpy simulation and its phases (see :func:`simulate`).

    Every array has the batch as its leading axis; the phases read and update them in place of the
    local variables of one long loop, in the same order of operations.
    """

    def __init__(self, problem: Problem, modes, options: SimOptions, row_clocks, row_blends) -> None:
        self.problem, self.options = problem, options
        self.steps = _steps(options.faults)
        self.ctrl = ctrl = problem.controller
        self.modes, self.row_clocks, self.row_blends = modes, row_clocks, row_blends
        self.B = B = problem.batch
        self.shared_rows = _rows_where(modes, Mode.SHARED)
        self.auto_rows = _rows_where(modes, Mode.AUTO)
        self.human_rows = _rows_where(modes, Mode.HUMAN)
        self.any_shared, self.any_auto = bool(self.shared_rows.any()), bool(self.auto_rows.any())
        self.all_human = bool(self.human_rows.all())
        self.uniform_mode = modes[0] if all(m is modes[0] for m in modes) else None
        self.restart_rows = self.shared_rows & _rows_where(row_clocks, ClockMode.RESTART)
        self.printed_rows = _rows_where(row_blends, BlendLaw.PRINTED_EQ46)
        self.any_printed = bool((self.printed_rows & self.shared_rows).any())
        self.any_consistent = bool((~self.printed_rows).any())
        self.settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
        self.groups = constraint_groups(problem.polytope)
        self.S_T = problem.polytope.S.T  # x_dot = S J(phi) V, per row (eq. 19)
        self._init_state(B)
        self._init_summaries(B)
        self.rec = [] if options.keep_series else None
        self.sample_idx = 0
        self.nan3 = np.full((B, 3), np.nan)

    def _init_state(self, B: int) -> None:
        self.eta, self.V = self.problem.eta0.copy(), self.problem.V0.copy()
        self.cstate = self.ctrl.initial_state(B)
        self.alive = np.ones(B, dtype=bool)
        self.status = np.array([Status.OK] * B, dtype=object)
        self.messages = [""] * B
        self.t_stop = np.full(B, np.nan)
        self.engaged = np.zeros(B, dtype=bool)
        self.k_groups = np.ones((B, self.groups.n_groups))
        self.k_agg = np.ones(B)
        self.u_s = np.zeros((B, 3))

    def _init_summaries(self, B: int) -> None:
        """The running summaries, one attribute each (``self.min_margin``, ...: :class:`Accumulators`)."""
        for name, value in zip(Accumulators._fields, initial_accumulators(self.problem.polytope, self.eta, self.V)):
            setattr(self, name, value)

    def stop(self, rows, new_status: Status, t: float, reasons) -> None:
        for i, msg in zip(np.flatnonzero(rows), reasons):
            self.status[i] = new_status
            self.messages[i] = stop_message(new_status, t, msg)
            self.t_stop[i] = t
        self.alive[rows] = False

    # -- one control sample ------------------------------------------------------------------------
    def control_sample(self, n: int, t: float) -> None:
        B, problem = self.B, self.problem
        eta_d, eta_d_dot = problem.reference.evaluate(t)
        eta_d = np.broadcast_to(eta_d, (B, 3))
        eta_d_dot = np.broadcast_to(eta_d_dot, (B, 3))
        u_h = np.broadcast_to(self.steps["joystick_force"](self.levers(t), problem.joystick_gain), (B, 3))
        just_engaged = self.switch_phase(n, t)
        self.engage_phase(just_engaged, t, eta_d, eta_d_dot)
        tau, out = self.control_law_phase(just_engaged, t, eta_d, eta_d_dot)
        self.blend_phase(tau, u_h)
        e_eta = self.accumulate_phase(n, t, tau, out, eta_d)
        if self.rec is not None and self.sample_idx % self.options.record_every == 0:
            self.record_phase(t, eta_d, tau, u_h, out, e_eta)
        self.sample_idx += 1

    def levers(self, t: float) -> np.ndarray:
        """The human's levers: the joystick's signal, or a policy's reaction to the state and to the
        switch as it stands before this sample's update (:func:`policy_levers`)."""
        js = self.problem.joystick
        if not js.is_feedback:
            return js.evaluate(t)
        return self.steps["policy_levers"](js.policy, t, self.eta, self.k_agg, self.last_switch,
                             self.problem.polytope.signed_margin(self.eta))

    def switch_phase(self, n: int, t: float) -> np.ndarray:
        """Eq. 47-48 on the shared rows (and k = 0 on the autonomy rows); returns the rows that engage."""
        B, problem, alive = self.B, self.problem, self.alive
        just_engaged = np.zeros(B, dtype=bool)
        engaged_now = np.zeros(B, dtype=bool)
        if self.any_shared:
            shared_rows = self.shared_rows
            steps = self.steps
            row_safe, row_dangerous = steps["row_conditions"](
                problem.polytope.values(self.eta), steps["body_to_earth"](self.eta[:, 2], self.V) @ self.S_T,
                problem.switch,
            )
            k_new = steps["switch_update_rows"](self.k_groups, row_safe, row_dangerous, self.groups.rows)
            k_new = np.where((alive & shared_rows)[:, None], k_new, self.k_groups)
            k_new_agg = lastmin(k_new)
            switched = (k_new_agg != self.k_agg) & alive & shared_rows
            if switched.any():
                self.handovers += switched
                dwell = t - self.last_switch
                self.min_dwell = np.where(switched, np.fmin(self.min_dwell, dwell), self.min_dwell)
                self.last_switch = np.where(switched, t, self.last_switch)
            on = (k_new_agg == 0.0) & alive & shared_rows
            just_engaged = on & ~self.engaged
            engaged_now = on
            self.k_groups, self.k_agg = k_new, k_new_agg
        if self.any_auto:
            auto_rows = self.auto_rows
            if n == 0:
                just_engaged = just_engaged | (alive & auto_rows)
            engaged_now = engaged_now | (alive & auto_rows)
            self.k_agg = np.where(auto_rows, 0.0, self.k_agg)
            self.k_groups = np.where(auto_rows[:, None], 0.0, self.k_groups)
        self.engaged = engaged_now
        return just_engaged

    def engage_phase(self, just_engaged, t, eta_d, eta_d_dot) -> None:
        """Filter initialisation and envelope clock of the rows the autonomy takes over."""
        if not just_engaged.any():
            return
        for rows, init, restart in ((just_engaged & self.auto_rows, FilterInit.ALPHA, False),
                                    (just_engaged & self.shared_rows, FilterInit.VELOCITY, self.restart_rows)):
            if rows.any():
                self.cstate = self.ctrl.engage(self.cstate, rows, t, self.eta, self.V, eta_d, eta_d_dot,
                                               restart_clock=restart, init=init)

    def control_law_phase(self, just_engaged, t, eta_d, eta_d_dot):
        """Eq. 25-37 on every row, the stops of rows whose output is invalid, and the controller's
        own states advanced by one period; returns ``(tau, out)`` (tau 0 where not engaged)."""
        tau = np.zeros((self.B, 3))
        if self.all_human:
            return tau, None
        ctrl = self.ctrl
        out = ctrl.output(t, self.eta, self.V, eta_d, eta_d_dot, self.cstate)
        bad = self.engaged & self.alive & ~out.valid
        if bad.any():
            self._stop_invalid(bad, just_engaged, out, t)
            # |z| < k implies |e| < psi, so only rows that just failed can be outside
            self.funnel_viol += bad & ~np.all(np.abs(out.e_eta) < out.psi_eta, axis=1)
            self.engaged &= self.alive
        engaged = self.engaged
        tau = out.tau if engaged.all() else np.where(engaged[:, None], out.tau, 0.0)
        self.cstate = ctrl.advance(self.cstate, out, self.options.control_period, engaged)
        zeabs = lastmax(np.abs(out.z_eta))
        zvabs = lastmax(np.abs(out.z_V))
        if engaged.all():
            self.max_z_eta = np.fmax(self.max_z_eta, zeabs)
            self.max_z_V = np.fmax(self.max_z_V, zvabs)
        elif engaged.any():
            self.max_z_eta = np.where(engaged, np.fmax(self.max_z_eta, zeabs), self.max_z_eta)
            self.max_z_V = np.where(engaged, np.fmax(self.max_z_V, zvabs), self.max_z_V)
        return tau, out

    def _stop_invalid(self, bad, just_engaged, out, t) -> None:
        ctrl = self.ctrl
        pre = bad & just_engaged
        if pre.any():
            self.stop(pre, Status.PRECONDITION_FAILED, t, _describe_failure(out, ctrl, pre))
        brk = bad & ~just_engaged
        if brk.any():
            nonfinite = brk & out.barrier_ok  # inside the barrier, yet tau not finite
            if nonfinite.any():
                self.stop(nonfinite, Status.DIVERGED, t, _describe_failure(out, ctrl, nonfinite))
            brk &= ~nonfinite
            self.stop(brk, Status.BARRIER_BREACHED, t, _describe_failure(out, ctrl, brk))

    def blend_phase(self, tau, u_h) -> None:
        """Eq. 46 (either reading), the thruster saturation, and 0 on stopped rows: ``u_s``."""
        mode = self.uniform_mode
        if mode is Mode.AUTO:
            u_s = tau
        elif mode is Mode.HUMAN:
            u_s = u_h.copy()
        else:
            blend_ = self.steps["blend"]
            u_s = blend_(self.k_groups, u_h, tau, BlendLaw.CONSISTENT)[0] if self.any_consistent else None
            if self.any_printed:
                printed = blend_(self.k_groups, u_h, tau, BlendLaw.PRINTED_EQ46)[0]
                u_s = printed if u_s is None else np.where(self.printed_rows[:, None], printed, u_s)
            if mode is None:
                u_s = np.where(self.auto_rows[:, None], tau, np.where(self.human_rows[:, None], u_h, u_s))
        lim = self.problem.actuator_limits
        if lim is not None:
            u_s = np.clip(u_s, -lim, lim)
        if not self.alive.all():
            u_s = np.where(self.alive[:, None], u_s, 0.0)
        self.u_s = u_s

    def accumulate_phase(self, n, t, tau, out, eta_d) -> np.ndarray:
        """The running summaries of one control sample; returns the tracking error ``e_eta``."""
        alive = self.alive
        # tau is 0 where not engaged and u_s 0 where stopped: no masks needed
        self.peak_tau = np.fmax(self.peak_tau, np.abs(tau))
        self.peak_u = np.fmax(self.peak_u, np.abs(self.u_s))
        if n < self.options.n_steps:
            self.autonomy_time += self.options.control_period * (alive & (self.k_agg == 0.0))
        e_eta = self.steps["tracking_error"](self.eta, eta_d) if out is None else out.e_eta
        if t >= self.settle_after - 1e-12:
            err = lastmax(np.abs(e_eta))
            self.max_err = (np.fmax(self.max_err, err) if alive.all()
                            else np.where(alive, np.fmax(self.max_err, err), self.max_err))
        return e_eta

    def record_phase(self, t, eta_d, tau, u_h, out, e_eta) -> None:
        alive, engaged, nan3 = self.alive, self.engaged, self.nan3
        live3 = alive[:, None]
        self.rec.append((
            t, np.where(live3, self.eta, np.nan), np.where(live3, self.V, np.nan),
            eta_d.copy(), np.where(live3, tau, np.nan), u_h.copy(),
            np.where(live3, self.u_s, np.nan), np.where(alive, self.k_agg, np.nan),
            out.psi_eta if out is not None else nan3, out.psi_V if out is not None else nan3,
            np.where(live3, e_eta, np.nan),
            out.e_V if out is not None else nan3,
            np.where(engaged[:, None], out.z_eta, np.nan) if out is not None else nan3,
            np.where(engaged[:, None], out.z_V, np.nan) if out is not None else nan3,
            np.where(alive, self.problem.polytope.signed_margin(self.eta), np.nan), engaged.copy(),
        ))

    # -- one plant step ----------------------------------------------------------------------------
    def plant_step(self, t: float) -> None:
        """One RK4 step with ``u_s`` held; divergence stops the row; margins and speeds tracked."""
        problem, dt, alive = self.problem, self.options.dt, self.alive
        with np.errstate(over="ignore", invalid="ignore"):
            eta_new, V_new = self.steps["rk4_step"](self.eta, self.V, self.u_s, dt, t, problem.plant,
                                                    problem.disturbance, self.steps["derivatives"])
        finite = lastall(np.isfinite(eta_new)) & lastall(np.isfinite(V_new))
        div = alive & ~finite
        if div.any():  # keep the last finite state; the status says why it stopped
            self.stop(div, Status.DIVERGED, t + dt, [NON_FINITE_PLANT] * int(div.sum()))
        if alive.all():
            self.eta, self.V = eta_new, V_new
        else:
            self.eta = np.where(alive[:, None], eta_new, self.eta)
            self.V = np.where(alive[:, None], V_new, self.V)
        m = problem.polytope.signed_margin(self.eta)
        self.max_speed = np.fmax(self.max_speed, np.sqrt(np.einsum("bi,bi->b", self.V, self.V)))
        newmin = alive & (m < self.min_margin)
        if newmin.any():
            self.min_margin = np.where(newmin, m, self.min_margin)
            self.t_min_margin = np.where(newmin, t + dt, self.t_min_margin)
            exits = newmin & (m < 0) & np.isnan(self.first_exit)
            if exits.any():
                self.first_exit = np.where(exits, t + dt, self.first_exit)

    # -- the result --------------------------------------------------------------------------------
    def result(self) -> SimResult:
        series = None
        if self.rec is not None:
            cols = list(zip(*self.rec))
            series = Series(*(np.asarray(c) for c in cols))
        acc = Accumulators(*(getattr(self, name) for name in Accumulators._fields))
        return make_result(
            self.problem, (self.modes, self.row_clocks, self.row_blends), self.options, status=self.status,
            t_stop=self.t_stop, messages=[m or COMPLETED for m in self.messages], settle_after=self.settle_after,
            acc=acc, eta=self.eta, V=self.V, series=series, engine="numpy",
        )
