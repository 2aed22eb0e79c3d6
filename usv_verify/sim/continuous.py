"""The continuous-time closed loop of Theorem 1 (autonomy mode), integrated by DOP853 (compiled, or ``solve_ivp``).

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

Two integrators (:func:`simulate_continuous`'s ``integrator``, else the enclosing
:func:`usv_verify.sim.compiled_holds.preferred_integrator`, else ``auto``): ``compiled`` runs the same
algorithm in machine code (:func:`_run_kernel`: the DOP853 of :mod:`usv_verify.sim.compiled_holds`, scipy's
step for step, over the compiled right-hand side :func:`usv_verify.sim.compiled_loop.rhs_row`, the barrier
event located on the dense output, the metrics on the same points), ``solve_ivp`` is the reference; ``auto``
is ``compiled`` for ``method="DOP853"`` on a problem whose objects the kernel knows by their exact type
(:func:`usv_verify.sim.compiled_loop.unsupported_reason`), else ``solve_ivp`` (a planted fault, a subclass,
another method).

Caveat: on a step that crosses the barrier, the solver's trial stages beyond
it see the masked control (``tau = 0``); the event time is then located on a
dense output that is first-order accurate in that last step only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

import functools
import math

from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.controller import FilterInit, FtppcDesign, tracking_error

from . import closed_loop as _loop
from . import compiled_holds as _CH
from . import compiled_jit as _j
from . import compiled_loop as _L
from . import compiled_types as _t
from .types import Status

__all__ = ["ClosedLoop", "ContinuousResult", "simulate_continuous", "choose_continuous_integrator", "OK",
           "BARRIER_BREACHED"]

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
    ``|e_eta|`` (all components) for ``t >= T`` (NaN if the run stopped before T);
    ``integrator`` the one that ran (:func:`choose_continuous_integrator`).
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
    #: which integrator ran (``compiled`` or ``solve_ivp``; empty for a result made by hand)
    integrator: str = ""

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


def choose_continuous_integrator(problem, method: str = "DOP853", asked: str | None = None) -> tuple[str, str]:
    """``(integrator, why)`` of :func:`simulate_continuous`: ``asked`` (else the enclosing
    :func:`~usv_verify.sim.compiled_holds.preferred_integrator`, else ``auto``), as
    :func:`~usv_verify.sim.compiled_holds.choose_integrator` decides it; a ``method`` other than DOP853 is
    ``solve_ivp``'s only (``compiled`` then raises :class:`InvalidParameter`)."""
    if method != "DOP853":
        wanted = asked or _CH._PREFERRED.get() or "auto"
        if wanted == "compiled":
            raise InvalidParameter("integrator", "compiled", f"the compiled integrator is DOP853, not {method}")
        if wanted not in _CH.INTEGRATORS:
            raise InvalidParameter("integrator", wanted, f"must be one of {list(_CH.INTEGRATORS)}")
        return "solve_ivp", f"method {method} is solve_ivp's"
    return _CH.choose_integrator(problem, asked)


class _Run:
    """What an integration of the loop gives :func:`_ending`, from either integrator."""

    def __init__(self, code: int, t_end: float, y_end, max_ze: float, max_zv: float, max_e: float, bad_t,
                 nfev: int, invalid: int, solver_message: str = ""):
        self.code, self.t_end, self.y_end = code, t_end, y_end
        self.max_ze, self.max_zv, self.max_e, self.bad_t = max_ze, max_zv, max_e, bad_t
        self.nfev, self.invalid, self.solver_message = nfev, invalid, solver_message


#: kernel codes (as :mod:`compiled_holds`' chunks): reached ``t_final``, barrier event, step too small, evaluations
_REACHED, _EVENT, _STEP, _NFEV = 0, 1, -1, -2


def simulate_continuous(problem, *, t_final: float, mode="auto", rtol: float = 1e-9, atol: float = 1e-11,
                        method: str = "DOP853", barrier_tol: float = 1e-4,
                        max_nfev: int = 400_000, integrator: str | None = None) -> ContinuousResult:
    """Integrate the continuous-time closed loop of ``problem`` (autonomy mode, batch 1) up to ``t_final``.

    The barrier counts as reached when ``min_j (k - |z_j|) <= barrier_tol * k``:
    close to the barrier the loop's gains blow up and the ODE becomes so stiff
    that an explicit solver grinds to a halt before |z| = k exactly (measured:
    470k evaluations to reach 1 - 1.3e-7 of k on a fast-funnel case). A run
    that needs more than ``max_nfev`` evaluations ends ``solver_failed``.

    ``integrator``: ``compiled``, ``solve_ivp`` or ``auto`` (None: the enclosing
    :func:`~usv_verify.sim.compiled_holds.preferred_integrator`, else ``auto``; see
    :func:`choose_continuous_integrator`). The two take the same DOP853 steps up to rounding and read the
    metrics on the same points (the 2.5 ms grid, the accepted steps, the stop point).
    """
    _check_problem(problem, mode)
    if not (0.0 <= barrier_tol < 1.0):
        raise InvalidParameter("barrier_tol", barrier_tol, "must be in [0, 1) (fraction of k)")
    if not (np.isfinite(t_final) and t_final > 0):
        raise InvalidParameter("t_final", t_final, "must be a finite number > 0 (s)")
    which, _ = choose_continuous_integrator(problem, method, integrator)
    loop = ClosedLoop(problem)
    T = loop.design.settling_time
    out0 = loop.output(0.0, loop.y0)
    m0 = loop.margin(out0)
    z_e0 = float(np.max(np.abs(out0.z_eta[0]))) if out0.valid[0] else float("nan")
    z_v0 = float(np.max(np.abs(out0.z_V[0]))) if out0.valid[0] else float("nan")
    if not m0 > 0:
        return ContinuousResult(0.0, Status.PRECONDITION_FAILED, "Remark 6 fails at t = 0: |z(0)| >= k or outside "
                                "the funnel", z_e0, z_v0, float("nan"), loop.k_eta, loop.k_V, 0, 0, which)
    if which == "compiled":
        run = _run_compiled(problem, loop, float(t_final), T, rtol, atol, barrier_tol, max_nfev)
    else:
        run = _run_ivp(loop, float(t_final), T, rtol, atol, method, barrier_tol, max_nfev)
    return dataclasses.replace(_ending(loop, run, barrier_tol, max_nfev), integrator=which)


def _ending(loop: ClosedLoop, run: _Run, barrier_tol: float, max_nfev: int) -> ContinuousResult:
    """The :class:`ContinuousResult` of a run (the same words from either integrator)."""
    if run.code == _NFEV:
        return ContinuousResult(float("nan"), Status.SOLVER_FAILED, f"solve_ivp stopped: more than max_nfev = "
                                f"{max_nfev} right-hand-side evaluations", float("nan"), float("nan"), float("nan"),
                                loop.k_eta, loop.k_V, run.nfev, run.invalid)
    t_end = run.t_end
    if run.code == _EVENT:
        # at the event the barrier variable is k (to the root tolerance): report it exactly as reached
        out = loop.output(t_end, run.y_end)
        zs = ("eta", out.z_eta[0], loop.k_eta), ("V", out.z_V[0], loop.k_V)
        level, z, k = max(zs, key=lambda c: float(np.nanmax(np.abs(c[1]) / c[2])) if out.valid[0] else 0.0)
        j = int(np.nanargmax(np.abs(z))) if out.valid[0] else 0
        dof = ("x", "y", "phi") if level == "eta" else ("u", "v", "r")
        status = Status.BARRIER_BREACHED
        msg = (f"barrier reached at t = {t_end:.4f} s: |z_{level}[{dof[j]}]| = {abs(z[j]):.6g} = "
               f"(1 - {barrier_tol:g}) k_{level}, k_{level} = {k:g}" if out.valid[0]
               else f"left the funnel at t = {t_end:.4f} s")
    elif run.code != _REACHED:
        status, msg = Status.SOLVER_FAILED, f"solve_ivp failed at t = {t_end:.4f} s: {run.solver_message}"
    elif run.bad_t is not None or not np.isfinite(run.y_end).all():
        status, msg = Status.BARRIER_BREACHED, f"invalid controller output on the dense output at t = {run.bad_t} s"
    else:
        status, msg = Status.OK, f"inside the barrier up to t = {t_end:g} s"
    return ContinuousResult(
        t_stop=t_end, status=status, message=msg, max_abs_z_eta=run.max_ze, max_abs_z_V=run.max_zv,
        max_abs_error_after_T=run.max_e if np.isfinite(run.max_e) else float("nan"), k_eta=loop.k_eta, k_V=loop.k_V,
        nfev=int(run.nfev), n_invalid_rhs=int(run.invalid))


def _run_ivp(loop: ClosedLoop, t_final: float, T: float, rtol: float, atol: float, method: str,
             barrier_tol: float, max_nfev: int) -> _Run:
    """The loop by ``solve_ivp``: the right-hand side and the barrier event called back in Python, the
    metrics on the dense output."""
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
    except _TooManyEvaluations:
        return _Run(_NFEV, float("nan"), None, float("nan"), float("nan"), float("nan"), None, loop.nfev,
                    loop.invalid)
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
    code = _EVENT if hit else (_REACHED if sol.status == 0 else _STEP)
    y_end = sol.y_events[0][0] if hit else sol.y[:, -1]
    return _Run(code, t_end, y_end, max_ze, max_zv, max_e, bad_t, int(sol.nfev), loop.invalid, str(sol.message))


# -- the compiled integrator ---------------------------------------------------------------------------------

#: float outputs of the kernel: end time, max |z_eta|, max |z_V|, max |e| for t >= T, first invalid time (NaN: none)
_F_TEND, _F_ZE, _F_ZV, _F_E, _F_BAD, _N_F = range(6)
#: integer outputs: code (:data:`_REACHED` ...), evaluations
_I_CODE, _I_NFEV, _N_I = range(3)
_INF = math.inf
_njit = _j.njit


@_njit
def _absmax3(a):
    """``max |a_p|`` over the three DOF, NaN if one is NaN (as ``np.max``)."""
    x0, x1, x2 = abs(a[0]), abs(a[1]), abs(a[2])
    if math.isnan(x0) or math.isnan(x1) or math.isnan(x2):
        return math.nan
    return max(x0, max(x1, x2))


@_njit
def _metric_point(H, t, y, T, X, W, of, is_event):
    """One point of the check (grid, step end or stop point): the maxima of ``|z|`` (``np.fmax``: a NaN level
    is skipped), of ``|e|`` from ``T`` on, the first invalid output (not at the event itself)."""
    valid, _ = _L.output_row(H, 0, t, y, W, X.ed, X.edd)
    if not valid and not is_event and math.isnan(of[_F_BAD]):
        of[_F_BAD] = t
    ze, zv = _absmax3(W.ze), _absmax3(W.zv)
    if ze > of[_F_ZE]:
        of[_F_ZE] = ze
    if zv > of[_F_ZV]:
        of[_F_ZV] = zv
    if t >= T - 1e-12:
        e = _absmax3(W.ee)
        if e > of[_F_E]:
            of[_F_E] = e


@_njit
def _run_kernel(H, t_final, grid_dt, T, max_nfev, rtol, atol, X, W, yb, of, oi):
    """``solve_ivp(..., (0, t_final), method="DOP853", events=barrier (terminal, direction -1),
    dense_output=True)`` of row 0 of ``H`` from ``X.y`` (:mod:`usv_verify.sim.compiled_holds`' steps,
    :func:`compiled_loop.barrier_row` as the event), the metrics of :func:`_metric_point` at ``t = 0``, at the
    grid points ``k grid_dt`` inside each accepted step (its dense output), at each step end and at the stop
    point. ``X.y`` is the state at the end on return (at the event: the dense output there)."""
    of[_F_TEND], of[_F_ZE], of[_F_ZV], of[_F_E], of[_F_BAD] = math.nan, 0.0, 0.0, -_INF, math.nan
    X.nbad[0] = 0
    t = 0.0
    _metric_point(H, t, X.y, T, X, W, of, False)
    if 2 > max_nfev:
        oi[_I_CODE], oi[_I_NFEV] = _NFEV, max_nfev
        return
    _CH._rhs(H, 0, t, X.y, X, W, X.f)
    h_abs = _CH._initial_step(H, 0, t, t_final, X, W, rtol, atol)
    nfev = 2
    gb = _L.barrier_row(H, 0, t, X.y, W, X.ed, X.edd)
    kg = 1  # the next grid point kg * grid_dt (0 is done)
    while True:
        min_step = 10.0 * abs(np.nextafter(t, _INF) - t)
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                of[_F_TEND], oi[_I_CODE], oi[_I_NFEV] = t, _STEP, nfev
                return
            t_new = t + h_abs
            if t_new - t_final > 0.0:
                t_new = t_final
            h = t_new - t
            h_abs = abs(h)
            if nfev + 12 > max_nfev:
                oi[_I_CODE], oi[_I_NFEV] = _NFEV, max_nfev
                return
            nfev += 12
            err = _CH._attempt(H, 0, t, h, X, W, rtol, atol)
            if err < 1.0:
                factor = _CH._MAX_FACTOR if err == 0.0 else min(_CH._MAX_FACTOR, _CH._SAFETY * err ** _CH._ERR_EXP)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            fct = _CH._SAFETY * err ** _CH._ERR_EXP
            h_abs *= fct if fct > _CH._MIN_FACTOR else _CH._MIN_FACTOR
            rejected = True
        if nfev + 3 > max_nfev:
            oi[_I_CODE], oi[_I_NFEV] = _NFEV, max_nfev
            return
        nfev += 3
        _CH._dense(H, 0, t, h, X, W)
        gb_new = _L.barrier_row(H, 0, t_new, X.yn, W, X.ed, X.edd)
        stop = gb >= 0.0 and gb_new <= 0.0
        t_end = _CH._root(H, 0, 0, t, h, t_new, X, W, yb) if stop else t_new
        while True:  # the grid points inside the step, then its end
            tg = kg * grid_dt
            if not tg < t_end:
                break
            _CH._interp(X, t, h, tg, yb)
            _metric_point(H, tg, yb, T, X, W, of, False)
            kg += 1
        if stop:
            _CH._interp(X, t, h, t_end, yb)
        else:
            for k in range(_CH._N):
                yb[k] = X.yn[k]
        _metric_point(H, t_end, yb, T, X, W, of, stop)
        while kg * grid_dt <= t_end:
            kg += 1
        for k in range(_CH._N):
            X.y[k] = yb[k]
            X.f[k] = X.K[_CH._NS, k]
        t = t_end
        gb = gb_new
        if stop or t >= t_final:
            of[_F_TEND], oi[_I_CODE], oi[_I_NFEV] = t, _EVENT if stop else _REACHED, nfev
            return


@functools.cache
def _enable_cache() -> None:
    _j.enable_cache(_run_kernel)


def _run_compiled(problem, loop: ClosedLoop, t_final: float, T: float, rtol: float, atol: float,
                  barrier_tol: float, max_nfev: int) -> _Run:
    """The loop by the compiled DOP853 (:func:`_run_kernel`), from ``loop.y0`` with ``loop``'s clock."""
    H = _L.loop_params(problem, loop.state0, barrier_tol)
    X = _CH._scratch(H.S.shape[0])
    W = _t._work(H.S.shape[0])
    X.y[:] = loop.y0
    of = np.full(_N_F, np.nan)
    oi = np.zeros(_N_I, dtype=np.int64)
    _enable_cache()
    with np.errstate(all="ignore"):
        _j.noticed_call(_run_kernel, "the continuous-time loop kernel (thm1)", H, float(t_final), float(METRIC_DT),
                        float(T), int(max_nfev), float(rtol), float(atol), X, W, np.empty(_CH._N), of, oi)
    code = int(oi[_I_CODE])
    bad = None if np.isnan(of[_F_BAD]) else float(of[_F_BAD])
    msg = "Required step size is less than spacing between numbers." if code == _STEP else ""
    return _Run(code, float(of[_F_TEND]), X.y.copy(), float(of[_F_ZE]), float(of[_F_ZV]), float(of[_F_E]), bad,
                int(oi[_I_NFEV]), int(X.nbad[0]), msg)
