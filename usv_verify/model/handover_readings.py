"""Readings of the hand-over that are NOT the paper's: what the autonomy could do once it has the vessel.

Theorem 3's argument is that once the switch hands control to the autonomy near a face, the autonomy
keeps the vessel in P_a. With the paper's law (eq. 31/36, the envelope restarted at the hand-over,
ledger I-21) it need not: the restarted funnel is wide, the reference may lie far across the set and
tau is unbounded (ledger I-50). The readings below change what the autonomy does from the hand-over
on, so that the hand-over claims (:mod:`usv_verify.claims.handover_claims`) can say whether each
removes the exit. **None of them is in the paper**; every object here is labelled so
(:attr:`HandoverReading.label`). They are wrappers around the paper's objects, selected per run,
never a change of the paper's controller:

* :class:`NearestShrunkenTarget` (ledger I-51) -- at the hand-over the autonomy tracks the nearest
  point of the set shrunk by ``shrink x b2`` (every row ``s_j eta + t_j <= -shrink b2``: outside the
  switch's band) instead of the original reference: a constant set-point, ``eta_d_dot = 0``;
* :class:`CappedEnvelopeDesign` (ledger I-52) -- the restarted position envelope is capped at
  ``cap_factor x psi(0)`` (the design's initial width), raised only as far as Remark 6 needs
  (``|z_eta| <= z_max k_eta`` at the hand-over), instead of the paper-restart width that puts
  ``|z_eta| = k_eta / 2``;
* :class:`SaturatedDesign` (ledger I-53) -- the commanded tau is saturated at the actuator limits, with
  an anti-windup of the nonlinear filter (conditional integration: on a saturated DOF the filter
  state ``alpha_c`` and the adaptive gain ``kappa_hat`` stop growing in the direction that asks for
  more force, and ``Mhat'`` is frozen on a row with a saturated DOF).

:class:`HandoverReading` is the frozen option object that selects any combination; :data:`READINGS`
names the ones the claims run.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter, UnknownName

from .constraints import Polytope
from .controller import FilterInit, tracking_error
from .plant import CYBERSHIP2_THRUST_LIMITS

__all__ = [
    "NOT_THE_PAPERS",
    "DEFAULT_THRUST_LIMITS",
    "HandoverReading",
    "PAPER_HANDOVER",
    "READINGS",
    "get_reading",
    "shrunken_nearest_point",
    "NearestShrunkenTarget",
    "CappedEnvelopeDesign",
    "SaturatedDesign",
    "restart_widths",
]

#: the label every reading of this module carries
NOT_THE_PAPERS = "not the paper's"

#: used when a scenario file has no ``[actuators]`` table: CyberShip II's (:mod:`usv_verify.model.plant`)
DEFAULT_THRUST_LIMITS = CYBERSHIP2_THRUST_LIMITS


@dataclass(frozen=True, kw_only=True)
class HandoverReading:
    """What the autonomy does from a hand-over on.

    ``name`` (a claim-id-safe word); ``target_shrink`` (None: the paper's reference; else the
    autonomy tracks the nearest point of the set shrunk by ``target_shrink x b2``, b2 the scenario's
    switch threshold, >= 0); ``cap_factor`` (None: the paper's restart width; else the restarted
    position width is capped at ``cap_factor x psi(0)``, > 0) with ``z_max`` (in (0.5, 1): the cap is
    raised until ``|z_eta| <= z_max k``); ``saturate`` (tau clipped at the actuator limits with the
    filter's anti-windup). ``paper`` is True only for :data:`PAPER_HANDOVER`.
    """

    name: str
    target_shrink: float | None = None
    cap_factor: float | None = None
    z_max: float = 0.95
    saturate: bool = False
    paper: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise InvalidParameter("name", self.name, "must be a non-empty word of letters, digits, '-' or '_'")
        if self.target_shrink is not None:
            object.__setattr__(self, "target_shrink", v.nonnegative("target_shrink", self.target_shrink))
        if self.cap_factor is not None:
            object.__setattr__(self, "cap_factor", v.positive("cap_factor", self.cap_factor))
        z = v.finite("z_max", self.z_max)
        if not 0.5 < z < 1.0:
            raise InvalidParameter("z_max", z, "must lie in (0.5, 1): above the paper's k/2, below the barrier k")
        object.__setattr__(self, "z_max", z)
        if not isinstance(self.saturate, bool):
            raise InvalidParameter("saturate", self.saturate, "must be true or false")
        if self.paper and (self.target_shrink is not None or self.cap_factor is not None or self.saturate):
            raise InvalidParameter("paper", self.paper, "the paper's reading changes nothing at the hand-over")

    @property
    def label(self) -> str:
        return "the paper's (eq. 31/36, envelope restarted, I-21)" if self.paper else NOT_THE_PAPERS

    def wrap(self, design, limits) -> Any:
        """The controller the loop calls under this reading (``limits`` (3,) for the saturation)."""
        out = design
        if self.cap_factor is not None:
            out = CappedEnvelopeDesign(design=out, cap_factor=self.cap_factor, z_max=self.z_max)
        if self.saturate:
            out = SaturatedDesign(design=out, limits=tuple(float(x) for x in limits))
        return out

    def to_json(self) -> dict:
        return {"name": self.name, "label": self.label, "target_shrink": self.target_shrink,
                "cap_factor": self.cap_factor, "z_max": self.z_max, "saturate": self.saturate,
                "description": self.description}


PAPER_HANDOVER = HandoverReading(name="paper", paper=True,
                                 description="the paper's autonomy: the original reference, the envelope restarted "
                                             "with |z_eta| = k/2, unbounded tau")

READINGS: dict[str, HandoverReading] = {r.name: r for r in (
    HandoverReading(name="nearest-shrunken", target_shrink=1.0,
                    description="at the hand-over the autonomy holds the nearest point of the set shrunk by b2 "
                                "(every row at least b2 inside) instead of the original reference"),
    HandoverReading(name="capped-envelope", cap_factor=1.0,
                    description="the restarted position envelope is capped at the design's psi(0), raised only "
                                "as far as Remark 6 needs (|z_eta| <= 0.95 k)"),
    HandoverReading(name="saturated-antiwindup", saturate=True,
                    description="the commanded tau is clipped at the actuator limits, with conditional "
                                "integration of the filter (alpha_c, kappa_hat) and Mhat' frozen while saturated"),
)}


def get_reading(name: str) -> HandoverReading:
    if name == PAPER_HANDOVER.name:
        return PAPER_HANDOVER
    try:
        return READINGS[name]
    except KeyError as err:
        raise UnknownName("hand-over reading", name, [PAPER_HANDOVER.name, *READINGS]) from err


# -- (a) the nearest point of a shrunken set ------------------------------------------------------------

def shrunken_nearest_point(polytope: Polytope, eta, offset: float, *, tol: float = 1e-10,
                           max_iter: int = 20_000) -> tuple[np.ndarray, float]:
    """The Euclidean projection of each row of ``eta`` (B, n) onto ``{S eta + T <= -offset}``.

    Dykstra's alternating projections onto the half-spaces (exact projection onto their
    intersection). When the shrunken set is empty, ``offset`` is halved until it is not; returns
    ``(points (B, n), offset used)``. Raises :class:`InvalidParameter` if no projection converges.
    """
    off = v.nonnegative("offset", offset)
    eta = np.atleast_2d(np.asarray(eta, dtype=float))
    S, T = polytope.S, polytope.T
    for _ in range(40):
        pts, ok = _dykstra(S, T + off, eta, tol, max_iter)
        if ok:
            return pts, off
        off *= 0.5
    raise InvalidParameter("offset", offset, "no nonempty shrunken set found (the projection did not converge)")


def _dykstra(S, T, eta, tol, max_iter) -> tuple[np.ndarray, bool]:
    norms2 = np.einsum("ij,ij->i", S, S)
    x = eta.copy()
    corr = np.zeros((len(S),) + eta.shape)
    for _ in range(max_iter):
        x_old = x.copy()
        for j in range(len(S)):
            y = x + corr[j]
            viol = np.maximum(y @ S[j] + T[j], 0.0)
            x = y - (viol / norms2[j])[:, None] * S[j]
            corr[j] = y - x
        if np.max(np.abs(x - x_old)) < tol:
            break
    feasible = np.all(x @ S.T + T <= 1e3 * tol * np.sqrt(norms2), axis=-1).all()
    return x, bool(feasible and np.all(np.isfinite(x)))


@dataclass(frozen=True, eq=False)
class NearestShrunkenTarget:
    """A constant set-point per row (the reference object the loop calls): ``eta_d = points``,
    ``eta_d_dot = 0``, whatever the time. Not the paper's."""

    points: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", v.finite_array("points", np.atleast_2d(self.points)))

    @property
    def batch(self) -> int:
        return self.points.shape[0]

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.points.copy(), np.zeros_like(self.points)

    def take(self, rows) -> "NearestShrunkenTarget":
        return NearestShrunkenTarget(self.points[rows])


# -- (b) the capped restart width ------------------------------------------------------------------------

def restart_widths(design, eta, eta_d, cap_factor: float | None, z_max: float) -> np.ndarray:
    """The restarted position widths ``psi_eta(t_h)`` (B, 3): the paper's (``|z| = k/2``, never below the
    design's ``psi(0)``) or, with ``cap_factor``, ``max(psi(0), min(paper, max(cap_factor psi(0),
    width for |z| = z_max k)))``."""
    e = np.abs(tracking_error(eta, eta_d))
    k = design.gains.k_eta
    psi_init = design.env_eta.initial_value
    paper = np.maximum(psi_init, np.pi * e / (2.0 * np.arctan(0.5 * k)))
    if cap_factor is None:
        return paper
    need = np.pi * e / (2.0 * np.arctan(z_max * k))
    return np.maximum(psi_init, np.minimum(paper, np.maximum(cap_factor * psi_init, need)))


class _Wrapper:
    """Delegates every attribute it does not define to the wrapped design."""

    def __getattr__(self, name):
        if name == "design":  # not yet set (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.design, name)


@dataclass(frozen=True, kw_only=True, eq=False)
class CappedEnvelopeDesign(_Wrapper):
    """The design with the restarted position width capped (see :func:`restart_widths`). Not the paper's."""

    design: Any
    cap_factor: float = 1.0
    z_max: float = 0.95

    def engage(self, state, rows, t, eta, V, eta_d, eta_d_dot, *, restart_clock, init):
        inner = self.design
        out = inner.engage(state, rows, t, eta, V, eta_d, eta_d_dot, restart_clock=restart_clock, init=init)
        rows = np.asarray(rows, dtype=bool)
        restart = rows & np.broadcast_to(np.asarray(restart_clock, dtype=bool), rows.shape)
        if not restart.any():
            return out
        width = restart_widths(inner, eta, eta_d, self.cap_factor, self.z_max)
        psi0 = np.where(restart[:, None], inner.env_eta.initial_psi0_for(width), out.psi0_eta)
        out = replace(out, psi0_eta=psi0)
        if init is FilterInit.ALPHA:  # alpha_c(0) = alpha(0) with the capped envelope
            alpha = inner.virtual_control(t, eta, eta_d, eta_d_dot, out)[0]
            out = replace(out, alpha_c=np.where(rows[:, None], np.nan_to_num(alpha), out.alpha_c))
        return out


# -- (c) saturation with anti-windup ---------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True, eq=False)
class SaturatedDesign(_Wrapper):
    """The design with tau clipped at ``limits`` (N, N, N m) and the filter's anti-windup. Not the paper's.

    Conditional integration: on a DOF ``j`` whose tau is saturated, ``alpha_c_dot_j`` is set to 0 where
    it has the sign of ``tau_j`` (the filtered velocity command would ask for still more force that
    way), ``kappa_hat_j`` may only decrease, and ``Mhat'`` is frozen on every row with a saturated DOF.
    """

    design: Any
    limits: tuple[float, float, float] = DEFAULT_THRUST_LIMITS

    def __post_init__(self) -> None:
        lim = v.finite_array("limits", self.limits, (3,))
        if not np.all(lim > 0):
            raise InvalidParameter("limits", lim.tolist(), "every limit must be > 0 (N, N, N m)")
        object.__setattr__(self, "limits", tuple(float(x) for x in lim))

    def output(self, t, eta, V, eta_d, eta_d_dot, state):
        out = self.design.output(t, eta, V, eta_d, eta_d_dot, state)
        lim = np.asarray(self.limits)
        sat = np.abs(out.tau) > lim
        if not sat.any():
            return out
        windup = sat & (out.alpha_c_dot * np.sign(out.tau) > 0)
        any_sat = sat.any(axis=1)
        return replace(
            out,
            tau=np.clip(out.tau, -lim, lim),
            alpha_c_dot=np.where(windup, 0.0, out.alpha_c_dot),
            kappa_dot=np.where(sat, np.minimum(out.kappa_dot, 0.0), out.kappa_dot),
            Mhat_dot=np.where(any_sat[:, None, None], 0.0, out.Mhat_dot),
        )
