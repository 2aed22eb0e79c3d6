"""Every margin of the FTPPC loop confronted with closed-loop eigenvalues (no frequency response).

The loop gain scaled by ``margin (1 - 1e-3)`` must keep every eigenvalue
inside the stability region and by ``margin (1 + 1e-3)`` must put one on or
over its boundary; for delays ``0.99`` / ``1.01`` times the delay margin with
a Pade approximation of order :data:`~usv_verify.analyses.margins.delays.PADE_ORDER`
(continuous) or the two integer-sample delays around the margin (sampled,
exact). Independently, the boundary is located from eigenvalues alone (log
scan, then bisection) and must match within the tolerance (:func:`crosscheck`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .delays import PADE_ORDER, _with_delay_continuous, _with_delay_samples, pade_delay
from .frequency_margins import ChannelMargins, LoopMargins, json_margin
from .loops import ChannelLoop, LoopModel, is_stable, stability_measure

__all__ = ["GAIN_TOL", "DELAY_TOL", "GAIN_SCAN_LIMIT", "MarginCheck", "CrossCheck", "crosscheck", "siso_crosscheck"]

#: relative probe on either side of a gain margin in the eigenvalue cross-check
GAIN_TOL = 1e-3
#: relative probe on either side of a (continuous) delay margin
DELAY_TOL = 1e-2
#: gain factors are scanned up to this value (and down to its inverse)
GAIN_SCAN_LIMIT = 1e6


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
        return {k: (json_margin(v) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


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
