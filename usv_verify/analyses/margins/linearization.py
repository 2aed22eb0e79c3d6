"""Linearization of the frozen-time FTPPC loop at an operating point: central-difference Jacobians.

The plant (eq. 2) and the controller (eq. 21, 22, 31, 36, 37) are differentiated
separately at an :class:`~usv_verify.analyses.margins.operating_point.OperatingPoint`
(:class:`Linearization`), so that :mod:`usv_verify.analyses.margins.loops` can
break the loop at the plant input. The kink of eq. 22 (``|omega|``) is
differentiated analytically (:func:`linearize`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usv_verify.errors import InvalidParameter
from usv_verify.sim import closed_loop as loop

from .operating_point import N_PLANT, N_STATE, OperatingPoint, _closed_loop_rhs

__all__ = ["FD_STEP", "Linearization", "linearize"]

#: relative central-difference step, times each state's scale
FD_STEP = 1e-5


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
