"""The 3-DOF vessel model of eq. 1-6 and 17, vectorized over a leading batch axis.

``eta = (x, y, phi)`` in the earth frame (m, m, rad), ``V = (u, v, r)`` in the
body frame (m/s, m/s, rad/s)::

    eta_dot = J(phi) V                                    (eq. 1-2)
    M V_dot + C(V) V + D V = tau + d                      (eq. 2, 17; d: disturbance)

``M``, ``C(V)`` and ``D`` have the structure of eq. 3-5. The paper gives no
numbers; the default is CyberShip II, a 1:70 supply-ship model (length 1.255 m)
[Skjetne, Smogeli, Fossen 2004, "Modeling, identification and adaptive
maneuvering of CyberShip II", and Skjetne, Fossen, Kokotovic, Automatica 41,
2005], linear damping only. ``C`` of eq. 4 equals Fossen's ``m2c`` for a
symmetric ``M`` (``m23 = m32``), so it is skew-symmetric.

The plant computes derivatives and nothing else; integration lives in
:mod:`usv_verify.sim.simulator`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter

__all__ = [
    "VesselParams",
    "CYBERSHIP2",
    "rotation",
    "mass_matrix",
    "coriolis",
    "damping_matrix",
    "derivatives",
    "wrap_angle",
    "kinetic_energy",
]


@dataclass(frozen=True, kw_only=True)
class VesselParams:
    """Rigid-body plus added-mass inertia and linear damping of eq. 3 and 5.

    Units: ``m11, m22`` kg; ``m23, m32`` kg m; ``m33`` kg m^2; ``d11, d22``
    kg/s; ``d23`` kg m/s; ``d32`` kg m/s; ``d33`` kg m^2/s.
    Defaults are CyberShip II (see module docstring); note ``d32 < 0``.
    """

    m11: float = 25.8  # kg, m - X_udot = 23.8 + 2.0
    m22: float = 33.8  # kg, m - Y_vdot = 23.8 + 10.0
    m23: float = 1.0948  # kg m, m x_g - Y_rdot = 23.8 * 0.046
    m32: float = 1.0948  # kg m, m x_g - N_vdot
    m33: float = 2.76  # kg m^2, I_z - N_rdot = 1.76 + 1.0
    d11: float = 0.72253  # kg/s, -X_u
    d22: float = 0.88965  # kg/s, -Y_v
    d23: float = 7.25  # kg m/s, -Y_r
    d32: float = -0.0313  # kg m/s, -N_v (negative for CyberShip II)
    d33: float = 1.9  # kg m^2/s, -N_r
    name: str = "CyberShip II"
    M: np.ndarray = field(init=False, repr=False, compare=False)
    Minv: np.ndarray = field(init=False, repr=False, compare=False)
    D: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for key in ("m23", "m32", "d23", "d32"):
            object.__setattr__(self, key, v.finite(key, getattr(self, key)))
        for key in ("m11", "m22", "m33", "d11", "d22", "d33"):
            object.__setattr__(self, key, v.positive(key, getattr(self, key)))
        if self.m23 != self.m32:
            raise InvalidParameter(
                "m32", self.m32, f"must equal m23 = {self.m23} (eq. 4 assumes a symmetric M)"
            )
        M = np.array(
            [[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m32, self.m33]]
        )
        if np.min(np.linalg.eigvalsh(M)) <= 0:
            raise InvalidParameter("M", M.tolist(), "the inertia matrix must be positive definite")
        D = np.array(
            [[self.d11, 0.0, 0.0], [0.0, self.d22, self.d23], [0.0, self.d32, self.d33]]
        )
        for name, arr in (("M", M), ("Minv", np.linalg.inv(M)), ("D", D)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def scaled(self, mass: float = 1.0, damping: float = 1.0, name: str | None = None) -> "VesselParams":
        """A copy with every inertia entry times ``mass`` and damping entry times ``damping``."""
        return replace(
            self,
            m11=self.m11 * mass, m22=self.m22 * mass, m23=self.m23 * mass,
            m32=self.m32 * mass, m33=self.m33 * mass,
            d11=self.d11 * damping, d22=self.d22 * damping, d23=self.d23 * damping,
            d32=self.d32 * damping, d33=self.d33 * damping,
            name=name or f"{self.name} (M x{mass:g}, D x{damping:g})",
        )


CYBERSHIP2 = VesselParams()

#: CyberShip II's thrust limits, order of magnitude (surge N, sway N, yaw N m; ledger I-31): the saturation
#: ladder's unit and the hand-over studies' limits when a scenario file has no ``[actuators]`` table
CYBERSHIP2_THRUST_LIMITS = (2.0, 1.5, 1.5)


def wrap_angle(a):
    """Wrap angles to [-pi, pi)."""
    w = (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    # the float remainder of a tiny negative number rounds up to 2 pi: map that +pi back
    return np.where(w >= np.pi, w - 2.0 * np.pi, w)


def rotation(phi) -> np.ndarray:
    """``J(phi)`` of eq. 1, shape ``(..., 3, 3)``: planar rotation about z."""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    J = np.zeros(phi.shape + (3, 3))
    J[..., 0, 0] = c
    J[..., 0, 1] = -s
    J[..., 1, 0] = s
    J[..., 1, 1] = c
    J[..., 2, 2] = 1.0
    return J


def body_to_earth(phi, V):
    """``J(phi) V`` without forming J, shape ``(..., 3)``."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty(np.broadcast_shapes(np.shape(V), np.shape(phi) + (3,)))
    out[..., 0] = c * V[..., 0] - s * V[..., 1]
    out[..., 1] = s * V[..., 0] + c * V[..., 1]
    out[..., 2] = V[..., 2]
    return out


def earth_to_body(phi, W):
    """``J(phi)^T W`` without forming J (``J^-1 = J^T``)."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty(np.broadcast_shapes(np.shape(W), np.shape(phi) + (3,)))
    out[..., 0] = c * W[..., 0] + s * W[..., 1]
    out[..., 1] = -s * W[..., 0] + c * W[..., 1]
    out[..., 2] = W[..., 2]
    return out


def mass_matrix(params: VesselParams = CYBERSHIP2) -> np.ndarray:
    """``M`` of eq. 3."""
    return params.M


def damping_matrix(params: VesselParams = CYBERSHIP2) -> np.ndarray:
    """``D`` of eq. 5 (linear damping)."""
    return params.D


def coriolis(V, params: VesselParams = CYBERSHIP2) -> np.ndarray:
    """``C(V)`` of eq. 4, shape ``(..., 3, 3)``."""
    V = np.asarray(V, dtype=float)
    u, vv, r = V[..., 0], V[..., 1], V[..., 2]
    a = params.m22 * vv + params.m23 * r
    b = params.m11 * u
    C = np.zeros(V.shape[:-1] + (3, 3))
    C[..., 0, 2] = -a
    C[..., 1, 2] = b
    C[..., 2, 0] = a
    C[..., 2, 1] = -b
    return C


def coriolis_times(V, params: VesselParams = CYBERSHIP2) -> np.ndarray:
    """``C(V) V`` without forming C, shape ``(..., 3)``."""
    u, vv, r = V[..., 0], V[..., 1], V[..., 2]
    a = params.m22 * vv + params.m23 * r
    b = params.m11 * u
    out = np.empty_like(V)
    out[..., 0] = -a * r
    out[..., 1] = b * r
    out[..., 2] = a * u - b * vv
    return out


def derivatives(eta, V, tau, params: VesselParams = CYBERSHIP2, disturbance=None):
    """``(eta_dot, V_dot)`` of eq. 2 with input ``tau`` (N, N, N m) and disturbance.

    All arrays have shape ``(..., 3)``; the leading axes broadcast.
    """
    V = np.asarray(V, dtype=float)
    force = np.asarray(tau, dtype=float) - coriolis_times(V, params) - V @ params.D.T
    if disturbance is not None:
        force = force + disturbance
    eta_dot = body_to_earth(np.asarray(eta, dtype=float)[..., 2], V)
    V_dot = force @ params.Minv.T
    return eta_dot, V_dot


def kinetic_energy(V, params: VesselParams = CYBERSHIP2) -> np.ndarray:
    """``E = V^T M V / 2`` (J)."""
    V = np.asarray(V, dtype=float)
    return 0.5 * np.einsum("...i,ij,...j->...", V, params.M, V)
