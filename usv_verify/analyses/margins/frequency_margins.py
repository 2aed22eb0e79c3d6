"""Loop-at-a-time robustness margins of the FTPPC loop at the plant input: gain, phase, delay and disk.

Definitions (the loop broken at the plant input, negative feedback; one channel
cut, the other two closed; :mod:`usv_verify.analyses.margins`):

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

Crossings are located on a frequency grid (:func:`default_omega`) and refined
by Brent's method on the exact state-space response. Margins go into JSON
through :func:`json_margin` (the package's one encoding, ``inf`` as "inf").
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq, minimize, minimize_scalar

from usv_verify._json import jsonable

from .loops import CHANNELS, ChannelLoop, LoopModel, _ct, is_stable, stability_measure
from .operating_point import OperatingPoint

__all__ = ["ChannelMargins", "MultiloopDiskMargin", "LoopMargins", "json_margin", "sorted_poles", "default_omega",
           "channel_margins", "siso_margins", "multiloop_disk_margin", "loop_margins"]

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
            "gain_margin": json_margin(self.gain_margin), "gain_margin_db": json_margin(self.gain_margin_db),
            "w_phase_cross": self.w_phase_cross,
            "gain_margin_low": json_margin(self.gain_margin_low), "gain_margin_low_db": json_margin(self.gain_margin_low_db),
            "w_phase_cross_low": self.w_phase_cross_low,
            "phase_margin_deg": json_margin(self.phase_margin_deg), "w_gain_cross": self.w_gain_cross,
            "delay_margin_s": json_margin(self.delay_margin_s), "w_delay": self.w_delay,
            "delay_margin_samples": json_margin(self.delay_margin_samples),
            "disk_margin_alpha": json_margin(self.disk_margin_alpha),
            "disk_gain_range": [json_margin(g) for g in self.disk_gain_range],
            "disk_gain_margin_db": json_margin(_db(min(self.disk_gain_range[1], 1.0 / self.disk_gain_range[0])
                                            if self.disk_gain_range[0] > 0 else math.inf)),
            "disk_phase_deg": json_margin(self.disk_phase_deg), "w_disk": self.w_disk,
            "open_loop_unstable_poles": self.open_loop_unstable_poles,
            "critical_gains": [[json_margin(k), w] for k, w in self.critical_gains],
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
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in sorted_poles(self.closed_loop_poles)],
            "multiloop_disk": None if ml is None else {
                "alpha_lower": ml.alpha_lower, "alpha_upper": ml.alpha_upper,
                "gain_range": [json_margin(g) for g in ml.gain_range], "phase_deg": ml.phase_deg, "w": ml.w,
                "method": ml.method},
            "omega_range": list(self.omega_range), "notes": list(self.notes),
        }


def json_margin(x):
    """A margin as a JSON document holds it (:func:`usv_verify._json.jsonable`: ``inf`` as the string "inf",
    None as null); a NaN margin raises instead (never NaN silently)."""
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        raise ValueError("a margin came out NaN")
    return jsonable(x)


def _db(k: float) -> float:
    if k == 0.0:
        return -math.inf
    return math.inf if math.isinf(k) else 20.0 * math.log10(k)


def sorted_poles(p):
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
        "gain_margins": [json_margin(g) for g in np.asarray(gms, dtype=float)],
        "w_phase_cross": [float(w) for w in np.asarray(wpcs)],
        "phase_margins_deg": [float(p) for p in np.asarray(pms)],
        "w_gain_cross": [float(w) for w in np.asarray(wgcs)],
        "disk_margin_alpha": alpha,
        "disk_gain_margin_db": json_margin(float(DGM[k])),
        "disk_phase_deg": json_margin(float(DPM[k])),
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
