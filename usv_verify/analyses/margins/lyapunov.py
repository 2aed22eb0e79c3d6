"""A Lyapunov certificate of the nominal closed FTPPC loop and its robustness radius (Theorem 1, linearized).

The Lyapunov equation is solved for the computed closed-loop matrix (continuous
or sampled, :mod:`usv_verify.analyses.margins.loops`); the radius of matrices
it still certifies is compared with the estimated central-difference error of
that matrix (:func:`~usv_verify.analyses.margins.loops.jacobian_error`).
Floating point throughout: a numerical certificate, not a proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .loops import LoopModel, jacobian_error

__all__ = ["CERTIFICATE_SAFETY", "LyapunovCertificate", "lyapunov_certificate"]

#: a Lyapunov certificate is accepted when its robustness radius exceeds the
#: estimated Jacobian error by this factor
CERTIFICATE_SAFETY = 10.0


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
