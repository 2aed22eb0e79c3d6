"""The comparison controllers of Fig. 5-6, which the paper names only by citation.

* "PPC [18]": the same backstepping design inside the classic exponential
  funnel ``rho(t) = (rho0 - rho_inf) e^{-l t} + rho_inf`` (Bechlioulis and
  Rovithakis, IEEE TAC 2008) instead of the fixed-time envelope; see
  :func:`classic_ppc_design`.
* "no PPC [19]": plain dynamic-surface backstepping with the same nonlinear
  filter (eq. 21-22) and no funnel, :class:`BacksteppingDesign`::

      alpha = J^T (eta_d_dot - K1 e_eta)
      tau   = M_nom (alpha_c_dot - K2 (V - alpha_c)) + C(V) V + D V

Both are stand-ins chosen by us (docs/interpretations.md, "Fig. 5-6").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from usv_verify import _validate as v
from .controller import PAPER_DESIGN, ControllerState, FilterInit, FtppcDesign, FtppcOutput, tracking_error
from .filter import PAPER_FILTER, FilterParams, filter_derivatives
from .performance import PAPER_ENVELOPE, ExponentialEnvelope
from .plant import CYBERSHIP2, VesselParams, coriolis_times, earth_to_body

__all__ = ["classic_ppc_design", "BacksteppingDesign", "PAPER_PPC_ENVELOPE"]

#: rho0 - rho_inf = psi0 = 5 and rho_inf = psi_T = 0.02 as the FTPPC; decay 0.5 1/s
PAPER_PPC_ENVELOPE = ExponentialEnvelope(psi0=5.0, psi_inf=0.02, rate_l=0.5)


def classic_ppc_design(
    envelope: ExponentialEnvelope = PAPER_PPC_ENVELOPE, base: FtppcDesign = PAPER_DESIGN
) -> FtppcDesign:
    """The FTPPC design with both envelopes replaced by an exponential funnel.

    Its ``settling_time`` is the time the decaying part needs to fall below
    ``psi_inf``; comparisons with the FTPPC should use the FTPPC's ``T``.
    """
    return replace(base, env_eta=envelope, env_V=envelope, name="classic PPC")


@dataclass(frozen=True, kw_only=True)
class BacksteppingDesign:
    """Dynamic-surface backstepping without a funnel ("no PPC", Fig. 5-6).

    ``K1`` (1/s) position gain, ``K2`` (1/s) velocity gain; ``settling_time``
    (s) only sets the window in which the tracking error is compared (the
    FTPPC's T by default).
    """

    K1: float = 1.0
    K2: float = 5.0
    filt: FilterParams = PAPER_FILTER
    model: VesselParams = CYBERSHIP2
    settling_time: float = PAPER_ENVELOPE.settling_time
    name: str = "no PPC"

    def __post_init__(self) -> None:
        for key in ("K1", "K2", "settling_time"):
            object.__setattr__(self, key, v.positive(key, getattr(self, key)))

    def initial_state(self, batch: int) -> ControllerState:
        return ControllerState(
            alpha_c=np.zeros((batch, 3)),
            kappa_hat=np.full((batch, 3), self.filt.kappa0),
            Mhat=np.zeros((batch, 3, 3)),
            t0=np.zeros(batch),
            psi0_eta=np.zeros((batch, 3)),
            psi0_V=np.zeros((batch, 3)),
        )

    def _alpha(self, eta, eta_d, eta_d_dot):
        e = tracking_error(eta, eta_d)
        return earth_to_body(eta[..., 2], eta_d_dot - self.K1 * e), e

    def engage(self, state, rows, t, eta, V, eta_d, eta_d_dot, *, restart_clock, init):
        rows = np.asarray(rows, dtype=bool)
        if init is FilterInit.VELOCITY:
            a0 = V
        else:
            a0 = self._alpha(eta, eta_d, eta_d_dot)[0]
        return replace(state, alpha_c=np.where(rows[:, None], a0, state.alpha_c))

    def output(self, t, eta, V, eta_d, eta_d_dot, state) -> FtppcOutput:
        alpha, e = self._alpha(eta, eta_d, eta_d_dot)
        omega = state.alpha_c - alpha
        alpha_c_dot, kappa_dot = filter_derivatives(omega, state.kappa_hat, self.filt)
        e_V = V - state.alpha_c
        w = coriolis_times(V, self.model) + V @ self.model.D.T
        tau = (alpha_c_dot - self.K2 * e_V) @ self.model.M.T + w
        finite = np.isfinite(tau).all(axis=1)
        inf3 = np.full_like(tau, np.inf)
        zero3 = np.zeros_like(tau)
        return FtppcOutput(
            tau=np.where(finite[:, None], tau, 0.0), alpha=alpha, alpha_c_dot=alpha_c_dot,
            kappa_dot=kappa_dot, Mhat_dot=np.zeros_like(state.Mhat), z_eta=zero3, z_V=zero3,
            e_eta=e, e_V=e_V, psi_eta=inf3, psi_V=inf3,
            barrier_ok=np.ones(tau.shape[0], dtype=bool), valid=finite,
        )

    def advance(self, state, out, h, rows):
        r = np.asarray(rows, dtype=bool) & out.valid
        return replace(
            state,
            alpha_c=np.where(r[:, None], state.alpha_c + h * out.alpha_c_dot, state.alpha_c),
            kappa_hat=np.where(r[:, None], state.kappa_hat + h * out.kappa_dot, state.kappa_hat),
        )
