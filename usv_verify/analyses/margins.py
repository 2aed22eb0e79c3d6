"""Linearized robustness margins of the FTPPC autonomy loop (plant plus controller).

The closed loop of eq. 2 (plant) and eq. 21, 22, 31, 36, 37 (controller) has
21 states, ordered ::

    x = (eta 3, V 3 | alpha_c 3, kappa_hat 3, Mhat 9 row-major)

(plant 6, controller 15). It is linearized numerically (central differences)
about an :class:`OperatingPoint` with the envelope time frozen: ``psi`` and
``psi_dot`` are held at their values at the point's time ``t``, and so is the
reference ``eta_d(t)``, ``eta_d_dot(t)``. After the settling time ``T`` the
envelopes are constant, and on a straight line at constant heading the error
dynamics are time-invariant (the controller sees ``eta`` only through
``eta - eta_d`` and ``phi``), so the linearization about the settled motion is
exact to first order. Before ``T`` it is a frozen-time linearization: it
describes the loop "as if" the envelope stopped shrinking, and proves nothing
about the time-varying loop.

Two loops are built from one linearization (:class:`LoopModel`):

* continuous: the paper's loop, ``x' = A x + B u``;
* sampled: the loop the simulator runs (:mod:`usv_verify.sim.simulator`): the
  plant under zero-order hold, discretized exactly (``exp(A_p h)``), the
  controller states advanced by explicit Euler over ``h``, and ``tau``
  computed from the sampled state without a computational delay.

Conventions
-----------
The loop is broken at the plant input: three channels, surge force (N), sway
force (N), yaw moment (N m). With the loop cut, an input ``u`` drives the
plant, the controller returns ``tau``, and the loop output is ``y = -tau``:
the loop transfer is ``L = K P`` with ``K = -d tau/d(plant state)`` and the
loop is closed by **negative feedback**, ``u = -y`` (= ``tau``), closed-loop
sensitivity ``(I + L)^-1``. Margins are loop-at-a-time: channel ``i`` is cut
and the other two stay closed.

* Gain margins are factors ``k`` on the cut channel's loop gain: the upper
  margin is the smallest ``k > 1``, the lower the largest ``k < 1`` at which
  a closed-loop eigenvalue reaches the stability boundary (``inf`` and ``0``
  when there is none). They are the real-axis crossings ``L(jw) = -1/k`` of the
  Nyquist curve; for a loop whose cut channel is open-loop unstable (here:
  sway and yaw) the lower margin is as important as the upper one.
* The phase margin is ``180 + arg L`` at a gain crossover ``|L| = 1`` (the
  smallest over all crossovers), the delay margin the smallest
  ``((arg L + 180 deg) mod 360 deg) / w`` over all gain crossovers: the first
  input delay at which a closed-loop root reaches the boundary.
* Disk margins (``control.disk_margins``, balanced, skew 0): ``alpha`` and the
  gain range ``[(1 - alpha/2)/(1 + alpha/2), (1 + alpha/2)/(1 - alpha/2)]``
  and phase ``+- disk_phase_deg`` tolerated simultaneously. The multi-loop
  disk margin needs slycot in python-control (not installed); it is bounded
  here by D-scaling (:class:`MultiloopDiskMargin`).

Every margin is checked against closed-loop eigenvalues (:func:`crosscheck`):
the loop gain scaled by ``margin (1 - 1e-3)`` must keep every eigenvalue
inside the stability region and by ``margin (1 + 1e-3)`` must put one on or
over its boundary; for delays ``0.99`` / ``1.01`` times the delay margin with
a Pade approximation of order :data:`PADE_ORDER` (continuous) or the two
integer-sample delays around the margin (sampled, exact).

References: Skogestad and Postlethwaite, *Multivariable Feedback Control*
(2nd ed., 2005), sec. 2.4 and 9.1 (margins, loop-at-a-time); Seiler, Packard
and Gahinet, "An introduction to disk margins", IEEE Control Systems 40(5),
2020 (disk margins).
"""

from __future__ import annotations

import enum
import functools
import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq, minimize, minimize_scalar, root

from usv_verify.model.controller import ControllerState, FilterInit, FtppcDesign, tracking_error
from usv_verify.errors import InvalidParameter
from usv_verify.model.plant import VesselParams, derivatives, earth_to_body
from usv_verify.scenarios.shipped import Scenario
from usv_verify.sim import closed_loop as loop
from usv_verify.sim.simulator import Mode, SimOptions, Status, simulate

__all__ = [
    "CHANNELS",
    "STATE_NAMES",
    "GAIN_TOL",
    "DELAY_TOL",
    "PADE_ORDER",
    "GAIN_SCAN_LIMIT",
    "PointKind",
    "OperatingPoint",
    "Linearization",
    "LoopModel",
    "ChannelLoop",
    "ChannelMargins",
    "MultiloopDiskMargin",
    "LoopMargins",
    "MarginCheck",
    "CrossCheck",
    "LyapunovCertificate",
    "equilibrium_point",
    "trajectory_points",
    "linearize",
    "continuous_loop",
    "sampled_loop",
    "stability_measure",
    "is_stable",
    "loop_margins",
    "channel_margins",
    "siso_margins",
    "siso_crosscheck",
    "multiloop_disk_margin",
    "crosscheck",
    "lyapunov_certificate",
    "pade_delay",
    "jacobian_error",
    "default_omega",
]

#: the three loop channels at the plant input (eq. 2: tau = (X, Y, N))
CHANNELS = ("surge force", "sway force", "yaw moment")
STATE_NAMES = (
    "x", "y", "phi", "u", "v", "r",
    "alpha_c_u", "alpha_c_v", "alpha_c_r",
    "kappa_u", "kappa_v", "kappa_r",
    *(f"Mhat_{i}{j}" for i in range(3) for j in range(3)),
)
N_PLANT, N_CTRL, N_STATE = loop.N_PLANT, loop.N_CONTROLLER, loop.N_STATE  # the loop's one packing

#: relative probe on either side of a gain margin in the eigenvalue cross-check
GAIN_TOL = 1e-3
#: relative probe on either side of a (continuous) delay margin
DELAY_TOL = 1e-2
#: order of the Pade approximation of a delay (phase error < 1e-10 rad up to w tau = pi)
PADE_ORDER = 8
#: gain factors are scanned up to this value (and down to its inverse)
GAIN_SCAN_LIMIT = 1e6
#: relative central-difference step, times each state's scale
FD_STEP = 1e-5
#: a Lyapunov certificate is accepted when its robustness radius exceeds the
#: estimated Jacobian error by this factor
CERTIFICATE_SAFETY = 10.0


def _ct():
    """python-control, imported on first use: importing it loads matplotlib.pyplot (its plotting module),
    which no import of this package should (``tests/test_figures_import.py``)."""
    import control
    return control


class PointKind(str, enum.Enum):
    """Where an operating point comes from."""

    EQUILIBRIUM = "equilibrium"  # relative equilibrium of the frozen-time error dynamics, solved
    TRAJECTORY = "trajectory"  # a sample of a simulated trajectory (autonomy mode)


# -- operating points ---------------------------------------------------------------------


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
        """The 21-vector ``x`` (see the module docstring for the order; :func:`usv_verify.sim.closed_loop.pack`)."""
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


# -- linearization ------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Linearization:
    """Jacobians of the frozen-time closed loop at an operating point.

    Plant ``dx_p' = A_p dx_p + B_p dtau``; controller ``dx_c' = A_c dx_c + B_c dx_p``,
    ``dtau = C_c dx_c + D_c dx_p`` (shapes (6,6), (6,3), (15,15), (15,6),
    (3,15), (3,6)). ``step`` is the relative central-difference step ``s``;
    ``coarse`` the same Jacobians with step ``2 s``, from which the
    differentiation error of any loop built from them is estimated
    (:func:`jacobian_error`); ``jacobian_error`` is that estimate for the
    continuous closed-loop matrix (spectral norm).
    """

    point: OperatingPoint
    A_p: np.ndarray
    B_p: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray
    step: float
    coarse: "Linearization | None" = field(default=None, repr=False, compare=False)
    notes: tuple[str, ...] = ()

    @property
    def closed_loop(self) -> np.ndarray:
        """The 21 x 21 closed-loop matrix ``[[A_p + B_p D_c, B_p C_c], [B_c, A_c]]``."""
        return _cl_matrix(self.A_p, self.B_p, self.A_c, self.B_c, self.C_c, self.D_c)

    @property
    def jacobian_error(self) -> float:
        if self.coarse is None:
            return math.inf
        return float(np.linalg.norm(self.closed_loop - self.coarse.closed_loop, 2))


def _cl_matrix(A_p, B_p, A_c, B_c, C_c, D_c):
    return np.block([[A_p + B_p @ D_c, B_p @ C_c], [B_c, A_c]])


def _scales(point: OperatingPoint) -> np.ndarray:
    """Per-state scale of the central-difference step: the envelope width for errors and velocities."""
    return np.concatenate([
        point.psi_eta, point.psi_V, point.psi_V, np.ones(3), np.maximum(np.abs(point.Mhat.ravel()), 1e-2),
    ])


def _jacobians(point, design, plant, rel):
    x0 = point.state
    steps = rel * _scales(point)
    X = np.repeat(x0[None], 2 * N_STATE + 1, axis=0)  # the last row is the point itself
    idx = np.arange(N_STATE)
    X[2 * idx, idx] += steps
    X[2 * idx + 1, idx] -= steps
    xdot, out = _closed_loop_rhs(point, X, design, plant, tau_override=np.broadcast_to(point.tau, (X.shape[0], 3)))
    if not out.valid.all():
        raise InvalidParameter("step", rel, "a perturbed state leaves the barrier; use a smaller step")
    G = np.concatenate([out.tau, xdot[:, N_PLANT:]], axis=1)[:-1]  # controller outputs (tau, x_c_dot)
    dG = ((G[0::2] - G[1::2]) / (2 * steps[:, None])).T  # (18, 21)
    dF = ((xdot[0:-1:2, :N_PLANT] - xdot[1::2, :N_PLANT]) / (2 * steps[:, None])).T  # plant (6, 21) at fixed tau
    # eq. 22, kappa_dot = b |omega| - b_bar kappa: differentiate |.| analytically, the rest (omega =
    # alpha_c - alpha, smooth) by the same central differences; sign(0) = 0 is the mean one-sided slope
    omega = X[:, 6:9] - out.alpha
    d_omega = ((omega[0:-1:2] - omega[1::2]) / (2 * steps[:, None])).T  # (3, 21)
    f = design.filt
    kappa_rows = f.b * np.sign(omega[-1])[:, None] * d_omega
    kappa_rows[:, 9:12] -= f.b_bar * np.eye(3)
    dG[6:9] = kappa_rows
    A_p = dF[:, :N_PLANT]
    # B_p: plant derivative in tau, by central differences too (it is [0; M^-1] for eq. 2)
    tsteps = rel * np.maximum(np.abs(point.tau), 1.0)
    T = np.repeat(point.tau[None], 6, axis=0)
    T[0::2] += np.diag(tsteps)
    T[1::2] -= np.diag(tsteps)
    xs = np.repeat(x0[None], 6, axis=0)
    fp = loop.plant_rhs(xs, T, plant)
    B_p = ((fp[0::2] - fp[1::2]) / (2 * tsteps[:, None])).T
    D_c, C_c = dG[:3, :N_PLANT], dG[:3, N_PLANT:]
    B_c, A_c = dG[3:, :N_PLANT], dG[3:, N_PLANT:]
    return A_p, B_p, A_c, B_c, C_c, D_c


def linearize(point: OperatingPoint, *, step: float = FD_STEP) -> Linearization:
    """Central-difference Jacobians of the frozen-time closed loop at ``point``.

    The step for state ``j`` is ``step`` times its scale (the envelope width
    ``psi`` for position, heading and velocity errors and for ``alpha_c``;
    1 for ``kappa_hat``; ``max(|Mhat_ij|, 0.01)`` for ``Mhat``). All 42
    perturbed states are evaluated in one batched controller call. The error
    is estimated by repeating with ``2 step``.

    Notes
    -----
    ``kappa_hat_dot = b |omega| - b_bar kappa_hat`` (eq. 22) is not
    differentiable at ``omega = 0``; a central difference whose stencil
    straddles the kink returns a slope anywhere in ``[-b, b]`` (seen on the
    transient, where some ``|omega_i|`` pass through 0). So its rows are
    formed as ``b sign(omega) d omega/dx - b_bar d kappa/dx`` with
    ``d omega/dx`` (``omega = alpha_c - alpha``, smooth) by central
    differences. At ``omega = 0`` (the settled loop) ``sign(0) = 0`` is the
    mean of the one-sided slopes; there ``kappa_hat = 0`` too, and the
    ``kappa`` states do not feed back to first order
    (``d/d kappa [kappa tanh(kappa omega/m)] = 0``), so the eigenvalues and the
    loop transfer do not depend on the slope chosen in ``[-b, b]``.
    """
    design, plant = point.design, point.plant
    notes = []
    alpha0 = design.virtual_control(point.t, point.eta[None], point.eta_d[None], point.eta_d_dot[None],
                                    point.controller_state(point.state[None]))[0][0]
    omega0 = point.alpha_c - alpha0
    if np.any(omega0 == 0.0):
        notes.append("omega = 0 in some channel: eq. 22 has its kink there; the kappa rows use the mean slope "
                     "(sign(0) = 0)" + ("; kappa_hat = 0 too, so the choice does not matter"
                                         if np.all(point.kappa_hat[omega0 == 0.0] == 0.0) else ""))
    coarse = Linearization(point=point, **dict(zip(_JAC_NAMES, _jacobians(point, design, plant, 2.0 * step))),
                           step=2.0 * step, notes=tuple(notes))
    return Linearization(point=point, **dict(zip(_JAC_NAMES, _jacobians(point, design, plant, step))),
                         step=step, coarse=coarse, notes=tuple(notes))


_JAC_NAMES = ("A_p", "B_p", "A_c", "B_c", "C_c", "D_c")


def jacobian_error(model: "LoopModel") -> float:
    """Estimated differentiation error of ``model``'s closed-loop matrix (spectral norm).

    The same loop is rebuilt from the Jacobians at twice the step; for a
    second-order central difference this overestimates the truncation error
    of the fine Jacobians by about 3 (and includes their rounding error).
    """
    lin = model.linearization
    if lin is None or lin.coarse is None:
        return math.inf
    other = continuous_loop(lin.coarse) if model.dt == 0 else sampled_loop(lin.coarse, model.dt)
    return float(np.linalg.norm(model.closed_loop() - other.closed_loop(), 2))


# -- loop models --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ChannelLoop:
    """SISO loop of one channel with the other two closed: ``x' = A x + b u``, ``y = c x``."""

    channel: int
    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    dt: float

    def response(self, w) -> np.ndarray:
        """``L(jw)`` (continuous) or ``L(exp(jw dt))`` (sampled) at frequencies ``w`` (rad/s)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        s = np.exp(1j * w * self.dt) if self.dt > 0 else 1j * w
        n = self.A.shape[0]
        out = np.empty(w.shape, dtype=complex)
        eye = np.eye(n)
        for lo in range(0, w.size, 512):
            sl = slice(lo, lo + 512)
            M = s[sl, None, None] * eye - self.A
            out[sl] = np.linalg.solve(M, np.broadcast_to(self.b, (M.shape[0], n))[..., None])[..., 0] @ self.c
        return out

    def system(self) -> "control.StateSpace":
        return _ct().ss(self.A, self.b[:, None], self.c[None, :], 0.0, self.dt)

    def closed_loop(self, k: float = 1.0) -> np.ndarray:
        """Closed-loop matrix with the loop gain scaled by ``k`` (negative feedback)."""
        return self.A - k * np.outer(self.b, self.c)


@dataclass(frozen=True, kw_only=True)
class LoopModel:
    """The loop broken at the plant input: ``x+ = A x + B u``, ``y = C x = -tau`` (D = 0).

    ``dt = 0`` is the continuous loop, ``dt = h > 0`` the sampled one
    (``x[k+1] = A x[k] + B u[k]``). Closing it by ``u = -y`` gives the
    closed loop (``A - B C``). ``linearization`` is where it came from (None
    for a loop given directly, e.g. in tests).
    """

    label: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    linearization: Linearization | None = None

    @property
    def discrete(self) -> bool:
        return self.dt > 0

    def system(self) -> "control.StateSpace":
        """``L = K P`` as a python-control StateSpace (3 x 3, negative-feedback convention)."""
        return _ct().ss(self.A, self.B, self.C, np.zeros((3, 3)), self.dt)

    def closed_loop(self, gains=(1.0, 1.0, 1.0)) -> np.ndarray:
        """Closed-loop matrix ``A - B diag(gains) C``."""
        return self.A - self.B @ np.diag(np.asarray(gains, dtype=float)) @ self.C

    def channel(self, i: int) -> ChannelLoop:
        """The SISO loop of channel ``i``, the other channels closed."""
        if i not in (0, 1, 2):
            raise InvalidParameter("channel", i, "must be 0 (surge), 1 (sway) or 2 (yaw)")
        others = [j for j in range(3) if j != i]
        A_i = self.A - self.B[:, others] @ self.C[others, :]
        return ChannelLoop(channel=i, A=A_i, b=self.B[:, i].copy(), c=self.C[i, :].copy(), dt=self.dt)


def continuous_loop(lin: Linearization) -> LoopModel:
    """The paper's continuous-time loop, broken at the plant input."""
    A = np.block([[lin.A_p, np.zeros((N_PLANT, N_CTRL))], [lin.B_c, lin.A_c]])
    B = np.vstack([lin.B_p, np.zeros((N_CTRL, 3))])
    C = -np.hstack([lin.D_c, lin.C_c])
    return LoopModel(label=f"continuous, {lin.point.label}", A=A, B=B, C=C, dt=0.0, linearization=lin)


def sampled_loop(lin: Linearization, h: float) -> LoopModel:
    """The sampled loop the simulator runs at period ``h`` (s): ZOH plant, Euler controller.

    ``x_p[k+1] = Phi x_p[k] + Gamma u[k]`` with ``Phi = exp(A_p h)``,
    ``Gamma = int_0^h exp(A_p s) ds B_p``; ``x_c[k+1] = x_c[k] + h (A_c x_c[k]
    + B_c x_p[k])``; ``u[k] = tau[k] = C_c x_c[k] + D_c x_p[k]`` (no
    computational delay, as in :func:`usv_verify.sim.simulator.simulate`).
    """
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise InvalidParameter("h", h, "must be a positive finite period (s)")
    E = sla.expm(np.block([[lin.A_p, lin.B_p], [np.zeros((3, N_PLANT + 3))]]) * h)
    Phi, Gamma = E[:N_PLANT, :N_PLANT], E[:N_PLANT, N_PLANT:]
    A = np.block([[Phi, np.zeros((N_PLANT, N_CTRL))], [h * lin.B_c, np.eye(N_CTRL) + h * lin.A_c]])
    B = np.vstack([Gamma, np.zeros((N_CTRL, 3))])
    C = -np.hstack([lin.D_c, lin.C_c])
    return LoopModel(label=f"sampled h = {h * 1e3:g} ms, {lin.point.label}", A=A, B=B, C=C, dt=float(h),
                     linearization=lin)


# -- stability ----------------------------------------------------------------------------


def stability_measure(A: np.ndarray, dt: float) -> float:
    """Spectral abscissa ``max Re(lambda)`` (1/s) for ``dt = 0``, ``max |lambda| - 1`` for ``dt > 0``.

    Negative means asymptotically stable.
    """
    ev = np.linalg.eigvals(A)
    return float(np.max(np.abs(ev)) - 1.0) if dt > 0 else float(np.max(ev.real))


def _stab_tol(A: np.ndarray) -> float:
    """Eigenvalues within this of the boundary count as "on" it (rounding of a normwise-stable solver)."""
    return 1e3 * np.finfo(float).eps * max(1.0, float(np.linalg.norm(A)))


def is_stable(A: np.ndarray, dt: float) -> bool:
    """Every eigenvalue inside the stability region by more than the rounding tolerance."""
    return bool(stability_measure(A, dt) < -_stab_tol(A))


# -- margins ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ChannelMargins:
    """Loop-at-a-time margins of one channel (the other two closed).

    ``gain_margin`` (factor > 1, ``inf`` if no crossing) and
    ``gain_margin_low`` (factor < 1; 0 if the gain may drop to 0) with their
    phase-crossover frequencies ``w_phase_cross`` / ``w_phase_cross_low``
    (rad/s, None without a crossing); ``phase_margin_deg`` (smallest over the
    gain crossovers, ``inf`` without one) at ``w_gain_cross``;
    ``delay_margin_s`` (s; for a sampled loop also in samples,
    ``delay_margin_samples``) at ``w_delay``; disk margin ``alpha`` (balanced,
    python-control) with the gain range and phase it guarantees and its
    frequency ``w_disk``. ``critical_gains`` lists every real-axis crossing
    (factor, frequency). ``python_control`` holds ``stability_margins`` on the
    same frequency grid (all gain and phase margins it found) for comparison.
    """

    channel: str
    gain_margin: float
    gain_margin_low: float
    w_phase_cross: float | None
    w_phase_cross_low: float | None
    phase_margin_deg: float
    w_gain_cross: float | None
    delay_margin_s: float
    w_delay: float | None
    delay_margin_samples: float | None
    disk_margin_alpha: float
    disk_gain_range: tuple[float, float]
    disk_phase_deg: float
    w_disk: float | None
    open_loop_unstable_poles: int
    critical_gains: tuple[tuple[float, float], ...]
    gain_crossovers: tuple[float, ...]
    python_control: dict
    notes: tuple[str, ...] = ()

    @property
    def gain_margin_db(self) -> float:
        return _db(self.gain_margin)

    @property
    def gain_margin_low_db(self) -> float:
        """Negative dB (``-inf`` when the gain may drop to 0)."""
        return _db(self.gain_margin_low)

    def to_json(self) -> dict:
        return {
            "channel": self.channel,
            "gain_margin": _num(self.gain_margin), "gain_margin_db": _num(self.gain_margin_db),
            "w_phase_cross": self.w_phase_cross,
            "gain_margin_low": _num(self.gain_margin_low), "gain_margin_low_db": _num(self.gain_margin_low_db),
            "w_phase_cross_low": self.w_phase_cross_low,
            "phase_margin_deg": _num(self.phase_margin_deg), "w_gain_cross": self.w_gain_cross,
            "delay_margin_s": _num(self.delay_margin_s), "w_delay": self.w_delay,
            "delay_margin_samples": _num(self.delay_margin_samples),
            "disk_margin_alpha": _num(self.disk_margin_alpha),
            "disk_gain_range": [_num(g) for g in self.disk_gain_range],
            "disk_gain_margin_db": _num(_db(min(self.disk_gain_range[1], 1.0 / self.disk_gain_range[0])
                                            if self.disk_gain_range[0] > 0 else math.inf)),
            "disk_phase_deg": _num(self.disk_phase_deg), "w_disk": self.w_disk,
            "open_loop_unstable_poles": self.open_loop_unstable_poles,
            "critical_gains": [[_num(k), w] for k, w in self.critical_gains],
            "gain_crossovers": list(self.gain_crossovers),
            "python_control": self.python_control, "notes": list(self.notes),
        }


@dataclass(frozen=True, kw_only=True)
class MultiloopDiskMargin:
    """Simultaneous (multi-loop) balanced disk margin, bounded by structured singular values.

    ``alpha_lower`` uses the D-scaled upper bound of ``mu`` (guaranteed:
    independent disk perturbations of size ``alpha_lower`` in all three
    channels keep the loop stable, on the frequency grid); ``alpha_upper``
    uses the lower bound ``mu >= spectral radius``. ``w`` is the frequency of
    the worst D-scaled bound. python-control's ``disk_margins`` needs slycot
    for MIMO loops, which is not installed.
    """

    alpha_lower: float
    alpha_upper: float
    gain_range: tuple[float, float]
    phase_deg: float
    w: float | None
    method: str = "min over diagonal D of sigma_max(D (S - I/2) D^-1), Nelder-Mead, per frequency"


@dataclass(frozen=True, kw_only=True)
class LoopMargins:
    """Margins of every channel of one loop, with its nominal closed-loop poles.

    ``stable`` and ``stability_measure`` (max Re lambda in 1/s, or
    ``max |z| - 1``) describe the nominal closed loop; ``min_damping`` is the
    smallest damping ratio of its poles (for a sampled loop through
    ``s = log(z)/h``) and ``w_min_damping`` that pole's frequency. Margins are
    meaningful only when ``stable``.
    """

    label: str
    operating_point: OperatingPoint | None
    dt: float
    channels: tuple[ChannelMargins, ...]
    closed_loop_poles: np.ndarray
    stable: bool
    stability_measure: float
    min_damping: float
    w_min_damping: float
    multiloop_disk: MultiloopDiskMargin | None
    omega_range: tuple[float, float, int]
    notes: tuple[str, ...] = ()

    def channel(self, name_or_index) -> ChannelMargins:
        i = CHANNELS.index(name_or_index) if isinstance(name_or_index, str) else int(name_or_index)
        return self.channels[i]

    def to_json(self) -> dict:
        ml = self.multiloop_disk
        return {
            "label": self.label, "dt": self.dt, "stable": self.stable,
            "stability_measure": self.stability_measure,
            "min_damping": self.min_damping, "w_min_damping": self.w_min_damping,
            "channels": [c.to_json() for c in self.channels],
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in _sorted_poles(self.closed_loop_poles)],
            "multiloop_disk": None if ml is None else {
                "alpha_lower": ml.alpha_lower, "alpha_upper": ml.alpha_upper,
                "gain_range": [_num(g) for g in ml.gain_range], "phase_deg": ml.phase_deg, "w": ml.w,
                "method": ml.method},
            "omega_range": list(self.omega_range), "notes": list(self.notes),
        }


def _num(x):
    """A JSON-safe float: ``inf`` as the string "inf" (never NaN silently)."""
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        raise ValueError("a margin came out NaN")
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _db(k: float) -> float:
    if k == 0.0:
        return -math.inf
    return math.inf if math.isinf(k) else 20.0 * math.log10(k)


def _sorted_poles(p):
    return sorted(np.asarray(p), key=lambda z: (-z.real, abs(z.imag)))


def _damping(poles: np.ndarray, dt: float) -> tuple[float, float]:
    s = np.log(poles.astype(complex)) / dt if dt > 0 else poles.astype(complex)
    mag = np.abs(s)
    zeta = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), -1.0)
    k = int(np.argmin(zeta))
    return float(zeta[k]), float(abs(s[k].imag))


def default_omega(loop: LoopModel | ChannelLoop, *, per_decade: int = 150) -> np.ndarray:
    """A logarithmic grid covering the loop's dynamics, with every pole frequency inserted.

    Continuous: from ``min(1e-3, |lambda|_min/100)`` to ``max(1e4, 100 |lambda|_max)``
    rad/s; sampled: up to the Nyquist frequency ``pi/h`` included. Each pole
    frequency ``|Im s|`` is inserted with neighbours at ``1 +- 1e-4``, so a
    lightly damped resonance is never stepped over; crossings found on the
    grid are refined by root finding, so the density only has to separate them.
    """
    ev = np.concatenate([np.linalg.eigvals(loop.A), np.linalg.eigvals(loop.closed_loop())])
    s = np.log(ev[np.abs(ev) > 1e-12].astype(complex)) / loop.dt if loop.dt > 0 else ev
    mags = np.abs(s[np.abs(s) > 1e-9])
    w_lo = min(1e-3, mags.min() / 100.0) if mags.size else 1e-3
    if loop.dt > 0:
        w_hi = math.pi / loop.dt
    else:
        w_hi = max(1e4, 100.0 * mags.max()) if mags.size else 1e4
    n = int(per_decade * math.log10(w_hi / w_lo)) + 1
    grid = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    extra = np.abs(s.imag)
    extra = extra[(extra > w_lo) & (extra < w_hi)]
    grid = np.unique(np.concatenate([grid, extra, extra * (1 - 1e-4), extra * (1 + 1e-4), [w_hi]]))
    return grid[grid <= w_hi]


def _roots_of(fun, w: np.ndarray, vals: np.ndarray) -> list[float]:
    """Roots of a real function of w sampled as ``vals`` on ``w``, refined by Brent's method."""
    roots = []
    exact = np.flatnonzero(vals == 0.0)
    roots.extend(float(w[k]) for k in exact)
    sign = np.sign(vals)
    for k in np.flatnonzero(sign[:-1] * sign[1:] < 0):
        roots.append(float(brentq(fun, w[k], w[k + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)))
    return sorted(set(roots))


def _dc_gain(ch: ChannelLoop) -> complex | None:
    """``L(0)`` (continuous) or ``L(1)`` (sampled); None when the loop has a pole there (integrator)."""
    n = ch.A.shape[0]
    M = (np.eye(n) if ch.dt > 0 else 0.0) - ch.A
    if np.linalg.cond(M) > 1e12:
        return None
    return complex(ch.c @ np.linalg.solve(M, ch.b))


def channel_margins(model: LoopModel, i: int, omega: np.ndarray | None = None) -> ChannelMargins:
    """Loop-at-a-time margins of channel ``i`` of ``model`` (see the module docstring)."""
    return siso_margins(model.channel(i), omega, name=CHANNELS[i])


def siso_margins(ch: ChannelLoop, omega: np.ndarray | None = None, *, name: str = "loop") -> ChannelMargins:
    """Gain, phase, delay and disk margins of the SISO loop ``ch`` (negative feedback).

    Crossings are located on ``omega`` (default :func:`default_omega`) and
    refined by Brent's method on the exact state-space response; the
    frequency ``w = 0`` (and ``pi/h`` for a sampled loop) is included.
    """
    omega = default_omega(ch) if omega is None else np.asarray(omega, dtype=float)
    notes: list[str] = []
    Lw = ch.response(omega)

    def im(w):
        return float(ch.response(w)[0].imag)

    def mag_minus_1(w):
        return float(abs(ch.response(w)[0]) - 1.0)

    # real-axis crossings L(jw) = -1/k
    crit: list[tuple[float, float]] = []
    for w in _roots_of(im, omega, Lw.imag):
        L = ch.response(w)[0]
        if L.real < 0:
            crit.append((-1.0 / L.real, w))
    L0 = _dc_gain(ch)
    if L0 is None:
        crit.append((0.0, 0.0))
        notes.append("the cut channel has a pole at w = 0 (integrator): the gain cannot drop to 0")
    elif L0.real < 0:
        crit.append((-1.0 / L0.real, 0.0))
    if ch.dt > 0:
        Lny = ch.response(math.pi / ch.dt)[0]
        if Lny.real < 0 and abs(Lny.imag) <= 1e-9 * max(1.0, abs(Lny)):
            crit.append((-1.0 / Lny.real, math.pi / ch.dt))
    crit = sorted(set(crit))
    above = [(k, w) for k, w in crit if k > 1.0]
    below = [(k, w) for k, w in crit if k < 1.0]
    gm, w_gm = (min(above) if above else (math.inf, None))
    gml, w_gml = (max(below) if below else (0.0, None))

    # gain crossovers |L| = 1
    wcs = _roots_of(mag_minus_1, omega, np.abs(Lw) - 1.0)
    pm, w_pm, dm, w_dm = math.inf, None, math.inf, None
    for w in wcs:
        ang = float(np.angle(ch.response(w)[0]))
        pm_w = math.degrees(math.remainder(ang + math.pi, 2 * math.pi))  # in (-180, 180]
        lag = (ang + math.pi) % (2 * math.pi)  # phase the loop may still lose (rad), in [0, 2 pi)
        if abs(pm_w) < abs(pm) or math.isinf(pm):
            pm, w_pm = pm_w, w
        if lag / w < dm:
            dm, w_dm = lag / w, w
    if w_pm is None:
        notes.append("no gain crossover: |L| < 1 or > 1 at every frequency of the grid")

    # disk margin: python-control on the grid, with the refined worst frequency inserted
    w_star = _worst_disk_frequency(ch, omega, Lw)
    omega_dm = np.unique(np.concatenate([omega, [w_star]]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        DM, DGM, DPM = _ct().disk_margins(ch.system(), omega_dm, skew=0.0, returnall=True)
        gms, pms, _sms, wpcs, wgcs, _wms = _ct().stability_margins(_ct().frd(Lw, omega), returnall=True)
    notes.extend(f"python-control warned: {w.category.__name__}: {w.message}" for w in caught)
    k = int(np.argmin(DM))
    alpha = float(DM[k])
    g_lo, g_hi = _disk_range(alpha)
    disk_phase = _disk_phase(alpha)
    if ch.dt > 0:
        pc_gms = np.asarray(gms, dtype=float)
        for k_, w_ in crit:
            if w_ == math.pi / ch.dt and not np.any(np.abs(pc_gms - k_) <= 1e-3 * k_):
                notes.append(f"python-control's stability_margins reports no crossing at the Nyquist frequency "
                             f"(it leaves out z = -1); found here: gain factor {k_:.6g} at {w_:.6g} rad/s")
    n_unstable = int(np.sum(_outside(np.linalg.eigvals(ch.A), ch.dt)))
    if n_unstable:
        notes.append(f"the cut channel is open-loop unstable ({n_unstable} poles): the lower gain margin matters")
    pc = {
        "gain_margins": [_num(g) for g in np.asarray(gms, dtype=float)],
        "w_phase_cross": [float(w) for w in np.asarray(wpcs)],
        "phase_margins_deg": [float(p) for p in np.asarray(pms)],
        "w_gain_cross": [float(w) for w in np.asarray(wgcs)],
        "disk_margin_alpha": alpha,
        "disk_gain_margin_db": _num(float(DGM[k])),
        "disk_phase_deg": _num(float(DPM[k])),
        "method": "stability_margins(frd(L(jw), omega)) on our response; disk_margins(L, omega + [w_disk]); "
                  "python-control " + _ct().__version__,
    }
    return ChannelMargins(
        channel=name, gain_margin=float(gm), gain_margin_low=float(gml), w_phase_cross=w_gm,
        w_phase_cross_low=w_gml, phase_margin_deg=float(pm), w_gain_cross=w_pm, delay_margin_s=float(dm),
        w_delay=w_dm, delay_margin_samples=(float(dm / ch.dt) if ch.dt > 0 else None),
        disk_margin_alpha=alpha, disk_gain_range=(g_lo, g_hi), disk_phase_deg=disk_phase,
        w_disk=float(omega_dm[k]), open_loop_unstable_poles=n_unstable,
        critical_gains=tuple((float(k_), float(w_)) for k_, w_ in crit), gain_crossovers=tuple(wcs),
        python_control=pc, notes=tuple(notes),
    )


def _worst_disk_frequency(ch: ChannelLoop, omega: np.ndarray, Lw: np.ndarray) -> float:
    """The frequency of the largest ``|S - 1/2| = |1/(1 + L) - 1/2|``, refined between grid neighbours."""
    f = np.abs(1.0 / (1.0 + Lw) - 0.5)
    k = int(np.argmax(f))
    lo, hi = omega[max(k - 1, 0)], omega[min(k + 1, omega.size - 1)]
    if hi <= lo:
        return float(omega[k])

    def neg(logw):
        L = ch.response(math.exp(logw))[0]
        return -abs(1.0 / (1.0 + L) - 0.5)

    res = minimize_scalar(neg, bounds=(math.log(lo), math.log(hi)), method="bounded",
                          options={"xatol": 1e-10})
    return float(math.exp(res.x)) if -res.fun >= f[k] else float(omega[k])


def _outside(ev, dt):
    return (np.abs(ev) >= 1.0) if dt > 0 else (ev.real >= 0.0)


def _disk_range(alpha: float) -> tuple[float, float]:
    """Gain range ``[(1 - a/2)/(1 + a/2), (1 + a/2)/(1 - a/2)]`` of a balanced disk (``inf`` for a >= 2)."""
    lo = (1.0 - alpha / 2.0) / (1.0 + alpha / 2.0)
    hi = (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0) if alpha < 2.0 else math.inf
    return max(lo, 0.0) if alpha < 2.0 else 0.0, hi


def _disk_phase(alpha: float) -> float:
    """Phase (deg) of a balanced disk: ``2 atan(alpha/2)`` (90 deg at alpha = 2, inf beyond)."""
    return math.degrees(2.0 * math.atan(alpha / 2.0)) if alpha <= 2.0 else math.inf


def multiloop_disk_margin(model: LoopModel, omega: np.ndarray | None = None) -> MultiloopDiskMargin:
    """Bounds on the balanced multi-loop disk margin ``1 / max_w mu(S - I/2)`` (diagonal complex blocks)."""
    omega = default_omega(model) if omega is None else np.asarray(omega, dtype=float)
    s = np.exp(1j * omega * model.dt) if model.dt > 0 else 1j * omega
    n = model.A.shape[0]
    eye = np.eye(n)
    Lw = np.empty((omega.size, 3, 3), dtype=complex)
    for lo in range(0, omega.size, 512):
        sl = slice(lo, lo + 512)
        m = s[sl].size
        X = np.linalg.solve(s[sl, None, None] * eye - model.A, np.broadcast_to(model.B, (m, n, 3)))
        Lw[sl] = model.C @ X
    S = np.linalg.inv(np.eye(3) + Lw)
    Mw = S - 0.5 * np.eye(3)
    smax = np.linalg.svd(Mw, compute_uv=False)[:, 0]
    rho = np.max(np.abs(np.linalg.eigvals(Mw)), axis=1)
    order = np.argsort(-smax)
    best, w_best, d0 = 0.0, None, np.zeros(2)

    def scaled(d, M):
        D = np.exp(np.array([d[0], d[1], 0.0]))
        return np.linalg.norm((D[:, None] * M) / D[None, :], 2)

    for k in order:
        if smax[k] <= best:
            break  # the unscaled bound is already below the worst scaled one
        res = minimize(scaled, d0, args=(Mw[k],), method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-10, "maxiter": 400})
        mu_ub = min(float(res.fun), float(smax[k]))
        if mu_ub > best:
            best, w_best, d0 = mu_ub, float(omega[k]), res.x
    mu_lb = float(rho.max())
    a_lo = 1.0 / best if best > 0 else math.inf
    a_hi = 1.0 / mu_lb if mu_lb > 0 else math.inf
    return MultiloopDiskMargin(alpha_lower=a_lo, alpha_upper=a_hi, gain_range=_disk_range(a_lo),
                               phase_deg=_disk_phase(a_lo), w=w_best)


def loop_margins(model: LoopModel, omega: np.ndarray | None = None, *, multiloop: bool = True) -> LoopMargins:
    """Loop-at-a-time margins of all three channels and the nominal closed-loop poles.

    With ``multiloop`` also the bounds of :class:`MultiloopDiskMargin`, on the
    grid plus each channel's worst disk frequency; its upper bound is also
    capped by the smallest loop-at-a-time disk margin (a perturbation of one
    channel is one of the simultaneous ones).
    """
    Acl = model.closed_loop()
    poles = np.linalg.eigvals(Acl)
    zeta, wz = _damping(poles, model.dt)
    channels = tuple(channel_margins(model, i, omega) for i in range(3))
    lin = model.linearization
    notes = [] if lin is None else list(lin.notes) + list(lin.point.notes)
    stable = is_stable(Acl, model.dt)
    if not stable:
        notes.append("the nominal closed loop is not stable: the margins below are not stability margins")
    grid = default_omega(model) if omega is None else np.asarray(omega, dtype=float)
    ml = None
    if multiloop:
        extra = [c.w_disk for c in channels if c.w_disk is not None]
        ml = multiloop_disk_margin(model, np.unique(np.concatenate([grid, extra])))
        cap = min(c.disk_margin_alpha for c in channels)
        ml = replace(ml, alpha_upper=min(ml.alpha_upper, cap))
    return LoopMargins(
        label=model.label, operating_point=None if lin is None else lin.point, dt=model.dt, channels=channels,
        closed_loop_poles=poles, stable=stable, stability_measure=stability_measure(Acl, model.dt),
        min_damping=zeta, w_min_damping=wz, multiloop_disk=ml,
        omega_range=(float(grid[0]), float(grid[-1]), int(grid.size)), notes=tuple(notes),
    )


# -- delays -------------------------------------------------------------------------------


def pade_delay(tau: float, order: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space ``(A, B, C, D)`` of the ``[order/order]`` Pade approximation of ``exp(-s tau)``.

    Built for unit delay (``control.pade(1, order)``) and time-scaled
    (``A/tau``, ``B/tau``) so that the coefficients stay well conditioned.
    """
    if not tau > 0:
        raise InvalidParameter("tau", tau, "must be > 0 (s)")
    A, B, C, D = _unit_pade(int(order))
    return A / tau, B / tau, C.copy(), D.copy()


@functools.lru_cache(maxsize=None)
def _unit_pade(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The balanced realization of the unit-delay Pade approximation (read-only; computed once per order:
    the eigenvalue cross-checks ask for thousands of delays)."""
    num, den = _ct().pade(1.0, order)
    A, B, C, D = (np.asarray(m, dtype=float) for m in _ct().ssdata(_ct().tf2ss(num, den)))
    # diagonal similarity that balances the companion form (its entries span 1 .. 5e8 for order 8)
    _, (scale, perm) = sla.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * (1.0 / scale)[:, None] * scale[None, :], B / scale[:, None], C * scale[None, :]
    for m in (A, B, C, D):
        m.setflags(write=False)
    return A, B, C, D


def _with_delay_continuous(ch: ChannelLoop, tau: float, order: int = PADE_ORDER) -> np.ndarray:
    """Closed loop of channel ``ch`` with the delay ``tau`` (Pade) in the cut channel."""
    Ad, Bd, Cd, Dd = pade_delay(tau, order)
    b, c = ch.b[:, None], ch.c[None, :]
    return np.block([[ch.A - b @ (Dd @ c), -b @ Cd], [Bd @ c, Ad]])


def _with_delay_samples(ch: ChannelLoop, n: int) -> np.ndarray:
    """Closed loop of a sampled channel with an exact delay of ``n`` samples in the cut channel."""
    if n == 0:
        return ch.closed_loop()
    S = np.eye(n, k=-1)  # shift register: d[0] <- y, d[j] <- d[j-1]; the plant sees u = -d[n-1]
    top = np.hstack([ch.A, -np.outer(ch.b, np.eye(n)[-1])])
    bottom = np.hstack([np.outer(np.eye(n)[0], ch.c), S])
    return np.vstack([top, bottom])


# -- cross-check against eigenvalues --------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class MarginCheck:
    """One margin of one channel confronted with closed-loop eigenvalues.

    ``probe_inside`` / ``probe_outside``: the gain factor, delay (s) or
    delay (samples) tested just inside and just outside the margin;
    ``measure_*`` the stability measure there (negative: stable);
    ``eigen_value`` the boundary found from eigenvalues alone (scan and
    bisection, no frequency response); ``agrees`` when inside is stable,
    outside is not and the two boundaries agree within ``tolerance``.
    """

    channel: str
    quantity: str
    value: float
    probe_inside: float
    probe_outside: float | None
    measure_inside: float
    measure_outside: float | None
    eigen_value: float
    tolerance: float
    agrees: bool
    detail: str

    def to_json(self) -> dict:
        return {k: (_num(v) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, kw_only=True)
class CrossCheck:
    """Every margin of a loop checked against eigenvalues; ``agrees`` if all of them do."""

    label: str
    dt: float
    checks: tuple[MarginCheck, ...]
    gain_tol: float
    delay_tol: float
    pade_order: int | None
    pade_phase_error: float | None
    agrees: bool

    def to_json(self) -> dict:
        return {"label": self.label, "dt": self.dt, "gain_tol": self.gain_tol, "delay_tol": self.delay_tol,
                "pade_order": self.pade_order, "pade_phase_error_rad": self.pade_phase_error,
                "agrees": self.agrees, "checks": [c.to_json() for c in self.checks]}


def _fmt(x: float | None) -> str:
    return "none found" if x is None else f"{x:.8g}"


def _measure_k(ch: ChannelLoop, k: float) -> float:
    return stability_measure(ch.closed_loop(k), ch.dt)


def _stable_k(ch: ChannelLoop, k: float) -> bool:
    return is_stable(ch.closed_loop(k), ch.dt)


def _eigen_boundary(stable_at, start: float, stop: float, n: int = 240, rtol: float = 1e-10) -> float | None:
    """First parameter between ``start`` (stable) and ``stop`` at which ``stable_at`` turns False.

    Logarithmic scan of ``n`` values, then bisection to ``rtol``; None when
    stability is kept on the whole scan.
    """
    grid = np.geomspace(start, stop, n)
    prev = start
    for p in grid[1:]:
        if not stable_at(p):
            lo, hi = prev, p
            while abs(hi - lo) > rtol * abs(hi):
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if stable_at(mid) else (lo, mid)
            return 0.5 * (lo + hi)
        prev = p
    return None


def crosscheck(model: LoopModel, margins: LoopMargins, *, gain_tol: float = GAIN_TOL,
               delay_tol: float = DELAY_TOL, pade_order: int = PADE_ORDER) -> CrossCheck:
    """Confront every gain and delay margin of ``margins`` with closed-loop eigenvalues.

    Gains: the cut channel scaled by ``margin (1 -+ gain_tol)`` (inside) and
    ``margin (1 +- gain_tol)`` (outside); an infinite upper margin is probed
    at :data:`GAIN_SCAN_LIMIT`, a zero lower one at its inverse. Delays,
    continuous: ``(1 -+ delay_tol)`` times the margin, Pade of order
    ``pade_order``; sampled: the integer delays ``ceil(D) - 1`` and
    ``ceil(D)`` around the margin ``D`` in samples (exact; the resolution is
    one sample). Independently, the boundary is located from eigenvalues
    alone (log scan, then bisection) and must match within the tolerance.
    """
    checks: list[MarginCheck] = []
    pade_errs = []
    for i, cm in enumerate(margins.channels):
        c, err = siso_crosscheck(model.channel(i), cm, gain_tol=gain_tol, delay_tol=delay_tol, pade_order=pade_order)
        checks.extend(c)
        if err is not None:
            pade_errs.append(err)
    pade_err = max(pade_errs) if (model.dt == 0 and pade_errs) else (0.0 if model.dt == 0 else None)
    return CrossCheck(label=model.label, dt=model.dt, checks=tuple(checks), gain_tol=gain_tol,
                      delay_tol=delay_tol if model.dt == 0 else 1.0,
                      pade_order=pade_order if model.dt == 0 else None, pade_phase_error=pade_err,
                      agrees=all(c.agrees for c in checks))


def siso_crosscheck(ch: ChannelLoop, cm: ChannelMargins, *, gain_tol: float = GAIN_TOL,
                    delay_tol: float = DELAY_TOL, pade_order: int = PADE_ORDER
                    ) -> tuple[list[MarginCheck], float | None]:
    """The three checks of :func:`crosscheck` for one SISO loop; also the Pade phase error (rad) at the
    delay-margin crossover (continuous loops with a finite delay margin, else None)."""
    checks: list[MarginCheck] = []
    pade_err = None
    # -- upper gain margin
    eig_up = _eigen_boundary(lambda k: _stable_k(ch, k), 1.0, GAIN_SCAN_LIMIT)
    if math.isinf(cm.gain_margin):
        m_in = _measure_k(ch, GAIN_SCAN_LIMIT)
        ok = _stable_k(ch, GAIN_SCAN_LIMIT) and eig_up is None
        checks.append(MarginCheck(
            channel=cm.channel, quantity="gain_margin", value=math.inf, probe_inside=GAIN_SCAN_LIMIT,
            probe_outside=None, measure_inside=m_in, measure_outside=None,
            eigen_value=math.inf if eig_up is None else eig_up, tolerance=gain_tol, agrees=ok,
            detail=f"no phase crossover; stable for every gain factor in [1, {GAIN_SCAN_LIMIT:g}] "
                   f"(scan of 240 factors)" if ok else
                   f"no phase crossover found, yet eigenvalues lose stability at k = {eig_up:.6g}"))
    else:
        k_in, k_out = cm.gain_margin * (1 - gain_tol), cm.gain_margin * (1 + gain_tol)
        s_in, s_out = _stable_k(ch, k_in), _stable_k(ch, k_out)
        rel = abs(eig_up - cm.gain_margin) / cm.gain_margin if eig_up is not None else math.inf
        ok = s_in and not s_out and rel <= gain_tol
        checks.append(MarginCheck(
            channel=cm.channel, quantity="gain_margin", value=cm.gain_margin, probe_inside=k_in,
            probe_outside=k_out, measure_inside=_measure_k(ch, k_in), measure_outside=_measure_k(ch, k_out),
            eigen_value=math.inf if eig_up is None else eig_up, tolerance=gain_tol, agrees=ok,
            detail=f"eigenvalue boundary {_fmt(eig_up)} vs frequency-domain {cm.gain_margin:.8g} "
                   f"(relative difference {rel:.2e})"))
    # -- lower gain margin
    eig_lo = _eigen_boundary(lambda k: _stable_k(ch, k), 1.0, 1.0 / GAIN_SCAN_LIMIT)
    if cm.gain_margin_low == 0.0:
        k_in = 1.0 / GAIN_SCAN_LIMIT
        ok = _stable_k(ch, k_in) and eig_lo is None
        checks.append(MarginCheck(
            channel=cm.channel, quantity="gain_margin_low", value=0.0, probe_inside=k_in, probe_outside=None,
            measure_inside=_measure_k(ch, k_in), measure_outside=None,
            eigen_value=0.0 if eig_lo is None else eig_lo, tolerance=gain_tol, agrees=ok,
            detail=f"stable for every gain factor in [{k_in:g}, 1]" if ok else
                   f"eigenvalues lose stability at k = {eig_lo:.6g} below 1"))
    else:
        k_in, k_out = cm.gain_margin_low * (1 + gain_tol), cm.gain_margin_low * (1 - gain_tol)
        s_in, s_out = _stable_k(ch, k_in), _stable_k(ch, k_out)
        rel = abs(eig_lo - cm.gain_margin_low) / cm.gain_margin_low if eig_lo is not None else math.inf
        ok = s_in and not s_out and rel <= gain_tol
        checks.append(MarginCheck(
            channel=cm.channel, quantity="gain_margin_low", value=cm.gain_margin_low, probe_inside=k_in,
            probe_outside=k_out, measure_inside=_measure_k(ch, k_in), measure_outside=_measure_k(ch, k_out),
            eigen_value=0.0 if eig_lo is None else eig_lo, tolerance=gain_tol, agrees=ok,
            detail=f"eigenvalue boundary {_fmt(eig_lo)} vs frequency-domain {cm.gain_margin_low:.8g} "
                   f"(relative difference {rel:.2e})"))
    # -- delay margin
    if ch.dt == 0:
        checks.append(_delay_check_continuous(ch, cm, delay_tol, pade_order))
        if cm.w_delay is not None:
            Ad, Bd, Cd, Dd = pade_delay(cm.delay_margin_s, pade_order)
            jw = 1j * cm.w_delay
            g = complex((Cd @ np.linalg.solve(jw * np.eye(pade_order) - Ad, Bd) + Dd)[0, 0])
            err = abs(math.remainder(float(np.angle(g)) + cm.w_delay * cm.delay_margin_s, 2 * math.pi))
            pade_err = err
    else:
        checks.append(_delay_check_samples(ch, cm))
    return checks, pade_err


def _delay_check_continuous(ch: ChannelLoop, cm: ChannelMargins, tol: float, order: int) -> MarginCheck:
    def measure(tau):
        return stability_measure(_with_delay_continuous(ch, tau, order), 0.0)

    def stable(tau):
        return is_stable(_with_delay_continuous(ch, tau, order), 0.0)

    if math.isinf(cm.delay_margin_s):
        tau = 10.0
        ok = stable(tau)
        return MarginCheck(channel=cm.channel, quantity="delay_margin", value=math.inf, probe_inside=tau,
                           probe_outside=None, measure_inside=measure(tau), measure_outside=None,
                           eigen_value=math.inf, tolerance=tol, agrees=ok,
                           detail="no gain crossover; a 10 s delay (Pade) keeps the loop stable" if ok else
                                  "no gain crossover found, yet a 10 s delay destabilizes the loop")
    dm = cm.delay_margin_s
    t_in, t_out = dm * (1 - tol), dm * (1 + tol)
    s_in, s_out = stable(t_in), stable(t_out)
    eig = _eigen_boundary(stable, dm * 1e-3, dm * 3.0, n=120, rtol=1e-8)
    rel = abs(eig - dm) / dm if not eig is None else math.inf
    ok = s_in and not s_out and rel <= tol
    return MarginCheck(channel=cm.channel, quantity="delay_margin", value=dm, probe_inside=t_in,
                       probe_outside=t_out, measure_inside=measure(t_in), measure_outside=measure(t_out),
                       eigen_value=math.inf if eig is None else eig, tolerance=tol, agrees=ok,
                       detail=f"Pade({order}) eigenvalue boundary {_fmt(eig)} s vs phase margin / crossover "
                              f"{dm:.6g} s (relative difference {rel:.2e})")


def _delay_check_samples(ch: ChannelLoop, cm: ChannelMargins) -> MarginCheck:
    def measure(n):
        return stability_measure(_with_delay_samples(ch, n), ch.dt)

    def stable(n):
        return is_stable(_with_delay_samples(ch, n), ch.dt)

    if cm.delay_margin_samples is None or math.isinf(cm.delay_margin_s):
        n = 400
        ok = stable(n)
        return MarginCheck(channel=cm.channel, quantity="delay_margin", value=math.inf, probe_inside=float(n),
                           probe_outside=None, measure_inside=measure(n), measure_outside=None,
                           eigen_value=math.inf, tolerance=1.0, agrees=ok,
                           detail=f"no gain crossover; a delay of {n} samples keeps the loop stable" if ok else
                                  f"no gain crossover found, yet {n} samples of delay destabilize the loop")
    D = cm.delay_margin_samples
    n_out = int(math.ceil(D - 1e-9))
    n_in = max(n_out - 1, 0)
    first_bad = next((n for n in range(0, n_out + 3) if not stable(n)), None)
    ok = stable(n_in) and not stable(n_out) and first_bad == n_out
    return MarginCheck(channel=cm.channel, quantity="delay_margin", value=D, probe_inside=float(n_in),
                       probe_outside=float(n_out), measure_inside=measure(n_in), measure_outside=measure(n_out),
                       eigen_value=math.inf if first_bad is None else float(first_bad), tolerance=1.0, agrees=ok,
                       detail=f"delay margin {D:.4g} samples ({cm.delay_margin_s * 1e3:.4g} ms): "
                              f"{n_in} samples stable, {n_out} not; first unstable integer delay "
                              f"{first_bad}")


# -- stability certificate ----------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class LyapunovCertificate:
    """A Lyapunov certificate of the computed closed-loop matrix and its robustness radius.

    ``P`` solves ``A^T P + P A = -I`` (continuous) or ``A^T P A - P = -I``
    (sampled). With ``P > 0`` (``P_min_eig``) and the residual ``R`` of that
    equation (``residual_norm``, spectral), every matrix ``A + E`` with
    ``||E||_2 < radius`` is stable: ``radius = (1 - ||R||)/(2 ||P||)``
    (continuous), the positive root of ``||P|| r^2 + 2 ||A^T P|| r = 1 - ||R||``
    (sampled). ``certified`` when ``P > 0``, ``||R|| < 1`` and the radius
    exceeds ``safety`` times ``jacobian_error`` (the estimated
    central-difference error of ``A``).
    """

    dt: float
    P_min_eig: float
    P_norm: float
    residual_norm: float
    radius: float
    jacobian_error: float
    safety: float
    certified: bool

    def to_json(self) -> dict:
        return dict(self.__dict__)


def lyapunov_certificate(model: LoopModel, *, safety: float = CERTIFICATE_SAFETY) -> LyapunovCertificate:
    """Certify the nominal closed loop of ``model`` (see :class:`LyapunovCertificate`)."""
    A = model.closed_loop()
    n = A.shape[0]
    jac_err = jacobian_error(model)
    if model.dt > 0:
        P = sla.solve_discrete_lyapunov(A.T, np.eye(n))
        P = 0.5 * (P + P.T)
        R = A.T @ P @ A - P + np.eye(n)
    else:
        P = sla.solve_continuous_lyapunov(A.T, -np.eye(n))
        P = 0.5 * (P + P.T)
        R = A.T @ P + P @ A + np.eye(n)
    pmin = float(np.min(np.linalg.eigvalsh(P)))
    pn = float(np.linalg.norm(P, 2))
    rn = float(np.linalg.norm(R, 2))
    slack = 1.0 - rn
    if pmin <= 0 or slack <= 0:
        radius = 0.0
    elif model.dt > 0:
        a, b = pn, 2.0 * float(np.linalg.norm(A.T @ P, 2))
        radius = (-b + math.sqrt(b * b + 4 * a * slack)) / (2 * a)
    else:
        radius = slack / (2.0 * pn)
    return LyapunovCertificate(dt=model.dt, P_min_eig=pmin, P_norm=pn, residual_norm=rn, radius=radius,
                               jacobian_error=jac_err, safety=safety,
                               certified=bool(pmin > 0 and slack > 0 and radius > safety * jac_err))
