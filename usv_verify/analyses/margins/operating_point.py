"""Operating points of the frozen-time FTPPC autonomy loop: where the margins linearize it.

The closed loop of eq. 2 (plant) and eq. 21, 22, 31, 36, 37 (controller) has
21 states, ordered ::

    x = (eta 3, V 3 | alpha_c 3, kappa_hat 3, Mhat 9 row-major)

(plant 6, controller 15; :data:`STATE_NAMES`). An :class:`OperatingPoint` is a
state with the envelope time frozen: ``psi`` and ``psi_dot`` are held at their
values at the point's time ``t``, and so is the reference ``eta_d(t)``,
``eta_d_dot(t)``. After the settling time ``T`` the envelopes are constant, and
on a straight line at constant heading the error dynamics are time-invariant
(the controller sees ``eta`` only through ``eta - eta_d`` and ``phi``), so a
linearization about the settled motion is exact to first order. Before ``T``
it is a frozen-time linearization: it describes the loop "as if" the envelope
stopped shrinking, and proves nothing about the time-varying loop.

Two kinds of point: :func:`equilibrium_point` (a relative equilibrium of the
frozen-time error dynamics, solved) and :func:`trajectory_points` (samples of
a simulated autonomy-mode trajectory).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import root

from usv_verify.errors import InvalidParameter
from usv_verify.model.controller import ControllerState, FilterInit, FtppcDesign, tracking_error
from usv_verify.model.plant import VesselParams, derivatives, earth_to_body
from usv_verify.scenarios.shipped import Scenario
from usv_verify.sim import closed_loop as loop
from usv_verify.sim.simulator import Mode, SimOptions, Status, simulate

__all__ = ["STATE_NAMES", "N_PLANT", "N_CTRL", "N_STATE", "PointKind", "OperatingPoint", "equilibrium_point",
           "trajectory_points"]

STATE_NAMES = (
    "x", "y", "phi", "u", "v", "r",
    "alpha_c_u", "alpha_c_v", "alpha_c_r",
    "kappa_u", "kappa_v", "kappa_r",
    *(f"Mhat_{i}{j}" for i in range(3) for j in range(3)),
)
N_PLANT, N_CTRL, N_STATE = loop.N_PLANT, loop.N_CONTROLLER, loop.N_STATE  # the loop's one packing


class PointKind(str, enum.Enum):
    """Where an operating point comes from."""

    EQUILIBRIUM = "equilibrium"  # relative equilibrium of the frozen-time error dynamics, solved
    TRAJECTORY = "trajectory"  # a sample of a simulated trajectory (autonomy mode)



@dataclass(frozen=True, kw_only=True)
class OperatingPoint:
    """A state of the closed loop and the frozen time at which it is linearized.

    Arrays have shape (3,) except ``Mhat`` (3, 3). ``t`` (s) is the frozen
    envelope time; ``eta_d``, ``eta_d_dot`` the reference at ``t``; ``t0``,
    ``psi0_eta``, ``psi0_V`` the envelope clock of the controller state;
    ``psi_*`` the frozen envelope values and rates; ``tau`` the control at the
    point (N, N, N m). ``residual`` is the largest entry of the error-state
    derivative ``(J V - eta_d_dot, V_dot, alpha_c_dot, kappa_dot, Mhat_dot)``
    (0 at a relative equilibrium). ``h`` is the control period of the
    simulation a trajectory point was taken from (None for an equilibrium).
    """

    label: str
    kind: PointKind
    t: float
    eta: np.ndarray
    V: np.ndarray
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    alpha_c: np.ndarray
    kappa_hat: np.ndarray
    Mhat: np.ndarray
    t0: float
    psi0_eta: np.ndarray
    psi0_V: np.ndarray
    tau: np.ndarray
    psi_eta: np.ndarray
    psi_eta_dot: np.ndarray
    psi_V: np.ndarray
    psi_V_dot: np.ndarray
    residual: float
    design: FtppcDesign = field(repr=False)
    plant: VesselParams = field(repr=False)
    h: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def state(self) -> np.ndarray:
        """The 21-vector ``x`` (:data:`STATE_NAMES` gives the order; :func:`usv_verify.sim.closed_loop.pack`)."""
        return loop.pack(self.eta, self.V, self.alpha_c, self.kappa_hat, self.Mhat)

    @property
    def e_eta(self) -> np.ndarray:
        return tracking_error(self.eta, self.eta_d)

    def controller_state(self, x: np.ndarray) -> ControllerState:
        """A batched :class:`ControllerState` for states ``x`` (B, 21) with this point's clock."""
        return loop.controller_state(x, self.clock)

    @property
    def clock(self) -> ControllerState:
        """This point's controller state (batch 1), whose envelope clock the loop runs with."""
        return ControllerState(alpha_c=self.alpha_c[None], kappa_hat=self.kappa_hat[None], Mhat=self.Mhat[None],
                               t0=np.array([float(self.t0)]), psi0_eta=np.asarray(self.psi0_eta, float)[None],
                               psi0_V=np.asarray(self.psi0_V, float)[None])


def _closed_loop_rhs(point: OperatingPoint, x: np.ndarray, design: FtppcDesign, plant: VesselParams,
                     tau_override: np.ndarray | None = None):
    """``(x_dot (B, 21), out)`` of the frozen-time closed loop at states ``x`` (B, 21): the loop's one
    right-hand side (:func:`usv_verify.sim.closed_loop.closed_loop_rhs`) at the point's frozen time
    and reference."""
    return loop.closed_loop_rhs(point.t, x, design, plant, point.eta_d, point.eta_d_dot, point.clock,
                                tau=tau_override)


def _residual(point: OperatingPoint, design: FtppcDesign, plant: VesselParams) -> float:
    xdot, _ = _closed_loop_rhs(point, point.state[None, :], design, plant)
    err = xdot[0].copy()
    err[:3] -= point.eta_d_dot
    return float(np.max(np.abs(err)))


def _design_and_plant(scenario: Scenario, design, plant):
    design = scenario.controller if design is None else design
    plant = scenario.plant if plant is None else plant
    if not isinstance(design, FtppcDesign):
        raise InvalidParameter("design", design, "the margins are defined for the FTPPC design (FtppcDesign)")
    if not scenario.disturbance.is_zero:
        raise InvalidParameter("scenario.disturbance", scenario.disturbance,
                               "the linearization assumes an undisturbed plant (eq. 2 without d)")
    if scenario.actuator_limits is not None:
        raise InvalidParameter("scenario.actuator_limits", scenario.actuator_limits.tolist(),
                               "the linearization assumes no saturation; use a scenario without limits")
    return design, plant


def _point_from(label, kind, t, eta, V, eta_d, eta_d_dot, cstate: ControllerState, design, plant, *,
                h=None, notes=()) -> OperatingPoint:
    """Build an OperatingPoint from batch-1 arrays and fill in the envelope and the residual."""
    pe, pe_dot, pv, pv_dot = design.envelopes(t, cstate)
    out = design.output(t, eta[None], V[None], eta_d[None], eta_d_dot[None], cstate)
    point = OperatingPoint(
        label=label, kind=kind, t=float(t), eta=np.array(eta, dtype=float), V=np.array(V, dtype=float),
        eta_d=np.array(eta_d, dtype=float), eta_d_dot=np.array(eta_d_dot, dtype=float),
        alpha_c=cstate.alpha_c[0].copy(), kappa_hat=cstate.kappa_hat[0].copy(), Mhat=cstate.Mhat[0].copy(),
        t0=float(cstate.t0[0]), psi0_eta=cstate.psi0_eta[0].copy(), psi0_V=cstate.psi0_V[0].copy(),
        tau=out.tau[0].copy(), psi_eta=pe[0], psi_eta_dot=pe_dot[0], psi_V=pv[0], psi_V_dot=pv_dot[0],
        residual=0.0, design=design, plant=plant, h=h, notes=tuple(notes),
    )
    if not out.valid[0]:
        raise InvalidParameter("operating point", label,
                               f"the controller output is invalid there (barrier breached: z_eta = "
                               f"{out.z_eta[0].tolist()}, z_V = {out.z_V[0].tolist()})")
    return replace(point, residual=_residual(point, design, plant))


def equilibrium_point(scenario: Scenario, t: float, *, design: FtppcDesign | None = None,
                      plant: VesselParams | None = None, tol: float = 1e-10) -> OperatingPoint:
    """The relative equilibrium of the frozen-time loop on a straight, constant-heading reference.

    On ``eta_d = c0 + c1 t`` with ``c1[2] = 0`` the error dynamics at frozen
    ``psi`` have an equilibrium: the vessel moves with the reference
    (``V = J(phi)^T eta_d_dot``), the filter has converged (``omega = 0``, so
    ``alpha_c = alpha`` and ``kappa_hat = 0``), ``Mhat = -(delta/rho)
    (v_V z_V) w^T`` (eq. 37 at rest) and ``V_dot = 0``, i.e. the controller
    delivers exactly ``C(V) V + D V``. The last condition fixes the small
    residual tracking error ``e_eta``; it is solved by Newton's method
    (``scipy.optimize.root``) from ``e_eta = 0``. For ``t >= T`` this is a
    trajectory of the time-varying loop; for ``t < T`` only of the frozen one.

    Raises :class:`InvalidParameter` if the reference is not such a line or
    the solve does not reach ``tol`` (N-scaled residual).
    """
    design, plant = _design_and_plant(scenario, design, plant)
    ref = scenario.reference
    if ref.batch != 1 or np.any(ref.A != 0.0) or ref.c1[0, 2] != 0.0:
        raise InvalidParameter("scenario.reference", ref,
                               "an equilibrium needs one straight line at constant heading (A = 0, c1[2] = 0)")
    t = float(t)
    eta_d, eta_d_dot = (a[0] for a in ref.evaluate(t))
    base = design.initial_state(1)
    base = replace(base, kappa_hat=np.zeros((1, 3)))

    def complete(e):
        eta = eta_d + e
        V = earth_to_body(eta[2], eta_d_dot)
        st = replace(base, Mhat=np.zeros((1, 3, 3)))
        alpha = design.virtual_control(t, eta[None], eta_d[None], eta_d_dot[None], st)[0][0]
        st = replace(st, alpha_c=alpha[None])
        out = design.output(t, eta[None], V[None], eta_d[None], eta_d_dot[None], st)
        st = replace(st, Mhat=(out.Mhat_dot / design.gains.rho).copy())  # Mhat_dot(Mhat = 0) = -delta vz w^T
        return eta, V, st

    def v_dot(e):
        eta, V, st = complete(e)
        out = design.output(t, eta[None], V[None], eta_d[None], eta_d_dot[None], st)
        return derivatives(eta[None], V[None], out.tau, plant)[1][0] * np.diag(plant.M)

    sol = root(v_dot, np.zeros(3), method="hybr", options={"xtol": 1e-15})
    eta, V, st = complete(sol.x)
    point = _point_from(f"equilibrium at t = {t:g} s", PointKind.EQUILIBRIUM, t, eta, V, eta_d, eta_d_dot, st,
                        design, plant,
                        notes=("psi frozen at psi(t)" + ("" if t >= design.settling_time else
                                                          " before T: an equilibrium of the frozen loop only"),))
    if not point.residual <= tol:
        raise InvalidParameter("equilibrium residual", point.residual,
                               f"the Newton solve did not converge below {tol:g} ({sol.message})")
    return point


def trajectory_points(scenario: Scenario, times, *, options: SimOptions | None = None,
                      design: FtppcDesign | None = None, plant: VesselParams | None = None
                      ) -> tuple[OperatingPoint, ...]:
    """Samples of the autonomy-mode trajectory of ``scenario`` at ``times`` (s).

    The plant states come from :func:`usv_verify.sim.simulator.simulate` with
    ``keep_series=True``; the simulator does not record the controller state,
    so it is rebuilt from the recorded plant states with the very calls the
    simulator makes (``engage`` with ``FilterInit.ALPHA`` at t = 0, then
    ``output`` and ``advance`` per control sample). The rebuilt ``tau`` must
    equal the recorded one bit for bit, or this raises. Each time is rounded
    to the nearest control sample.
    """
    design, plant = _design_and_plant(scenario, design, plant)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if np.any(times < 0):
        raise InvalidParameter("times", times.tolist(), "must be >= 0")
    if options is None:
        options = SimOptions(t_final=max(float(times.max()), 0.01))
    options = replace(options, keep_series=True, record_every=1, t_final=max(options.t_final, float(times.max())))
    problem = scenario.problem(controller=design, plant=plant)
    sim = simulate(problem, Mode.AUTO, options)
    s = sim.series
    h = options.control_period
    wanted = np.rint(times / h).astype(int)
    if sim.status[0] is not Status.OK and wanted.max() >= len(s.t) - 1:
        raise InvalidParameter("times", times.tolist(), f"the simulation stopped early: {sim.messages[0]}")
    cstate = design.initial_state(1)
    points = []
    wanted_set = set(wanted.tolist())
    for n in range(int(wanted.max()) + 1):
        t = s.t[n]
        eta, V = s.eta[n], s.V[n]
        eta_d, eta_d_dot = scenario.reference.evaluate(t)
        if n == 0:
            cstate = design.engage(cstate, np.array([True]), t, eta, V, eta_d, eta_d_dot,
                                   restart_clock=False, init=FilterInit.ALPHA)
        out = design.output(t, eta, V, eta_d, eta_d_dot, cstate)
        if n in wanted_set:
            # the replay re-runs FtppcDesign (numpy) along the simulated states: it must give the
            # simulator's tau to rounding (the compiled engine agrees with numpy to rounding, not bits)
            if not np.allclose(out.tau, s.tau[n], rtol=1e-9, atol=1e-12):
                raise RuntimeError(f"the rebuilt controller state does not reproduce the simulator's tau at "
                                   f"t = {t:g} s (to 1e-9): the replay is out of step with simulate()")
            points.append(_point_from(
                f"trajectory at t = {t:g} s (h = {h * 1e3:g} ms)", PointKind.TRAJECTORY, t, eta[0], V[0],
                eta_d[0], eta_d_dot[0], cstate, design, plant, h=h,
                notes=("psi and psi_dot frozen at their values at t",)))
        cstate = design.advance(cstate, out, h, np.array([True]))
    order = {int(n): p for n, p in zip(sorted(set(wanted.tolist())), points)}
    return tuple(order[int(n)] for n in wanted)

