"""The FTPPC loop broken at the plant input: the continuous and the sampled loop models and their stability.

Two loops are built from one :class:`~usv_verify.analyses.margins.linearization.Linearization`
(:class:`LoopModel`):

* continuous: the paper's loop (eq. 2 with eq. 21, 22, 31, 36, 37), ``x' = A x + B u``;
* sampled: the loop the simulator runs (:mod:`usv_verify.sim.simulator`): the
  plant under zero-order hold, discretized exactly (``exp(A_p h)``), the
  controller states advanced by explicit Euler over ``h``, and ``tau``
  computed from the sampled state without a computational delay.

The loop output is ``y = -tau`` and the loop is closed by negative feedback
``u = -y``; :meth:`LoopModel.channel` is one channel cut with the other two
closed (:class:`ChannelLoop`). :func:`stability_measure` and :func:`is_stable`
judge a closed-loop matrix, continuous or sampled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from usv_verify.errors import InvalidParameter

from .linearization import Linearization
from .operating_point import N_CTRL, N_PLANT

__all__ = ["CHANNELS", "ChannelLoop", "LoopModel", "continuous_loop", "sampled_loop", "jacobian_error",
           "stability_measure", "is_stable"]

#: the three loop channels at the plant input (eq. 2: tau = (X, Y, N))
CHANNELS = ("surge force", "sway force", "yaw moment")


def _ct():
    """python-control, imported on first use: importing it loads matplotlib.pyplot (its plotting module),
    which no import of this package should (``tests/output/test_figures_import.py``)."""
    import control
    return control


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
