"""An independent-integrator reference for :func:`usv_verify.sim.simulator.simulate`.

:func:`simulate_reference` runs ONE scenario with exactly the simulator's
sample-and-hold semantics -- the controller and the shared-control switch are
sampled at ``t_n = n * dt`` for ``n = 0, control_every, 2 control_every, ...``,
their output is held over ``[t_n, t_n + h)`` and the controller's own states
advance by explicit Euler over ``h`` -- but integrates the plant (eq. 2, 17)
between samples with :func:`scipy.integrate.solve_ivp` at tight tolerances
instead of fixed-step RK4 (input held, disturbance ``d(t)`` evaluated
continuously). Any difference between the two is then the RK4 truncation error
propagated through the closed loop, which is what an accuracy cross-check
wants to bound.

The loop calls the same public pieces as ``simulate`` in the same order
(``reference.evaluate``, ``human.joystick_force``, ``shared.classify`` /
``update_switch``, ``controller.engage`` / ``output`` / ``advance``,
``shared.blend``) and keeps none of its summaries. It is a test oracle: slow
(one ``solve_ivp`` call per control sample) and batch 1 only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.constraints import constraint_groups
from usv_verify.model.controller import FilterInit
from usv_verify.model.human import joystick_force
from usv_verify.model.shared import blend, classify, update_switch

from . import closed_loop as _loop
from .simulator import ClockMode, Mode, Problem, SimOptions, Status

__all__ = ["ReferenceRun", "simulate_reference"]


class ReferenceRun(NamedTuple):
    """What :func:`simulate_reference` returns; unpacks as ``t, eta, V, status``.

    ``t`` (N,) control-sample times (s); ``eta`` (N, 3) (m, m, rad) and ``V``
    (N, 3) (m/s, m/s, rad/s) at those samples, up to but excluding the sample
    at which the run stopped; ``status`` as :class:`~usv_verify.sim.simulator.Status`
    (a ``str`` enum: ``"ok"``, ``"diverged"``, ``"barrier_breached"``,
    ``"precondition_failed"``).
    """

    t: np.ndarray
    eta: np.ndarray
    V: np.ndarray
    status: Status


def simulate_reference(
    problem: Problem,
    mode: Mode | str,
    options: SimOptions,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    method: str = "DOP853",
) -> ReferenceRun:
    """Simulate the single scenario of ``problem`` with ``solve_ivp`` between control samples.

    Parameters
    ----------
    problem : Problem
        Must hold one scenario (``problem.batch == 1``).
    mode : Mode or str
        ``"auto"``, ``"human"`` or ``"shared"``.
    options : SimOptions
        Only ``t_final``, ``dt``, ``control_every``, ``clock`` and ``blend``
        are used; the plant step ``dt`` only fixes the sample times.
    rtol, atol : float
        Tolerances of :func:`scipy.integrate.solve_ivp` on ``(eta, V)``.
    method : str
        A :func:`solve_ivp` method; a high-order explicit one suits this
        non-stiff plant.

    Returns
    -------
    ReferenceRun

    Raises
    ------
    InvalidParameter
        If ``problem.batch != 1`` or ``mode`` is not a :class:`Mode`.
    """
    if problem.batch != 1:
        raise InvalidParameter("problem", f"batch {problem.batch}", "simulate_reference needs batch 1")
    mode = coerce_enum(Mode, "mode", mode)
    ctrl, plant, dist = problem.controller, problem.plant, problem.disturbance
    dt, h, every, n_steps = options.dt, options.control_period, options.control_every, options.n_steps
    groups = constraint_groups(problem.polytope)
    one = np.ones(1, dtype=bool)

    def rhs(t, y, u):  # the plant part of the loop's one right-hand side (sim/closed_loop.py)
        return _loop.plant_rhs(y, u, plant, None if dist.is_zero else dist.evaluate(t))

    eta, V = problem.eta0.copy(), problem.V0.copy()  # (1, 3)
    cstate = ctrl.initial_state(1)
    engaged = False
    k_groups = np.ones((1, groups.n_groups))
    status = Status.OK
    ts, etas, Vs = [], [], []
    for n in range(0, n_steps + 1, every):
        t = n * dt
        eta_d, eta_d_dot = problem.reference.evaluate(t)
        u_h = joystick_force(problem.joystick.evaluate(t), problem.joystick_gain)
        just_engaged = False
        if mode is Mode.SHARED:
            k_groups = update_switch(k_groups, classify(groups.x(eta), groups.x_dot(eta[:, 2], V), problem.switch))
            now = bool(k_groups.min() == 0.0)
            just_engaged, engaged = now and not engaged, now
        elif mode is Mode.AUTO:
            just_engaged, engaged = n == 0, True
            k_groups = np.zeros_like(k_groups)
        elif mode is Mode.HUMAN:
            engaged = False
        else:
            raise InvalidParameter("mode", mode, f"must be one of {[m.value for m in Mode]}")

        if just_engaged:
            cstate = ctrl.engage(
                cstate, one, t, eta, V, eta_d, eta_d_dot,
                restart_clock=(mode is Mode.SHARED and options.clock is ClockMode.RESTART),
                init=FilterInit.ALPHA if mode is Mode.AUTO else FilterInit.VELOCITY,
            )
        tau = np.zeros((1, 3))
        if mode is not Mode.HUMAN:
            out = ctrl.output(t, eta, V, eta_d, eta_d_dot, cstate)
            if engaged and not out.valid[0]:  # same precedence as simulate's stop()
                if just_engaged:
                    status = Status.PRECONDITION_FAILED
                elif out.barrier_ok[0] and not np.isfinite(out.tau).all():
                    status = Status.DIVERGED
                else:
                    status = Status.BARRIER_BREACHED
                break
            if engaged:
                tau = out.tau
            cstate = ctrl.advance(cstate, out, h, np.array([engaged]))
        if mode is Mode.AUTO:
            u_s = tau
        elif mode is Mode.HUMAN:
            u_s = u_h
        else:
            u_s, _ = blend(k_groups, u_h, tau, options.blend)
        ts.append(t)
        etas.append(eta[0].copy())
        Vs.append(V[0].copy())

        if n == n_steps:
            break
        t_next = min(n + every, n_steps) * dt  # the last interval may be shorter
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(
                rhs, (t, t_next), _loop.pack_plant(eta[0], V[0]), method=method,
                rtol=rtol, atol=atol, args=(np.asarray(u_s[0], dtype=float),),
            )
        y = sol.y[:, -1]
        if not (sol.success and np.all(np.isfinite(y))):
            status = Status.DIVERGED
            break
        eta, V = y[None, :3], y[None, 3:]
    return ReferenceRun(t=np.asarray(ts), eta=np.reshape(etas, (-1, 3)), V=np.reshape(Vs, (-1, 3)), status=status)
