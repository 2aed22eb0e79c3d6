"""Figures for the safety report, as self-contained inline SVG strings.

Computing lives elsewhere: every function here only reads result objects
(simulation series, claim evidence) and draws. Output is deterministic
(fixed SVG hash salt, no date metadata), so two runs give identical figures.

Figures stay vector (no rasterization) and truthful when series are long:
a time series is plotted through :func:`decimate`, which cuts it into
:data:`BUCKETS` buckets and keeps, per bucket, its first and last sample and
the samples where each plotted quantity is smallest and largest (and the
edges of NaN gaps), so no spike or dip is lost; a 0/1 switch signal keeps
exactly its change points (lossless for a step plot). Log and symlog axes
have no minor ticks and plain-text (Unicode superscript) labels, which keeps
matplotlib's tick machinery and mathtext out of the hot path.
"""

from __future__ import annotations

import io
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

from usv_verify.model.constraints import Polytope  # noqa: E402

__all__ = ["trajectory_xy", "error_vs_envelope", "switch_signal", "margin_over_time", "closest_approach_hist",
           "bar_chart", "bode_plot", "decimate", "step_points", "BUCKETS"]

_RC = {"svg.hashsalt": "usv-verify", "svg.fonttype": "none", "font.size": 9, "axes.grid": True,
       "grid.alpha": 0.3, "figure.dpi": 100, "path.simplify": True}
HUMAN, SHARED, AUTO, ENV = "#c0392b", "#1f5fa8", "#2e8b57", "#7f7f7f"
#: buckets per plotted line (longer series only): a bucket keeps its first and last sample and the minimum
#: and maximum of each decimated quantity, so a line has at most 4 (a path decimated on x and y: 6) per bucket
BUCKETS = 400


def _svg(fig) -> str:
    """The figure as inline SVG, cropped to its artists plus ``savefig.pad_inches``.

    The crop box comes from ``fig.get_tightbbox`` on the figure's own renderer (each Axes updates its
    ticks and title positions for it) and is handed to ``savefig``: this is what ``bbox_inches="tight"``
    computes, without the extra full draw that matplotlib makes for it (a third of a figure's cost).
    """
    pad = float(plt.rcParams["savefig.pad_inches"])
    box = fig.get_tightbbox(fig.canvas.get_renderer()).padded(pad)
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches=box, metadata={"Date": None})
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]  # drop the XML prolog and DOCTYPE: inline in HTML


# -- decimation ----------------------------------------------------------------------------


def decimate(*ys, buckets: int = BUCKETS) -> np.ndarray:
    """Sorted indices of the samples to plot for the series ``ys`` (each of length N, sharing one x).

    Series of at most ``4 * buckets`` samples are kept whole. Longer ones are
    cut into ``buckets`` consecutive buckets of equal length; each keeps its
    first and last sample and, for every ``y`` in ``ys``, the samples of its
    minimum and maximum (NaN ignored), plus both sides of every change between
    finite and NaN (so gaps stay gaps). Every extremum of every bucket is
    plotted: the drawn line covers the same range as the full series in each
    bucket, and a dip or spike of a single sample survives.
    """
    arrays = [np.asarray(y, dtype=float) for y in ys]
    n = arrays[0].shape[0]
    if n <= 4 * buckets:
        return np.arange(n)
    w = -(-n // buckets)  # samples per bucket (the last one may be shorter)
    rows = -(-n // w)
    starts = np.arange(rows) * w
    keep = [starts, np.minimum(starts + w - 1, n - 1), np.array([n - 1])]
    pad = rows * w - n
    for y in arrays:
        finite = np.isfinite(y)
        lo = np.pad(np.where(finite, y, np.inf), (0, pad), constant_values=np.inf).reshape(rows, w)
        hi = np.pad(np.where(finite, y, -np.inf), (0, pad), constant_values=-np.inf).reshape(rows, w)
        keep.append(starts + np.argmin(lo, axis=1))
        keep.append(starts + np.argmax(hi, axis=1))
        edges = np.flatnonzero(finite[1:] != finite[:-1])
        keep.extend([edges, edges + 1])
    idx = np.unique(np.concatenate(keep))
    return idx[idx < n]


def step_points(k: np.ndarray) -> np.ndarray:
    """Indices where a piecewise-constant signal changes (with the first and last sample): lossless for
    ``step(where="post")``. NaN counts as one value."""
    k = np.asarray(k, dtype=float)
    if k.size <= 2:
        return np.arange(k.size)
    same = (k[1:] == k[:-1]) | (np.isnan(k[1:]) & np.isnan(k[:-1]))
    return np.unique(np.concatenate([[0], np.flatnonzero(~same) + 1, [k.size - 1]]))


# -- axes ----------------------------------------------------------------------------------

_SUP = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _pow10_label(x: float, pos=None) -> str:
    """A tick label in plain text: ``10⁻³``, ``−10⁻¹``, ``3.2×10⁻⁵``, ``0`` (no mathtext)."""
    if x == 0 or not math.isfinite(x):
        return "0" if x == 0 else ""
    sign = "\u2212" if x < 0 else ""
    ex = math.floor(math.log10(abs(x)) + 1e-9)
    mant = abs(x) / 10.0 ** ex
    head = "" if abs(mant - 1.0) < 1e-6 else f"{mant:.2g}\u00d7"
    return f"{sign}{head}10{str(ex).translate(_SUP)}"


def _log_ticks(axis) -> None:
    """A log or symlog axis: major ticks only, labelled in plain text (the grid follows the major ticks)."""
    axis.set_minor_locator(ticker.NullLocator())
    axis.set_major_formatter(ticker.FuncFormatter(_pow10_label))


def _clip_halfplane(poly: list[np.ndarray], a: np.ndarray, c: float) -> list[np.ndarray]:
    """Sutherland-Hodgman: the part of the convex polygon ``poly`` where ``a . p + c <= 0``."""
    out = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        fp, fq = float(a @ p + c), float(a @ q + c)
        if fp <= 0:
            out.append(p)
        if (fp < 0 < fq) or (fq < 0 < fp):
            out.append(p + (fp / (fp - fq)) * (q - p))
    return out


def _xy_region(ax, P: Polytope, xlim, ylim):
    """Shade the x-y section of P_a (rows that do not involve the heading) inside the view, exactly.

    The view rectangle is clipped by each half-plane ``s_j . (x, y) + t_j <= 0``
    (a convex polygon, computed, not sampled); the outline is drawn only along
    the constraint lines, not along the edges of the view.
    """
    rows = np.flatnonzero(np.abs(P.S[:, 2]) < 1e-12) if P.S.shape[1] > 2 else np.arange(P.m)
    poly = [np.array([xlim[0], ylim[0]]), np.array([xlim[1], ylim[0]]), np.array([xlim[1], ylim[1]]),
            np.array([xlim[0], ylim[1]])]
    for r in rows:
        poly = _clip_halfplane(poly, P.S[r, :2], float(P.T[r]))
        if len(poly) < 3:
            return
    xy = np.array(poly)
    ax.fill(xy[:, 0], xy[:, 1], color="#2e8b57", alpha=0.12, lw=0)
    scale = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    on = np.abs(xy @ P.S[rows, :2].T + P.T[rows]) <= 1e-9 * scale * P.row_norms[rows]  # (vertices, rows)
    for i in range(len(xy)):
        j = (i + 1) % len(xy)
        if np.any(on[i] & on[j]):
            ax.plot(xy[[i, j], 0], xy[[i, j], 1], color="#2e8b57", lw=1.2)


def trajectory_xy(P: Polytope, title: str, runs: dict[str, tuple[np.ndarray, str]],
                  reference: np.ndarray | None = None) -> str:
    """x-y paths (``runs``: label -> (eta (N, 3), colour)) over the x-y section of P_a.

    Each path is decimated (:func:`decimate`) on x and y together: every
    bucket keeps the samples of its extreme x and extreme y.
    """
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(4.6, 4.0))
        allxy = np.concatenate([np.asarray(e)[:, :2] for e, _ in runs.values()]
                               + ([reference[:, :2]] if reference is not None else []))
        allxy = allxy[np.all(np.isfinite(allxy), axis=1)]
        lo, hi = allxy.min(axis=0), allxy.max(axis=0)
        pad = 0.15 * max(hi - lo) + 0.2
        xlim, ylim = (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)
        _xy_region(ax, P, xlim, ylim)
        if reference is not None:
            ref = np.asarray(reference)
            i = decimate(ref[:, 0], ref[:, 1])
            ax.plot(ref[i, 0], ref[i, 1], ":", color="k", lw=1, label="reference")
        for label, (eta, colour) in runs.items():
            eta = np.asarray(eta)
            i = decimate(eta[:, 0], eta[:, 1])
            ax.plot(eta[i, 0], eta[i, 1], color=colour, lw=1.4, label=label)
            ax.plot(eta[0, 0], eta[0, 1], "o", color=colour, ms=3)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title)
        ax.legend(loc="best", fontsize=7)
        return _svg(fig)


def error_vs_envelope(t: np.ndarray, e: np.ndarray, psi: np.ndarray, k: float, title: str) -> str:
    """|e_i(t)| against psi_i(t) and the barrier's guarantee psi (2/pi) arctan(k), log scale."""
    labels = ["x (m)", "y (m)", "phi (rad)"]
    t = np.asarray(t)
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(1, 3, figsize=(9.0, 2.8), sharey=True)
        bound = (2 / np.pi) * np.arctan(k)
        for i, ax in enumerate(axes):
            err = np.maximum(np.abs(e[:, i]), 1e-9)
            j = decimate(err)
            ax.semilogy(t[j], err[j], color=AUTO, lw=1.1, label="|e|")
            j = decimate(psi[:, i])
            ax.semilogy(t[j], psi[j, i], color=ENV, lw=1.1, label="psi (envelope)")
            ax.semilogy(t[j], bound * psi[j, i], "--", color=ENV, lw=0.9, label=f"barrier bound {bound:.3g} psi")
            ax.set_title(labels[i])
            ax.set_xlabel("t (s)")
        _log_ticks(axes[0].yaxis)  # shared y: one locator and formatter for the three panels
        axes[0].legend(fontsize=7, loc="lower left")
        fig.suptitle(title, fontsize=9, y=1.06)
        return _svg(fig)


def switch_signal(t: np.ndarray, k: np.ndarray, title: str) -> str:
    """The switch k (0 autonomy, 1 human) as a step plot of its change points (every switch drawn)."""
    t, k = np.asarray(t), np.asarray(k)
    i = step_points(k)
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 1.8))
        ax.step(t[i], k[i], where="post", color=SHARED, lw=1.0)
        ax.set_ylim(-0.1, 1.1)
        ax.set_yticks([0, 1], ["autonomy (0)", "human (1)"])
        ax.set_xlabel("t (s)")
        ax.set_title(title)
        return _svg(fig)


def margin_over_time(series: dict[str, tuple[np.ndarray, np.ndarray, str]], title: str,
                     minima: dict[str, tuple[float, float]] | None = None) -> str:
    """Signed margin to P_a over time (label -> (t, margin, colour)); 0 is the boundary.

    Each run's closest approach is marked and given in the legend: ``minima``
    (label -> (t, margin), e.g. the simulator's summary over every plant step)
    or else the smallest plotted sample.
    """
    minima = dict(minima or {})
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 2.4))
        for label, (t, m, colour) in series.items():
            t, m = np.asarray(t), np.asarray(m, dtype=float)
            i = decimate(m)
            ax.plot(t[i], m[i], color=colour, lw=1.1, label=label)
            if label not in minima and np.any(np.isfinite(m)):
                k = int(np.nanargmin(m))
                minima[label] = (float(t[k]), float(m[k]))
            if label in minima and all(math.isfinite(x) for x in minima[label]):
                tm, mm = minima[label]
                ax.plot([tm], [mm], "v", color=colour, ms=5, label=f"{label}: closest {mm:.3g} at t = {tm:.4g} s")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-3)
        _log_ticks(ax.yaxis)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("margin (m/rad)")
        ax.set_title(title)
        ax.legend(fontsize=7, ncol=2)
        return _svg(fig)


def closest_approach_hist(margins: dict[str, list[float]], title: str) -> str:
    """Distribution of the smallest margin of each adversarial trajectory, per claim."""
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 2.6))
        data = {k: np.asarray(v, dtype=float) for k, v in margins.items() if len(v)}
        if data:
            allm = np.concatenate(list(data.values()))
            lo = max(1e-6, float(np.min(np.abs(allm[allm != 0])))) if np.any(allm != 0) else 1e-6
            bins = np.concatenate([-np.logspace(1, np.log10(lo), 15), np.logspace(np.log10(lo), 1, 15)])
            bins = np.unique(np.sort(bins))
            for label, m in data.items():
                ax.hist(np.clip(m, bins[0], bins[-1]), bins=bins, histtype="step", lw=1.2, label=label)
            ax.set_xscale("symlog", linthresh=lo)
            ticks = [-1.0, -lo, 0.0, lo, 1e-3, 1e-2, 1e-1, 1.0]
            ax.set_xticks(sorted(set(t for t in ticks if bins[0] <= t <= bins[-1])))
            _log_ticks(ax.xaxis)
            ax.axvline(0.0, color="k", lw=0.8)
            ax.legend(fontsize=6, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_xlabel("smallest signed margin of a trajectory (m/rad; < 0: left P_a)")
        ax.set_ylabel("trajectories")
        ax.set_title(title)
        return _svg(fig)


def bar_chart(labels: list[str], values: list[float], title: str, unit: str,
              threshold: float | None = None) -> str:
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 0.35 * len(labels) + 1.0))
        vals = np.asarray([v if np.isfinite(v) else np.nan for v in values], dtype=float)
        y = np.arange(len(labels))
        ax.barh(y, np.nan_to_num(vals, nan=0.0), color=SHARED)
        for yi, v in zip(y, values):
            ax.text(0, yi, f" {v:.3g}" if np.isfinite(v) else " inf", va="center", fontsize=7)
        if threshold is not None:
            ax.axvline(threshold, color=HUMAN, lw=1.0, ls="--")
        ax.set_yticks(y, labels)
        ax.set_xlabel(unit)
        ax.set_title(title)
        return _svg(fig)


def bode_plot(w: np.ndarray, curves: dict[str, tuple[np.ndarray, np.ndarray]], title: str) -> str:
    """Magnitude (dB) and phase (deg) of loop transfers (label -> (mag, phase_deg))."""
    with plt.rc_context(_RC):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9.0, 4.0), sharex=True)
        w = np.asarray(w)
        for label, (mag, ph) in curves.items():
            db, ph = 20 * np.log10(np.maximum(np.asarray(mag), 1e-300)), np.asarray(ph)
            i = decimate(db, ph)
            a1.semilogx(w[i], db[i], lw=1.1, label=label)
            a2.semilogx(w[i], ph[i], lw=1.1, label=label)
        _log_ticks(a2.xaxis)  # shared x
        a1.axhline(0.0, color="k", lw=0.7)
        a2.axhline(-180.0, color="k", lw=0.7)
        a1.set_ylabel("|L| (dB)")
        a2.set_ylabel("phase (deg)")
        a2.set_xlabel("frequency (rad/s)")
        a1.legend(fontsize=7)
        a1.set_title(title)
        return _svg(fig)
