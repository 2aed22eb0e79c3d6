"""Quantitative robustness of STL requirements: a vectorized batch monitor over the simulator's series.

A formula (:mod:`usv_verify.scenarios.stl_syntax`) is evaluated on a batch of traces, each signal
an array ``(B, N)`` sampled every ``period`` seconds (the simulator records at every controller
sample; :func:`trace_signals` maps :class:`usv_verify.sim.types.Series` onto the signal names).
The result is the robustness *signal* ``rho(phi, i)`` at every sample ``i`` (``(B, N)``); the
requirement's robustness on a trace is its value at the first sample, ``rho(phi, 0)``.

Semantics (space robustness of Donze and Maler, discrete time at the sample times; ledger I-60):

* ``e1 >= e2`` and ``e1 > e2``: ``e1 - e2``; ``e1 <= e2`` and ``e1 < e2``: ``e2 - e1`` (the
  quantitative semantics does not separate strict from non-strict comparisons: robustness 0 is the
  boundary, decided by neither);
* ``not``: ``-rho``; ``and``: ``min``; ``or``: ``max``; ``a implies b``: ``max(-rho_a, rho_b)``;
* ``always[a,b] phi`` at ``i``: the minimum of ``rho(phi, j)`` over the samples ``j`` with
  ``t_j - t_i`` in ``[a, b]``; ``eventually``: the maximum. An interval bound that is not a multiple
  of the period keeps exactly the samples inside the interval: ``j - i`` from ``ceil(a / h)`` to
  ``floor(b / h)`` (to a relative 1e-9), and an interval holding no sample is an error;
* ``phi until[a,b] psi`` at ``i``: the maximum over ``t'`` in ``[i + a, i + b]`` of
  ``min(rho(psi, t'), min over i <= k < t' of rho(phi, k))`` (phi up to, not including, the sample
  where psi is met: the discrete-time semantics of Fainekos and Pappas, and rtamt's);
* the unbounded ``always``/``eventually``/``until`` range over ``[i, end of the trace]``;
* the end of the trace: windows are truncated at the trace's last sample; an empty window gives
  ``always`` ``+inf`` and ``eventually``/``until`` ``-inf`` (the neutral elements). So near the
  horizon a bounded requirement is judged on what was observed;
* a trace that stopped early (``length`` shorter than ``N``) ends at its own last sample;
* an undefined sample (NaN: ``z_*`` while the autonomy is disengaged, ``psi_*`` in human mode)
  makes every operator whose window holds it undefined (NaN), never true nor false.

Every temporal operator costs O(N) per trace: sliding-window minima and maxima by the van Herk /
Gil-Werman algorithm (block prefix and suffix scans), the unbounded until by its backward recurrence
``x_i = max(psi_i, min(phi_i, x_{i+1}))``, and the bounded until by the identity (exact in this
discrete semantics, on truncated traces)::

    phi until[a,b] psi (i) = min( always[0,a-1] phi (i),  U(i + a) ),
    U(j) = min( (phi until psi)(j), eventually[0,b-a] psi (j) ).

:func:`reference_robustness` is an independent direct implementation of the same definitions on
one trace (O(N x window)); the claims re-check their decisive trace with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from usv_verify.errors import InvalidParameter
from usv_verify.scenarios.stl_syntax import (
    SIGNALS, Abs, Add, Always, And, Compare, Const, Eventually, Implies, Mul, Neg, Not, Or, Signal, Until,
    sample_bounds, signals_of,
)

__all__ = ["SERIES_FIELDS", "sample_bounds", "robustness", "reference_robustness", "trace_signals",
           "trace_lengths", "TraceRobustness", "evaluate_result"]

#: signal name -> (Series field, component or None): how each signal is read from a simulation
SERIES_FIELDS: dict[str, tuple[str, int | None]] = {
    "margin": ("margin", None),
    "x": ("eta", 0), "y": ("eta", 1), "phi": ("eta", 2),
    "u": ("V", 0), "v": ("V", 1), "r": ("V", 2),
    "e_x": ("e_eta", 0), "e_y": ("e_eta", 1), "e_phi": ("e_eta", 2),
    "psi_x": ("psi_eta", 0), "psi_y": ("psi_eta", 1), "psi_phi": ("psi_eta", 2),
    "z_eta_x": ("z_eta", 0), "z_eta_y": ("z_eta", 1), "z_eta_phi": ("z_eta", 2),
    "z_V_u": ("z_V", 0), "z_V_v": ("z_V", 1), "z_V_r": ("z_V", 2),
    "tau_u": ("tau", 0), "tau_v": ("tau", 1), "tau_r": ("tau", 2),
    "k": ("k", None),
}
assert tuple(SERIES_FIELDS) == SIGNALS, "every signal of the syntax has a series field"

# -- sliding windows (van Herk / Gil-Werman) -------------------------------------------------------------
def _window(x: np.ndarray, a: int, b: int, op, neutral: float) -> np.ndarray:
    """``out[:, i] = op over x[:, i + a .. i + b]`` (truncated at the end; ``neutral`` when empty)."""
    B, N = x.shape
    w = b - a + 1
    y = np.full((B, N), neutral)
    if a < N:
        y[:, : N - a] = x[:, a:]
    if w == 1:
        return y
    L = -(-(N + w - 1) // w) * w
    pad = np.full((B, L), neutral)
    pad[:, :N] = y
    blocks = pad.reshape(B, L // w, w)
    prefix = op.accumulate(blocks, axis=2).reshape(B, L)
    suffix = op.accumulate(blocks[:, :, ::-1], axis=2)[:, :, ::-1].reshape(B, L)
    return op(suffix[:, :N], prefix[:, w - 1: w - 1 + N])


def _suffix(x: np.ndarray, op) -> np.ndarray:
    return op.accumulate(x[:, ::-1], axis=1)[:, ::-1]


def _until_unbounded(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``x_i = max(psi_i, min(phi_i, x_{i+1}))``, ``x_N = -inf`` (NaN-free inputs)."""
    B, N = phi.shape
    out = np.empty((B, N))
    x = np.full(B, -np.inf)
    for i in range(N - 1, -1, -1):
        x = np.maximum(psi[:, i], np.minimum(phi[:, i], x))
        out[:, i] = x
    return out


def _any_window(mask: np.ndarray, a: int, b: int | None) -> np.ndarray:
    """``out[:, i]``: some ``mask[:, j]`` with ``j`` in ``[i + a, i + b]`` (``b`` None: to the end)."""
    f = mask.astype(float)
    if b is not None:
        return _window(f, a, b, np.maximum, 0.0) > 0
    B, N = f.shape
    out = np.zeros((B, N), dtype=bool)
    if a < N:
        out[:, : N - a] = _suffix(f[:, a:], np.maximum) > 0
    return out


def _until(phi: np.ndarray, psi: np.ndarray, a: int, b: int | None, last: np.ndarray) -> np.ndarray:
    """``phi until[a,b] psi`` (``b`` None: unbounded); ``last`` (B,) index of each trace's last sample,
    where phi is never read (phi is required only before the sample that meets psi)."""
    nphi, npsi = np.isnan(phi), np.isnan(psi)
    undefined = None
    if nphi.any() or npsi.any():  # undefined where a window reads an undefined sample
        nphi = nphi.copy()
        nphi[np.arange(phi.shape[0]), last] = False
        read_phi = _any_window(nphi, 0, None if b is None else b - 1) if (b is None or b >= 1) \
            else np.zeros_like(nphi)
        undefined = read_phi | _any_window(npsi, a, b)
        # where psi's window is empty (past the trace's end) nothing is read: -inf, not undefined
        undefined &= np.arange(phi.shape[1])[None, :] + a <= last[:, None]
        phi = np.where(np.isnan(phi), 0.0, phi)
        psi = np.where(npsi, 0.0, psi)
    uu = _until_unbounded(phi, psi)
    if b is None:
        out = uu
    else:
        u0 = np.minimum(uu, _window(psi, 0, b - a, np.maximum, -np.inf))
        if a == 0:
            out = u0
        else:
            B, N = phi.shape
            shifted = np.full((B, N), -np.inf)
            if a < N:
                shifted[:, : N - a] = u0[:, a:]
            out = np.minimum(_window(phi, 0, a - 1, np.minimum, np.inf), shifted)
    if undefined is not None:
        out = np.where(undefined, np.nan, out)
    return out


# -- the monitor ---------------------------------------------------------------------------------------
def _expr(e, sig: Mapping[str, np.ndarray]):
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Signal):
        return sig[e.name]
    if isinstance(e, Neg):
        return -_expr(e.arg, sig)
    if isinstance(e, Abs):
        return np.abs(_expr(e.arg, sig))
    if isinstance(e, Add):
        return _expr(e.left, sig) + e.sign * _expr(e.right, sig)
    if isinstance(e, Mul):
        return e.factor * _expr(e.arg, sig)
    raise TypeError(f"not an STL expression: {e!r}")


class _Monitor:
    def __init__(self, sig: Mapping[str, np.ndarray], period: float, beyond: np.ndarray | None, shape, last):
        self.sig, self.period, self.beyond, self.shape, self.last = sig, period, beyond, shape, last

    def masked(self, x: np.ndarray, neutral: float) -> np.ndarray:
        return x if self.beyond is None else np.where(self.beyond, neutral, x)

    def bounds(self, node) -> tuple[int, int | None]:
        if node.hi is None:
            return 0, None
        return sample_bounds(node.lo, node.hi, self.period)

    def eval(self, node) -> np.ndarray:
        if isinstance(node, Compare):
            left, right = _expr(node.left, self.sig), _expr(node.right, self.sig)
            val = left - right if node.op in (">=", ">") else right - left
            return np.broadcast_to(np.asarray(val, dtype=float), self.shape)
        if isinstance(node, Not):
            return -self.eval(node.arg)
        if isinstance(node, And):
            return np.minimum(self.eval(node.left), self.eval(node.right))
        if isinstance(node, Or):
            return np.maximum(self.eval(node.left), self.eval(node.right))
        if isinstance(node, Implies):
            return np.maximum(-self.eval(node.left), self.eval(node.right))
        if isinstance(node, (Always, Eventually)):
            always = isinstance(node, Always)
            op, neutral = (np.minimum, np.inf) if always else (np.maximum, -np.inf)
            x = self.masked(np.asarray(self.eval(node.arg), dtype=float), neutral)
            a, b = self.bounds(node)
            return _suffix(x, op) if b is None else _window(x, a, b, op, neutral)
        if isinstance(node, Until):
            phi = self.masked(np.asarray(self.eval(node.left), dtype=float), np.inf)
            psi = self.masked(np.asarray(self.eval(node.right), dtype=float), -np.inf)
            a, b = self.bounds(node)
            return _until(phi, psi, a, b, self.last)
        raise TypeError(f"not an STL formula: {node!r}")


def _signal_arrays(formula, signals: Mapping[str, object]) -> tuple[dict[str, np.ndarray], tuple[int, int]]:
    names = signals_of(formula)
    missing = [n for n in names if n not in signals]
    if missing:
        raise InvalidParameter("signals", sorted(signals), f"must give the formula's signals {list(names)}; "
                                                            f"missing {missing}")
    arrays = {n: np.asarray(signals[n], dtype=float) for n in names}
    shapes = {np.shape(a) for a in signals.values()}  # the batch's shape, also for a formula of constants
    for n, arr in arrays.items():
        if arr.ndim not in (1, 2):
            raise InvalidParameter(f"signals[{n!r}]", arr.shape, "must have shape (N,) or (B, N)")
    shape = np.broadcast_shapes(*shapes) if shapes else (1, 1)
    shape = (1,) + shape if len(shape) == 1 else shape
    return {n: np.broadcast_to(a, shape) for n, a in arrays.items()}, shape


def robustness(formula, signals: Mapping[str, object], period: float, length=None) -> np.ndarray:
    """The robustness signal ``rho(formula, i)``, shape ``(B, N)``.

    Parameters
    ----------
    formula : an AST of :func:`usv_verify.scenarios.stl_syntax.parse`
    signals : mapping of signal name to an array ``(B, N)`` or ``(N,)`` (shared by the batch)
    period : float
        Sample period (s): converts the intervals' seconds to samples (:func:`sample_bounds`).
    length : array of int (B,), optional
        Samples of each trace (the rest are beyond its end, where windows are truncated; the output
        there is NaN). Default: every trace has all ``N`` samples.
    """
    sig, shape = _signal_arrays(formula, signals)
    if shape[1] < 1:
        raise InvalidParameter("signals", shape, "need at least one sample")
    beyond = None
    last = np.full(shape[0], shape[1] - 1)
    if length is not None:
        ln = np.broadcast_to(np.asarray(length, dtype=int), (shape[0],))
        if np.any(ln < 0) or np.any(ln > shape[1]):
            raise InvalidParameter("length", ln.tolist(), f"must lie in [0, {shape[1]}] (samples)")
        beyond = np.arange(shape[1])[None, :] >= ln[:, None]
        last = np.clip(ln - 1, 0, shape[1] - 1)
    sample_bounds(1.0, 1.0, period)  # validates the period
    out = np.array(_Monitor(sig, period, beyond, shape, last).eval(formula), dtype=float)
    if beyond is not None:
        out[beyond] = np.nan
    return out


# -- the reference implementation (one trace, the definitions as written) ------------------------------
def _ref_expr(e, sig, i):
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Signal):
        return float(sig[e.name][i])
    if isinstance(e, Neg):
        return -_ref_expr(e.arg, sig, i)
    if isinstance(e, Abs):
        return abs(_ref_expr(e.arg, sig, i))
    if isinstance(e, Add):
        return _ref_expr(e.left, sig, i) + e.sign * _ref_expr(e.right, sig, i)
    if isinstance(e, Mul):
        return e.factor * _ref_expr(e.arg, sig, i)
    raise TypeError(f"not an STL expression: {e!r}")


def _nanmin(vals) -> float:
    arr = np.asarray(vals, dtype=float)
    return math.inf if arr.size == 0 else float(np.min(arr))


def _nanmax(vals) -> float:
    arr = np.asarray(vals, dtype=float)
    return -math.inf if arr.size == 0 else float(np.max(arr))


def reference_robustness(formula, signals: Mapping[str, object], period: float) -> np.ndarray:
    """:func:`robustness` of ONE trace (signals ``(N,)``) straight from the definitions, O(N x window):
    an independent implementation to check the fast monitor against."""
    sig = {n: np.asarray(signals[n], dtype=float) for n in signals_of(formula)}
    given = [np.asarray(v) for v in signals.values()]
    N = len(given[0]) if given else 1

    def rho(node) -> np.ndarray:
        if isinstance(node, Compare):
            out = np.empty(N)
            for i in range(N):
                left, right = _ref_expr(node.left, sig, i), _ref_expr(node.right, sig, i)
                out[i] = left - right if node.op in (">=", ">") else right - left
            return out
        if isinstance(node, Not):
            return -rho(node.arg)
        if isinstance(node, (And, Or, Implies)):
            left, right = rho(node.left), rho(node.right)
            if isinstance(node, Implies):
                left = -left
            pick = min if isinstance(node, And) else max
            return np.array([np.nan if np.isnan(p) or np.isnan(q) else pick(p, q) for p, q in zip(left, right)])
        if node.hi is None:
            a, b = 0, N
        else:
            a, b = sample_bounds(node.lo, node.hi, period)
        if isinstance(node, (Always, Eventually)):
            x = rho(node.arg)
            agg = _nanmin if isinstance(node, Always) else _nanmax
            return np.array([agg(x[i + a: i + b + 1]) for i in range(N)])
        if isinstance(node, Until):
            phi, psi = rho(node.left), rho(node.right)
            out = np.empty(N)
            for i in range(N):
                lo, hi = i + a, min(i + b, N - 1)
                if lo > hi:
                    out[i] = -math.inf
                    continue
                # before[k] = min of phi over [i, t' - 1] for t' = i + k (the empty minimum +inf at t' = i)
                before = np.concatenate([[math.inf], np.minimum.accumulate(phi[i:hi])])
                out[i] = _nanmax(np.minimum(psi[lo:hi + 1], before[lo - i:hi - i + 1]))
            return out
        raise TypeError(f"not an STL formula: {node!r}")

    return rho(formula)


# -- the simulator's series ------------------------------------------------------------------------------
def trace_signals(series, names=SIGNALS) -> dict[str, np.ndarray]:
    """The signals ``names`` of a :class:`usv_verify.sim.types.Series` as arrays ``(B, N)``."""
    out = {}
    for n in names:
        if n not in SERIES_FIELDS:
            raise InvalidParameter("signal", n, f"must be one of {', '.join(SIGNALS)}")
        fld, comp = SERIES_FIELDS[n]
        arr = np.asarray(getattr(series, fld), dtype=float)
        out[n] = (arr if comp is None else arr[..., comp]).T
    return out


def trace_lengths(series) -> np.ndarray:
    """Per row, the samples recorded while the run was alive (the margin is NaN once it stopped)."""
    alive = np.isfinite(np.asarray(series.margin, dtype=float)).T  # (B, N)
    dead = ~alive
    first_dead = np.where(dead.any(axis=1), np.argmax(dead, axis=1), alive.shape[1])
    return first_dead.astype(int)


@dataclass(frozen=True)
class TraceRobustness:
    """A requirement on a batch of runs: ``value`` (B,) robustness at t = 0 (NaN: undefined);
    ``length`` (B,) samples evaluated; ``broken`` (B,) the closed loop stopped before the horizon."""

    value: np.ndarray
    length: np.ndarray
    broken: np.ndarray
    period: float

    @property
    def undefined(self) -> np.ndarray:
        return np.isnan(self.value)


def evaluate_result(formula, res) -> TraceRobustness:
    """The requirement on every run of a :class:`usv_verify.sim.types.SimResult` (series kept)."""
    if res.series is None:
        raise InvalidParameter("keep_series", False, "the requirement monitor needs the series (keep_series=True)")
    period = res.options.control_period * res.options.record_every
    length = trace_lengths(res.series)
    rho = robustness(formula, trace_signals(res.series, signals_of(formula)), period, length)
    broken = np.array([st.value != "ok" for st in res.status])
    return TraceRobustness(value=rho[:, 0].copy(), length=length, broken=broken, period=period)
