"""The continuous-time closed loop as one ODE: its 21 states and its right-hand side, defined once.

The loop of eq. 2 (plant) and eq. 21, 22, 31, 36, 37 (controller) has 21 states, ordered ::

    x = (eta 3, V 3 | alpha_c 3, kappa_hat 3, Mhat 9 row-major)

(plant 6, controller 15). :func:`pack` / :func:`unpack` convert between the vector and the named
pieces, :func:`controller_state` makes the controller's state from it (with the envelope clock of
a given state), :func:`plant_rhs` is eq. 2 on the first six, and :func:`closed_loop_rhs` the whole
right-hand side with the control law evaluated inside it (no hold).

Every continuous path uses these, as python-control's ``nlsys`` uses one ``_rhs`` for simulation
and ``linearize``: :mod:`usv_verify.sim.continuous` (Theorem 1's loop under ``solve_ivp``),
:mod:`usv_verify.sim.ivp_reference` (the plant between control samples) and
:mod:`usv_verify.analyses.margins` (the loop linearized about an operating point). Arrays may be
one state ``(21,)`` or a batch ``(B, 21)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from usv_verify.model.controller import ControllerState, FtppcDesign, FtppcOutput
from usv_verify.model.plant import VesselParams, derivatives

__all__ = ["N_PLANT", "N_CONTROLLER", "N_STATE", "pack", "unpack", "pack_plant", "controller_state",
           "plant_rhs", "closed_loop_rhs"]

#: states of the plant (eta, V), of the controller (alpha_c, kappa_hat, Mhat) and of the loop
N_PLANT, N_CONTROLLER = 6, 15
N_STATE = N_PLANT + N_CONTROLLER


def pack(eta, V, alpha_c, kappa_hat, Mhat) -> np.ndarray:
    """The state vector(s) ``x`` (..., 21) from the pieces (..., 3) and ``Mhat`` (..., 3, 3)."""
    Mhat = np.asarray(Mhat, dtype=float)
    return np.concatenate([np.asarray(a, dtype=float) for a in (eta, V, alpha_c, kappa_hat)]
                          + [Mhat.reshape(Mhat.shape[:-2] + (9,))], axis=-1)


def pack_plant(eta, V) -> np.ndarray:
    """The plant's part ``(eta, V)`` (..., 6) of the state."""
    return np.concatenate([np.asarray(eta, dtype=float), np.asarray(V, dtype=float)], axis=-1)


def unpack(x) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(eta, V, alpha_c, kappa_hat, Mhat)`` of ``x`` (..., 21): views, ``Mhat`` (..., 3, 3)."""
    x = np.asarray(x, dtype=float)
    return x[..., 0:3], x[..., 3:6], x[..., 6:9], x[..., 9:12], x[..., 12:21].reshape(x.shape[:-1] + (3, 3))


def controller_state(x: np.ndarray, clock: ControllerState) -> ControllerState:
    """The controller's state of the batch ``x`` (B, 21), with the envelope clock (``t0``,
    ``psi0_eta``, ``psi0_V``) of ``clock`` (a state of batch 1 or B)."""
    B = x.shape[0]
    _, _, alpha_c, kappa_hat, Mhat = unpack(x)
    return replace(clock, alpha_c=alpha_c, kappa_hat=kappa_hat, Mhat=Mhat,
                   t0=np.broadcast_to(clock.t0, (B,)).copy(),
                   psi0_eta=np.broadcast_to(clock.psi0_eta, (B, 3)).copy(),
                   psi0_V=np.broadcast_to(clock.psi0_V, (B, 3)).copy())


def plant_rhs(x, tau, plant: VesselParams, disturbance=None) -> np.ndarray:
    """``(eta_dot, V_dot)`` of eq. 2 as one array (..., 6), from the first six states of ``x``."""
    x = np.asarray(x, dtype=float)
    eta_dot, V_dot = derivatives(x[..., 0:3], x[..., 3:6], tau, plant, disturbance)
    return np.concatenate([eta_dot, V_dot], axis=-1)


def closed_loop_rhs(t: float, x: np.ndarray, design: FtppcDesign, plant: VesselParams, eta_d, eta_d_dot,
                    clock: ControllerState, *, tau=None, limits=None,
                    disturbance=None) -> tuple[np.ndarray, FtppcOutput]:
    """``(x_dot (B, 21), out)`` of the closed loop at time ``t`` and states ``x`` (B, 21).

    The control law :meth:`FtppcDesign.output` is evaluated at ``(t, x)`` against the reference
    ``eta_d``, ``eta_d_dot`` with the envelope clock of ``clock``; its ``tau`` (or the given ``tau``:
    the loop cut at the plant input), clipped to ``limits`` if given, drives eq. 2 with the
    ``disturbance`` force; the controller's own states follow eq. 21, 22 and 37.
    """
    B = x.shape[0]
    eta, V = x[:, 0:3], x[:, 3:6]
    out = design.output(t, eta, V, np.broadcast_to(eta_d, (B, 3)), np.broadcast_to(eta_d_dot, (B, 3)),
                        controller_state(x, clock))
    u = out.tau if tau is None else tau
    if limits is not None:
        u = np.clip(u, -limits, limits)
    xdot = np.concatenate([plant_rhs(x, u, plant, disturbance), out.alpha_c_dot, out.kappa_dot,
                           out.Mhat_dot.reshape(B, 9)], axis=1)
    return xdot, out
