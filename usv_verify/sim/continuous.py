"""The continuous-time closed loop of Theorem 1 (autonomy mode), integrated by ``solve_ivp``.

The batched simulator (:mod:`usv_verify.sim.simulator`) runs the implementation of
I-19: controller sampled with zero-order hold, controller states advanced by
explicit Euler, plant by RK4. Theorem 1 is about the continuous-time loop;
this module integrates that loop for one scenario:

* 21 ODE states ``y = (eta, V, alpha_c, kappa_hat, vec(Mhat))``;
* the control law :meth:`FtppcDesign.output` is evaluated inside the
  right-hand side (no hold), its state derivatives are integrated as ODE states;
* the controller is engaged at t = 0 as ``simulate`` does in autonomy mode
  (``FilterInit.ALPHA``, global clock);
* a terminal event stops the integration when the barrier is reached:
  ``min_j (k - |z_j|)`` over both levels crosses zero (outside the funnel, where
  ``z`` is NaN and the controller output is invalid, the event function is -1,
  so leaving the funnel is a breach too, never a silent NaN).

:class:`ClosedLoop` (``rhs``, ``barrier``, ``y0``) binds one scenario to the
loop's single definition, :mod:`usv_verify.sim.closed_loop` (the 21 states and
the right-hand side shared with :mod:`usv_verify.sim.ivp_reference` and
:mod:`usv_verify.analyses.margins`); :func:`simulate_continuous` wraps it with
the event and the metrics. Plant disturbance and actuator limits of the problem are honoured
like in the simulator (the disturbance is evaluated at the RHS time).

Caveat: on a step that crosses the barrier, the solver's trial stages beyond
it see the masked control (``tau = 0``); the event time is then located on a
dense output that is first-order accurate in that last step only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from usv_verify.model.controller import FilterInit, FtppcDesign, tracking_error
from usv_verify.errors import InvalidParameter, coerce_enum

from . import closed_loop as _loop
from .types import Status

__all__ = ["ClosedLoop", "ContinuousResult", "simulate_continuous", "OK", "BARRIER_BREACHED"]

#: aliases of the :class:`Status` members, kept for their importers (claims.continuous_claims, the tests)
OK = Status.OK
BARRIER_BREACHED = Status.BARRIER_BREACHED

#: spacing (s) of the grid on which the dense output is checked for the maxima
METRIC_DT = 0.0025


class ClosedLoop:
    """Scenario 0 of a batch-1 autonomy ``problem`` as an ODE ``y' = f(t, y)`` with 21 states.

    ``invalid`` counts right-hand-side evaluations where the controller output
    was invalid (outside the funnel or the barrier): accepted steps of a run
    that ends ``ok`` never contain one; rejected or overshooting trial stages may.
    """

    def __init__(self, problem, i: int = 0, state0=None):
        """Row ``i`` of ``problem``, engaged at t = 0 (:data:`FilterInit.ALPHA`, global clock), or from the
        controller state ``state0`` (a batch of one: e.g. the state at a hand-over)."""
        self.design: FtppcDesign = problem.controller
        self.plant = problem.plant
        ref = problem.reference
        self.reference = ref.take([i]) if ref.batch > 1 else ref
        self.disturbance = None if problem.disturbance.is_zero else problem.disturbance
        self.limits = problem.actuator_limits
        eta0, V0 = problem.eta0[i:i + 1], problem.V0[i:i + 1]
        if state0 is None:
            eta_d, eta_d_dot = self.reference.evaluate(0.0)
            state0 = self.design.engage(self.design.initial_state(1), np.array([True]), 0.0, eta0, V0,
                                        eta_d, eta_d_dot, restart_clock=False, init=FilterInit.ALPHA)
        self.state0 = state0
        s = self.state0
        self.y0 = _loop.pack(eta0[0], V0[0], s.alpha_c[0], s.kappa_hat[0], s.Mhat[0])
        self.invalid = 0
        self.nfev = 0
        g = self.design.gains
        self.k_eta, self.k_V = float(g.k_eta), float(g.k_V)

    def output(self, t, y):
        """The controller output at ``(t, y)`` (a batch of one)."""
        x = y[None, :]
        eta_d, eta_d_dot = self.reference.evaluate(t)
        state = _loop.controller_state(x, self.state0)
        return self.design.output(t, x[:, 0:3], x[:, 3:6], eta_d, eta_d_dot, state)

    def rhs(self, t, y):
        eta_d, eta_d_dot = self.reference.evaluate(t)
        d = None if self.disturbance is None else self.disturbance.evaluate(t)
        xdot, out = _loop.closed_loop_rhs(t, y[None, :], self.design, self.plant, eta_d, eta_d_dot, self.state0,
                                    limits=self.limits, disturbance=d)
        if not out.valid[0]:
            self.invalid += 1
        return xdot[0]

    def margin(self, out) -> float:
        """``min_j (k - |z_j|)`` over both levels; -1 when the output is invalid (outside the funnel)."""
        if not out.valid[0]:
            return -1.0
        with np.errstate(invalid="ignore"):
            m = min(self.k_eta - float(np.max(np.abs(out.z_eta[0]))), self.k_V - float(np.max(np.abs(out.z_V[0]))))
        return m if np.isfinite(m) else -1.0

    def barrier(self, t, y) -> float:
        """The terminal event function: positive inside the barrier."""
        return self.margin(self.output(t, y))


@dataclass(frozen=True)
class ContinuousResult:
    """One continuous-time run: how it ended and the largest barrier variables seen.

    ``status`` a :class:`Status`: ``OK``, ``BARRIER_BREACHED``, ``PRECONDITION_FAILED`` or
    ``SOLVER_FAILED`` (a string is coerced to its member, anything else raises
    :class:`InvalidParameter`); ``t_stop`` (s) the event time of a breach (else the end);
    ``max_abs_z_eta``/``max_abs_z_V`` over the 2.5 ms check grid plus the
    accepted steps and the stop point; ``max_abs_error_after_T`` max of
    ``|e_eta|`` (all components) for ``t >= T`` (NaN if the run stopped before T).
    """

    t_stop: float
    status: Status
    message: str
    max_abs_z_eta: float
    max_abs_z_V: float
    max_abs_error_after_T: float
    k_eta: float
    k_V: float
    nfev: int
    n_invalid_rhs: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    @property
    def max_z_over_k(self) -> float:
        """``max(max |z_eta| / k_eta, max |z_V| / k_V)``: >= 1 - barrier_tol at a breach, < 1 inside."""
        return max(self.max_abs_z_eta / self.k_eta, self.max_abs_z_V / self.k_V)


def _check_problem(problem, mode) -> None:
    m = getattr(mode, "value", mode)
    if m != "auto":
        raise InvalidParameter("mode", m, "simulate_continuous integrates the autonomy mode ('auto') only")
    B = problem.eta0.shape[0]
    if B != 1:
        raise InvalidParameter("problem", f"batch {B}", "simulate_continuous integrates a batch of 1")
    if not isinstance(problem.controller, FtppcDesign):
        raise InvalidParameter("problem.controller", type(problem.controller).__name__, "must be an FtppcDesign")


class _TooManyEvaluations(RuntimeError):
    pass


def simulate_continuous(problem, *, t_final: float, mode="auto", rtol: float = 1e-9, atol: float = 1e-11,
                        method: str = "DOP853", barrier_tol: float = 1e-4,
                        max_nfev: int = 400_000) -> ContinuousResult:
    """Integrate the continuous-time closed loop of ``problem`` (autonomy mode, batch 1) up to ``t_final``.

    The barrier counts as reached when ``min_j (k - |z_j|) <= barrier_tol * k``:
    close to the barrier the loop's gains blow up and the ODE becomes so stiff
    that an explicit solver grinds to a halt before |z| = k exactly (measured:
    470k evaluations to reach 1 - 1.3e-7 of k on a fast-funnel case). A run
    that needs more than ``max_nfev`` evaluations ends ``solver_failed``.
    """
    _check_problem(problem, mode)
    if not (0.0 <= barrier_tol < 1.0):
        raise InvalidParameter("barrier_tol", barrier_tol, "must be in [0, 1) (fraction of k)")
    if not (np.isfinite(t_final) and t_final > 0):
        raise InvalidParameter("t_final", t_final, "must be a finite number > 0 (s)")
    loop = ClosedLoop(problem)
    T = loop.design.settling_time
    out0 = loop.output(0.0, loop.y0)
    m0 = loop.margin(out0)
    z_e0 = float(np.max(np.abs(out0.z_eta[0]))) if out0.valid[0] else float("nan")
    z_v0 = float(np.max(np.abs(out0.z_V[0]))) if out0.valid[0] else float("nan")
    if not m0 > 0:
        return ContinuousResult(0.0, Status.PRECONDITION_FAILED, "Remark 6 fails at t = 0: |z(0)| >= k or outside "
                                "the funnel", z_e0, z_v0, float("nan"), loop.k_eta, loop.k_V, 0, 0)

    tol_eta, tol_V = barrier_tol * loop.k_eta, barrier_tol * loop.k_V

    def event(t, y):
        out = loop.output(t, y)
        if not out.valid[0]:
            return -1.0
        with np.errstate(invalid="ignore"):
            m = min(loop.k_eta - tol_eta - float(np.max(np.abs(out.z_eta[0]))),
                    loop.k_V - tol_V - float(np.max(np.abs(out.z_V[0]))))
        return m if np.isfinite(m) else -1.0

    def rhs(t, y):
        if loop.nfev >= max_nfev:
            raise _TooManyEvaluations(f"more than max_nfev = {max_nfev} right-hand-side evaluations")
        loop.nfev += 1
        return loop.rhs(t, y)

    event.terminal = True
    event.direction = -1.0
    n = int(np.floor(t_final / METRIC_DT + 1e-9))
    grid = np.unique(np.append(np.arange(n + 1) * METRIC_DT, t_final))
    loop.nfev = 0
    try:
        sol = solve_ivp(rhs, (0.0, float(t_final)), loop.y0, method=method, rtol=rtol, atol=atol,
                        events=event, dense_output=True)
    except _TooManyEvaluations as err:
        return ContinuousResult(float("nan"), Status.SOLVER_FAILED, f"solve_ivp stopped: {err}", float("nan"),
                                float("nan"), float("nan"), loop.k_eta, loop.k_V, loop.nfev, loop.invalid)
    hit = sol.status == 1 and len(sol.t_events[0]) > 0
    t_end = float(sol.t_events[0][0]) if hit else float(sol.t[-1])
    # maxima over the check grid up to the end, the accepted steps and the stop point
    ts = np.unique(np.concatenate([grid[grid <= t_end], sol.t[sol.t <= t_end], [t_end]]))
    ys = sol.sol(ts)
    max_ze = max_zv = 0.0
    max_e = float("-inf")
    bad_t = None
    for j, t in enumerate(ts):
        out = loop.output(float(t), ys[:, j])
        if not out.valid[0] and not (hit and j == len(ts) - 1):
            bad_t = float(t) if bad_t is None else bad_t
        with np.errstate(invalid="ignore"):
            max_ze = float(np.fmax(max_ze, np.max(np.abs(out.z_eta[0]))))
            max_zv = float(np.fmax(max_zv, np.max(np.abs(out.z_V[0]))))
        if t >= T - 1e-12:
            eta_d, _ = loop.reference.evaluate(float(t))
            e = np.abs(tracking_error(ys[None, 0:3, j], eta_d))[0]
            max_e = max(max_e, float(np.max(e)))
    if hit:
        # at the event the barrier variable is k (to the root tolerance): report it exactly as reached
        out = loop.output(t_end, sol.y_events[0][0])
        zs = ("eta", out.z_eta[0], loop.k_eta), ("V", out.z_V[0], loop.k_V)
        level, z, k = max(zs, key=lambda c: float(np.nanmax(np.abs(c[1]) / c[2])) if out.valid[0] else 0.0)
        j = int(np.nanargmax(np.abs(z))) if out.valid[0] else 0
        dof = ("x", "y", "phi") if level == "eta" else ("u", "v", "r")
        status = Status.BARRIER_BREACHED
        msg = (f"barrier reached at t = {t_end:.4f} s: |z_{level}[{dof[j]}]| = {abs(z[j]):.6g} = "
               f"(1 - {barrier_tol:g}) k_{level}, k_{level} = {k:g}" if out.valid[0]
               else f"left the funnel at t = {t_end:.4f} s")
    elif sol.status != 0:
        status, msg = Status.SOLVER_FAILED, f"solve_ivp failed at t = {t_end:.4f} s: {sol.message}"
    elif bad_t is not None or not np.isfinite(sol.y[:, -1]).all():
        status, msg = Status.BARRIER_BREACHED, f"invalid controller output on the dense output at t = {bad_t} s"
    else:
        status, msg = Status.OK, f"inside the barrier up to t = {t_end:g} s"
    return ContinuousResult(
        t_stop=t_end, status=status, message=msg, max_abs_z_eta=max_ze, max_abs_z_V=max_zv,
        max_abs_error_after_T=max_e if np.isfinite(max_e) else float("nan"), k_eta=loop.k_eta, k_V=loop.k_V,
        nfev=int(sol.nfev), n_invalid_rhs=loop.invalid)
