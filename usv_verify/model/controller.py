"""The adaptive FTPPC backstepping controller of eq. 21-37, in the consistent vector form.

Per degree of freedom (all vector operations of eq. 26-36 are elementwise; the
``(J)^2`` of eq. 29-31 is ``||J||^2 = 1``), with ``theta = pi z^2 / (2 k^2)``::

    v      = sec^2(theta) - k^2/(xi psi) tan(theta)                       (after eq. 28)
    T1     = l/(z xi) sin(theta) cos(theta)                               guarded (Remark 7)
    T2     = l k^2/(v z xi^2 psi) sin^2(theta)                            guarded
    T3a    = k^2 psi_dot/(2 v z psi^2 xi^2) tan(theta)                    guarded
    T3b    = k^2 psi_dot z/(2 v psi^2 xi^2) tan(theta)

Step 1 (eq. 31): ``J alpha = eta_d_dot - xi^-1 phi - v z - T1 - T2 - T3a - T3b``,
where ``-xi^-1 phi = psi_dot (2/pi) arctan(z)``.

Step 2 (eq. 36), with ``e_V = V - alpha_c``, ``w = C(V) V + D V`` of the nominal
model and ``T4 = e_V^2 / (2 v_V z_V)`` (guarded)::

    tau = M_nom [ -T1_V - T2_V - T3a_V - T3b_V - xi_V^-1 phi_V - T4 + Mhat' w + alpha_c_dot ]
    Mhat'_dot = -rho Mhat' - delta (v_V z_V) w^T                                  (eq. 37)

Readings (see ``docs/interpretations.md``): the barrier angle is ``2 k^2``
everywhere (eq. 27; eq. 36 and 38-40 print ``2k``); eq. 36's ``(M')^-1`` is the
nominal inertia ``M_nom`` and eq. 37 adapts the estimate of ``M' = M^-1`` used
to cancel ``M'(CV + DV)``, with an outer product so that its dimensions work.

The terms with ``z`` in a denominator have two evaluations, selected by
:class:`TermForm`: the paper's sigma guard (set to 0 for ``|z| < sigma``) and a
limit-stable form that factors ``z`` out analytically (``sin(theta)/z =
c z sinc(theta/pi)`` with ``c = pi/(2k^2)``), finite for every ``z`` including
0 and subnormals, and equal to the direct formula elsewhere.

The controller is stateless: :class:`ControllerState` goes in, its derivative
comes out (:class:`FtppcOutput`), and :func:`advance` integrates it over one
sample period (explicit Euler, as the vessel's computer would).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np

from usv_verify._fast import lastall
from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter, coerce_enum
from .filter import PAPER_FILTER, FilterParams, filter_derivatives
from .performance import PAPER_ENVELOPE, Envelope
from .plant import CYBERSHIP2, VesselParams, coriolis_times, earth_to_body, wrap_angle

__all__ = [
    "TermForm",
    "FilterInit",
    "FtppcGains",
    "FtppcDesign",
    "ControllerState",
    "FtppcOutput",
    "barrier_terms",
    "tracking_error",
    "PAPER_GAINS",
    "PAPER_DESIGN",
]

_TWO_OVER_PI = 2.0 / np.pi


class TermForm(str, enum.Enum):
    """How the terms with z in a denominator (Remark 7) are evaluated."""

    LIMIT_STABLE = "limit-stable"
    SIGMA_GUARD = "sigma-guard"


class FilterInit(str, enum.Enum):
    """Initial value of the filter state ``alpha_c`` when the autonomy engages."""

    ALPHA = "alpha"  # eq. 21: alpha_c(0) = alpha(0)
    VELOCITY = "velocity"  # bumpless: alpha_c = V, so e_V = 0 at engagement


@dataclass(frozen=True, kw_only=True)
class FtppcGains:
    """Gains of eq. 27-37 (section IV values by default).

    ``k_eta``, ``k_V``: barrier bounds on ``|z|`` (dimensionless); ``l_eta``,
    ``l_V`` (1/s); ``delta``, ``rho`` adaptation gain and leakage (1/s);
    ``sigma`` the guard width of Remark 7 (dimensionless, in z; the paper gives
    no value); ``form`` which evaluation of the guarded terms to use.
    """

    k_eta: float = 0.3
    k_V: float = 0.3
    l_eta: float = 2.0
    l_V: float = 2.0
    delta: float = 7.0
    rho: float = 5.0
    sigma: float = 1e-3
    form: TermForm = TermForm.LIMIT_STABLE

    def __post_init__(self) -> None:
        for key in ("k_eta", "k_V", "l_eta", "l_V", "delta", "rho", "sigma"):
            object.__setattr__(self, key, v.positive(key, getattr(self, key)))
        for key in ("k_eta", "k_V"):  # k^2 must not underflow (the barrier angle divides by it)
            if getattr(self, key) < 1e-150:
                raise InvalidParameter(key, getattr(self, key), "must be >= 1e-150 (k^2 underflows below)")
        object.__setattr__(self, "form", coerce_enum(TermForm, "form", self.form))

    @property
    def v_positive_guaranteed(self) -> bool:
        """``k^2 < pi`` at both levels: the derived condition for ``v > 0`` (not in the paper)."""
        return self.k_eta**2 < np.pi and self.k_V**2 < np.pi


PAPER_GAINS = FtppcGains()


@dataclass(frozen=True, kw_only=True)
class FtppcDesign:
    """Everything the FTPPC controller needs that does not change in time.

    ``model`` is the controller's nominal vessel model (``M_nom``, ``C``,
    ``D``); the simulated plant may differ (model mismatch).
    ``Mhat0`` is the initial estimate of ``M' = M^-1`` (3 x 3); ``None``
    means ``model.Minv`` (the paper gives no value).
    """

    gains: FtppcGains = PAPER_GAINS
    env_eta: Envelope = PAPER_ENVELOPE
    env_V: Envelope = PAPER_ENVELOPE
    filt: FilterParams = PAPER_FILTER
    model: VesselParams = CYBERSHIP2
    Mhat0: np.ndarray | None = None
    name: str = "FTPPC"
    Mhat0_matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m0 = self.model.Minv if self.Mhat0 is None else v.finite_array("Mhat0", self.Mhat0, (3, 3))
        object.__setattr__(self, "Mhat0_matrix", m0)

    @property
    def settling_time(self) -> float:
        """Settling time of the position envelope (eq. 7: ``T = psi0^a / (a lam)``)."""
        return float(self.env_eta.settling_time)

    # -- state -----------------------------------------------------------------
    def initial_state(self, batch: int) -> "ControllerState":
        """A disengaged state for ``batch`` scenarios (engage it before use)."""
        return ControllerState(
            alpha_c=np.zeros((batch, 3)),
            kappa_hat=np.full((batch, 3), self.filt.kappa0),
            Mhat=np.broadcast_to(self.Mhat0_matrix, (batch, 3, 3)).copy(),
            t0=np.zeros(batch),
            psi0_eta=np.broadcast_to(self.env_eta.psi0, (batch, 3)).astype(float).copy(),
            psi0_V=np.broadcast_to(self.env_V.psi0, (batch, 3)).astype(float).copy(),
        )

    def engage(
        self,
        state: "ControllerState",
        rows: np.ndarray,
        t: float,
        eta: np.ndarray,
        V: np.ndarray,
        eta_d: np.ndarray,
        eta_d_dot: np.ndarray,
        *,
        restart_clock: bool,
        init: FilterInit,
    ) -> "ControllerState":
        """Hand the ``rows`` (bool mask, shape (B,)) to the controller at time ``t``.

        ``restart_clock`` (bool, or bool per row) starts the envelopes afresh at ``t`` with an initial
        width large enough that ``|z_eta| <= k_eta / 2`` (never smaller than the
        design's); otherwise the envelopes keep the global clock from ``t = 0``
        (the paper-literal reading). The filter state is set per ``init``;
        ``kappa_hat`` and ``Mhat'`` keep their values.
        """
        rows = np.asarray(rows, dtype=bool)
        if not rows.any():
            return state
        restart = rows & np.broadcast_to(np.asarray(restart_clock, dtype=bool), rows.shape)
        t0 = np.where(restart, t, np.where(rows, 0.0, state.t0))
        psi0_eta = state.psi0_eta
        psi0_V = state.psi0_V
        if restart.any():
            e = np.abs(tracking_error(eta, eta_d))
            need = np.pi * e / (2.0 * np.arctan(0.5 * self.gains.k_eta))
            width = np.maximum(self.env_eta.initial_value, need)
            psi0_eta = np.where(restart[:, None], self.env_eta.initial_psi0_for(width), psi0_eta)
            psi0_V = np.where(restart[:, None], self.env_V.psi0, psi0_V)
        staged = replace(state, t0=t0, psi0_eta=psi0_eta, psi0_V=psi0_V)
        if init is FilterInit.VELOCITY:
            alpha_c = V
        elif init is FilterInit.ALPHA:
            alpha_c = self.virtual_control(t, eta, eta_d, eta_d_dot, staged)[0]
        else:
            raise InvalidParameter("init", init, f"must be one of {[i.value for i in FilterInit]}")
        alpha_c = np.where(rows[:, None], np.nan_to_num(alpha_c), state.alpha_c)
        return replace(staged, alpha_c=alpha_c)

    # -- the control law -------------------------------------------------------
    def envelopes(self, t: float, state: "ControllerState"):
        """``(psi_eta, psi_eta_dot, psi_V, psi_V_dot)``, each (B, 3)."""
        tloc = np.maximum(t - state.t0, 0.0)[:, None]
        pe, pe_dot = self.env_eta.value_rate(tloc, state.psi0_eta)
        pv, pv_dot = self.env_V.value_rate(tloc, state.psi0_V)
        return pe, pe_dot, pv, pv_dot

    def _levels(self, t, eta, V, eta_d, state):
        """Both barrier levels in one pass: columns 0-2 position (eq. 31), 3-5 velocity (eq. 36).

        Returns ``(e6, psi6, z6, inside6, bt, common)`` where ``common`` is
        ``-xi^-1 phi - T1 - T2 - T3a - T3b``, the part eq. 31 and eq. 36 share.
        """
        g = self.gains
        pe, pe_dot, pv, pv_dot = self.envelopes(t, state)
        e6 = np.concatenate([tracking_error(eta, eta_d), V - state.alpha_c], axis=1)
        psi6 = np.concatenate([pe, pv], axis=1)
        psi_dot6 = np.concatenate([pe_dot, pv_dot], axis=1)
        z6, inside6 = _transform(e6, psi6)
        bt = barrier_terms(z6, psi6, psi_dot6, self._k6, self._l6, g.form, g.sigma)
        common = psi_dot6 * _TWO_OVER_PI * np.arctan(z6) - bt.T1 - bt.T2 - bt.T3a - bt.T3b
        return e6, psi6, z6, inside6, bt, common

    @property
    def _k6(self):
        """Barrier bounds per column of the fused levels (a scalar when equal: faster)."""
        g = self.gains
        return g.k_eta if g.k_eta == g.k_V else np.repeat([g.k_eta, g.k_V], 3)

    @property
    def _l6(self):
        g = self.gains
        return g.l_eta if g.l_eta == g.l_V else np.repeat([g.l_eta, g.l_V], 3)

    @staticmethod
    def _alpha(eta, eta_d_dot, z6, bt, common):
        """Eq. 31: ``alpha = J^T (eta_d_dot - xi^-1 phi - v z - T1 - T2 - T3a - T3b)``."""
        J_alpha = eta_d_dot + common[:, :3] - bt.v[:, :3] * z6[:, :3]
        return earth_to_body(eta[..., 2], J_alpha)

    def virtual_control(self, t, eta, eta_d, eta_d_dot, state):
        """Step 1, eq. 31: ``(alpha, z_eta, e_eta, psi_eta, inside_eta)``."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            e6, psi6, z6, inside6, bt, common = self._levels(t, eta, eta, eta_d, state)
            alpha = self._alpha(eta, eta_d_dot, z6, bt, common)
        return alpha, z6[:, :3], e6[:, :3], psi6[:, :3], inside6[:, :3]

    def output(self, t, eta, V, eta_d, eta_d_dot, state: "ControllerState") -> "FtppcOutput":
        """The control ``tau`` of eq. 36 and the state derivatives of eq. 21, 22, 37."""
        g = self.gains
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            e6, psi6, z6, inside6, bt, common = self._levels(t, eta, V, eta_d, state)
            alpha = self._alpha(eta, eta_d_dot, z6, bt, common)
            omega = state.alpha_c - alpha
            alpha_c_dot, kappa_dot = filter_derivatives(omega, state.kappa_hat, self.filt)
            z_V, v_V, psi_V = z6[:, 3:], bt.v[:, 3:], psi6[:, 3:]
            T4 = _ev2_over_2vz(z_V, psi_V, v_V, g.form, g.sigma)
            w = coriolis_times(V, self.model) + V @ self.model.D.T
            Mhat_w = np.einsum("bij,bj->bi", state.Mhat, w)
            tau = (common[:, 3:] - T4 + Mhat_w + alpha_c_dot) @ self.model.M.T
            Mhat_dot = -g.rho * state.Mhat - g.delta * (v_V * z_V)[:, :, None] * w[:, None, :]
            barrier_ok = lastall(inside6 & (np.abs(z6) < self._k6))
            finite = lastall(np.isfinite(tau))
        valid = barrier_ok & finite
        return FtppcOutput(
            tau=np.where(valid[:, None], tau, 0.0),
            alpha=alpha,
            alpha_c_dot=alpha_c_dot,
            kappa_dot=kappa_dot,
            Mhat_dot=Mhat_dot,
            z_eta=z6[:, :3],
            z_V=z_V,
            e_eta=e6[:, :3],
            e_V=e6[:, 3:],
            psi_eta=psi6[:, :3],
            psi_V=psi_V,
            barrier_ok=barrier_ok,
            valid=valid,
        )

    def advance(self, state: "ControllerState", out: "FtppcOutput", h: float, rows) -> "ControllerState":
        """Explicit Euler over one sample period ``h`` for the ``rows`` (bool (B,))."""
        r = np.asarray(rows, dtype=bool) & out.valid
        return replace(
            state,
            alpha_c=np.where(r[:, None], state.alpha_c + h * out.alpha_c_dot, state.alpha_c),
            kappa_hat=np.where(r[:, None], state.kappa_hat + h * out.kappa_dot, state.kappa_hat),
            Mhat=np.where(r[:, None, None], state.Mhat + h * out.Mhat_dot, state.Mhat),
        )


PAPER_DESIGN = FtppcDesign()


@dataclass(frozen=True)
class ControllerState:
    """Explicit controller state, batched over B scenarios.

    ``alpha_c`` (B, 3) filter output (m/s, m/s, rad/s); ``kappa_hat`` (B, 3)
    adaptive filter gain; ``Mhat`` (B, 3, 3) estimate of ``M^-1``; ``t0`` (B,)
    envelope clock origin (s); ``psi0_eta``, ``psi0_V`` (B, 3) envelope
    initial widths in use (they differ from the design's after a restart).
    """

    alpha_c: np.ndarray
    kappa_hat: np.ndarray
    Mhat: np.ndarray
    t0: np.ndarray
    psi0_eta: np.ndarray
    psi0_V: np.ndarray


@dataclass(frozen=True)
class FtppcOutput:
    """What one evaluation of the control law returns (all batched)."""

    tau: np.ndarray
    alpha: np.ndarray
    alpha_c_dot: np.ndarray
    kappa_dot: np.ndarray
    Mhat_dot: np.ndarray
    z_eta: np.ndarray
    z_V: np.ndarray
    e_eta: np.ndarray
    e_V: np.ndarray
    psi_eta: np.ndarray
    psi_V: np.ndarray
    barrier_ok: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class BarrierTerms:
    """The pieces of eq. 31/36 that share the barrier angle (all elementwise)."""

    xi: np.ndarray
    v: np.ndarray
    T1: np.ndarray
    T2: np.ndarray
    T3a: np.ndarray
    T3b: np.ndarray


def tracking_error(eta, eta_d):
    """``e_eta = eta - eta_d`` (eq. 11) with the heading error wrapped to [-pi, pi)."""
    e = np.asarray(eta, dtype=float) - np.asarray(eta_d, dtype=float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def _transform(e, psi):
    """``z = eps = tan(pi e / (2 psi))`` and the inside-funnel mask (NaN outside)."""
    ratio = e / psi
    inside = np.abs(ratio) < 1.0
    z = np.tan((0.5 * np.pi) * ratio)
    if not inside.all():
        z[~inside] = np.nan
    return z, inside


def barrier_terms(z, psi, psi_dot, k, l, form: TermForm, sigma: float) -> BarrierTerms:
    """Evaluate ``v, T1, T2, T3a, T3b`` (see module docstring) elementwise.

    Everything is written in ``t = tan(theta)`` alone, using ``sec^2 = 1 + t^2``,
    ``sin cos = t/(1 + t^2)`` and ``sin^2 = t^2/(1 + t^2)`` on ``theta`` in
    ``[0, pi/2)``: one transcendental instead of three (numpy's ``sin`` is
    about five times slower than its ``tan`` here), same values. With
    ``q = xi psi = pi (1 + z^2)/2``: ``k^2/(xi psi) = k^2/q``,
    ``l/xi = l psi/q`` and ``psi^2 xi^2 = q^2``.
    """
    k2 = k * k
    c = np.pi / (2.0 * k2)
    z2 = z * z
    theta = c * z2
    tn = np.tan(theta)
    sec2 = 1.0 + tn * tn
    q = (0.5 * np.pi) * (1.0 + z2)
    xi = q / psi
    v = sec2 - (k2 / q) * tn
    a3 = (0.5 * k2) * psi_dot / (v * q * q)
    if form is TermForm.LIMIT_STABLE:
        # tan(theta)/z = c z tan(theta)/theta, with the limit 1 where theta underflows to 0
        toz = c * z * np.divide(tn, theta, out=np.ones_like(tn), where=theta > 0.0)
    elif form is TermForm.SIGMA_GUARD:
        active = np.abs(z) >= sigma
        toz = np.where(active, tn / np.where(active, z, 1.0), 0.0)
    else:
        raise InvalidParameter("form", form, f"must be one of {[f.value for f in TermForm]}")
    T1 = (l * psi) * toz / (q * sec2)  # l/(z xi) sin cos
    T2 = T1 * (k2 * tn) / (v * q)  # l k^2/(v z xi^2 psi) sin^2
    T3a = a3 * toz  # k^2 psi_dot/(2 v z psi^2 xi^2) tan
    T3b = a3 * z * tn
    return BarrierTerms(xi=xi, v=v, T1=T1, T2=T2, T3a=T3a, T3b=T3b)


def _ev2_over_2vz(z, psi, v, form: TermForm, sigma: float):
    """``e_V^2 / (2 v z)`` with ``e_V = psi (2/pi) arctan(z)`` (eq. 36; Remark 7)."""
    if form is TermForm.LIMIT_STABLE:
        small = np.abs(z) < 1e-4
        zs = np.where(small, 1.0, z)
        atan_over_z = np.where(small, 1.0 - z * z / 3.0, np.arctan(zs) / zs)
        return (psi * _TWO_OVER_PI) ** 2 * z * atan_over_z**2 / (2.0 * v)
    if form is TermForm.SIGMA_GUARD:
        active = np.abs(z) >= sigma
        zs = np.where(active, z, 1.0)
        e_V = psi * _TWO_OVER_PI * np.arctan(z)
        return np.where(active, e_V * e_V / (2.0 * v * zs), 0.0)
    raise InvalidParameter("form", form, f"must be one of {[f.value for f in TermForm]}")
