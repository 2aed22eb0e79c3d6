"""The compiled engine's driver: a problem into the kernel's arrays, the kernel run block by block, a result out.

:func:`run_compiled` is the compiled counterpart of :func:`usv_verify.sim.simulator.simulate`: it packs the
problem (:func:`_params`, :func:`_initial_state`), evaluates the exogenous signals by their own classes for a
block of steps at a time (:func:`_exogenous`: the single source of those signals), runs the kernel
(:func:`usv_verify.sim.compiled_rows._run_block`) over each block and unpacks the summaries and the series
into the same :class:`~usv_verify.sim.types.SimResult`
(``engine="compiled"``). The failure messages of stopped rows are recomputed by
:meth:`FtppcDesign.output`, single-sourced. The hand-over kernels (:mod:`.compiled_snapshots`,
:mod:`.compiled_sampled`) pack their rows with the same :func:`_params`, :func:`_initial_state` and
:func:`_exogenous`.
"""

from __future__ import annotations

import numpy as np

from usv_verify.model.constraints import constraint_groups
from usv_verify.model.controller import ControllerState
from usv_verify.model.human import joystick_force
from usv_verify.model.shared import BlendLaw, DangerousReading

from .compiled_jit import enable_disk_cache
from .compiled_rows import _run_block
from .compiled_scalar import AUTO, HUMAN, SHARED, _controller_scalars, _f64
from .compiled_types import (
    N_REC3,
    R_ED,
    R_EE,
    R_ETA,
    R_EV,
    R_PE,
    R_PV,
    R_TAU,
    R_UH,
    R_US,
    R_V,
    R_ZE,
    R_ZV,
    Exogenous,
    Params,
    Record,
    State,
    _work,
)
from .types import (
    STOP_CODES,
    ClockMode,
    Mode,
    Series,
    StopCode,
    failure_reason,
    initial_accumulators,
    make_result,
    stop_message,
)

__all__ = ["run_compiled"]


def _block_length(problem) -> int:
    """Steps per block of precomputed exogenous signals: about 8 MB per signal array."""
    rows = max(problem.reference.batch, problem.joystick.batch, 1)
    return int(min(4096, max(64, 350_000 // rows)))

def _exogenous(problem, n0: int, n1: int, dt: float) -> Exogenous:
    """Reference, joystick force and disturbance of steps ``n0 <= n < n1``, as arrays.

    Evaluated by their own classes (the single source of those signals) at ``t = n dt`` for the
    reference and the joystick, at ``t``, ``t + dt/2``, ``t + dt`` for the disturbance (as
    :func:`usv_verify.sim.simulator.rk4_step` does).
    """
    t = np.arange(n0, n1) * dt
    ed, edd = problem.reference.evaluate(t[:, None, None])
    js = problem.joystick
    uh = np.zeros((t.size, 1, 3)) if js.is_feedback else joystick_force(js.evaluate_at(t), problem.joystick_gain)
    d = np.zeros((t.size, 3, 3))
    if not problem.disturbance.is_zero:
        for c_i, c in enumerate((0.0, 0.5, 1.0)):
            d[:, c_i] = problem.disturbance.evaluate((t + c * dt)[:, None])
    shape = (t.size, problem.reference.batch, 3)
    return Exogenous(np.ascontiguousarray(np.broadcast_to(ed, shape)),
                     np.ascontiguousarray(np.broadcast_to(edd, shape)), np.ascontiguousarray(uh), d)

def _params(problem, modes, options, row_clocks, row_blends, settle_after: float) -> Params:
    ctrl, plant = problem.controller, problem.plant
    model, poly, js = ctrl.model, problem.polytope, problem.joystick
    code = {Mode.AUTO: AUTO, Mode.HUMAN: HUMAN, Mode.SHARED: SHARED}
    mode = np.array([code[m] for m in modes], dtype=np.int64)
    lim = problem.actuator_limits
    return Params(
        n_steps=int(options.n_steps), dt=float(options.dt), ce=int(options.control_every),
        h=float(options.control_period), settle_after=float(settle_after), mode=mode,
        restart=np.array([c is ClockMode.RESTART for c in row_clocks], dtype=np.bool_),
        printed=np.array([b is BlendLaw.PRINTED_EQ46 for b in row_blends], dtype=np.bool_),
        per_ref=problem.reference.batch > 1, per_joy=js.batch > 1, has_policy=bool(js.is_feedback),
        pol=_f64(js.policy), jgain=_f64(problem.joystick_gain), g=_controller_scalars(ctrl),
        Cm=np.array([model.m11, model.m22, model.m23]), CM=_f64(model.M), CD=_f64(model.D),
        Pm=np.array([plant.m11, plant.m22, plant.m23]), PD=_f64(plant.D), PMinv=_f64(plant.Minv),
        lim=np.zeros(3) if lim is None else _f64(lim), has_lim=lim is not None,
        S=_f64(poly.S), T=_f64(poly.T), norms=_f64(poly.row_norms),
        groups=np.ascontiguousarray(constraint_groups(poly).rows, dtype=np.int64),
        b1=float(problem.switch.b1), b2=float(problem.switch.b2),
        printed_band=problem.switch.dangerous_reading is DangerousReading.PRINTED,
        rec=bool(options.keep_series), rec_every=int(options.control_every * options.record_every),
        all_human=bool(np.all(mode == HUMAN)),
    )

def _initial_state(problem, P: Params) -> State:
    B = problem.batch
    st = problem.controller.initial_state(B)
    return State(
        eta=problem.eta0.copy(), V=problem.V0.copy(), alpha_c=st.alpha_c.copy(), kappa=st.kappa_hat.copy(),
        Mhat=np.ascontiguousarray(st.Mhat), t0=st.t0.copy(), psi0e=st.psi0_eta.copy(), psi0v=st.psi0_V.copy(),
        alive=np.ones(B, dtype=np.bool_), status=np.full(B, int(StopCode.OK), dtype=np.int64),
        t_stop=np.full(B, np.nan), engaged=np.zeros(B, dtype=np.bool_), kg=np.ones((B, P.groups.shape[0])),
        kagg=np.ones(B), u_s=np.zeros((B, 3)), n_last=np.full(B, P.n_steps, dtype=np.int64),
    )

def _series(P: Params, St: State, R: Record) -> Series | None:
    """The recorded series, up to where the numpy loop stops recording (once every row has stopped)."""
    if not P.rec:
        return None
    n = int(St.n_last.max()) // P.rec_every + 1
    Rf, Rs = R.Rf[:n], R.Rs[:n]
    return Series(
        t=np.arange(n) * P.rec_every * P.dt, eta=Rf[:, :, R_ETA], V=Rf[:, :, R_V], eta_d=Rf[:, :, R_ED],
        tau=Rf[:, :, R_TAU], u_h=Rf[:, :, R_UH], u_s=Rf[:, :, R_US], k=Rs[:, :, 0], psi_eta=Rf[:, :, R_PE],
        psi_V=Rf[:, :, R_PV], e_eta=Rf[:, :, R_EE], e_V=Rf[:, :, R_EV], z_eta=Rf[:, :, R_ZE],
        z_V=Rf[:, :, R_ZV], margin=Rs[:, :, 1], engaged=R.Rb[:n],
    )

def _statuses(problem, St: State) -> tuple[list, list]:
    """Each row's :class:`Status` and message, from its stop code (:data:`STOP_CODES`)."""
    statuses, messages = [], []
    for i in range(problem.batch):
        code = StopCode(int(St.status[i]))
        status, message = STOP_CODES[code]
        statuses.append(status)
        if code is not StopCode.OK:  # the reference engine's wording, from the controller's own output
            t = float(St.t_stop[i])
            message = stop_message(status, t, message or _stop_reason(problem, St, i, t))
        messages.append(message)
    return statuses, messages

def run_compiled(problem, modes, options, row_clocks, row_blends):
    """The compiled counterpart of :func:`usv_verify.sim.simulator.simulate`.

    Arguments as there, already one per row; returns the same :class:`SimResult`, with
    ``engine="compiled"``.
    """
    enable_disk_cache()
    ctrl = problem.controller
    settle_after = ctrl.settling_time if options.settle_after is None else options.settle_after
    P = _params(problem, modes, options, row_clocks, row_blends, settle_after)
    St = _initial_state(problem, P)
    A = initial_accumulators(problem.polytope, St.eta, St.V)
    n_rec = P.n_steps // P.rec_every + 1 if P.rec else 0
    B = problem.batch
    R = Record(np.zeros((n_rec, B, N_REC3, 3)), np.zeros((n_rec, B, 2)), np.zeros((n_rec, B), dtype=np.bool_))
    W = _work(P.S.shape[0])
    nb = _block_length(problem)
    with np.errstate(all="ignore"):
        for n0 in range(0, P.n_steps + 1, nb):
            if not St.alive.any() and (not P.rec or St.n_last.max() < n0):
                break
            n1 = min(n0 + nb, P.n_steps + 1)
            _run_block(n0, n1, P, St, A, R, _exogenous(problem, n0, n1, P.dt), W)
    statuses, messages = _statuses(problem, St)
    return make_result(problem, (modes, row_clocks, row_blends), options, status=statuses, t_stop=St.t_stop,
                       messages=messages, settle_after=settle_after, acc=A, eta=St.eta, V=St.V,
                       series=_series(P, St, R), engine="compiled")


def _stop_reason(problem, St: State, i: int, t: float) -> str:
    """Why row ``i`` stopped at ``t``: :func:`failure_reason` of the controller's own output there."""
    ctrl = problem.controller
    ri = i if problem.reference.batch > 1 else 0
    ed, edd = (a[ri:ri + 1] for a in problem.reference.evaluate(t))
    sl = slice(i, i + 1)
    state = ControllerState(alpha_c=St.alpha_c[sl], kappa_hat=St.kappa[sl], Mhat=St.Mhat[sl], t0=St.t0[sl],
                            psi0_eta=St.psi0e[sl], psi0_V=St.psi0v[sl])
    out = ctrl.output(t, St.eta[sl], St.V[sl], ed, edd, state)
    return failure_reason(out, ctrl.gains, 0)
