"""Figures for the safety report, as self-contained inline SVG strings.

Computing lives elsewhere: every function here only draws the arrays it is
given (series of a results document, claim evidence). Output is deterministic
(fixed SVG hash salt, no date metadata), so the same data give identical figures.

Figures stay vector (no rasterization) and truthful when series are long:
the series arrive decimated by :func:`usv_verify.claims.figure_data.decimate`
(per bucket its first and last sample and the samples where each drawn
quantity is smallest and largest, and the edges of NaN gaps, so no spike or
dip is lost; a 0/1 switch signal exactly its change points), and every sample
given is drawn. Log and symlog axes have no minor ticks and plain-text
(Unicode superscript) labels, which keeps matplotlib's tick machinery and
mathtext out of the hot path.

matplotlib is used through its object-oriented API only: each figure is a
:class:`matplotlib.figure.Figure` made directly on an Agg canvas
(:func:`_subplots`), never through ``pyplot``, and no backend is selected
(no ``matplotlib.use``). matplotlib is imported inside the functions that
draw, so importing this module does not import it.
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np

__all__ = ["trajectory_xy", "error_vs_envelope", "error_ratio", "switch_signal", "margin_over_time",
           "margin_and_switch", "tracking_error_strategies", "closest_approach_hist", "closest_approach_dots",
           "margins_chart", "bar_chart", "bode_plot", "series_colours", "HALF", "FULL", "LOG_FLOOR"]

_RC = {"svg.hashsalt": "usv-verify", "svg.fonttype": "none", "font.size": 9, "axes.grid": True,
       "grid.alpha": 0.3, "figure.dpi": 100, "path.simplify": True}
HUMAN, SHARED, AUTO, ENV = "#c0392b", "#1f5fa8", "#2e8b57", "#7f7f7f"
#: a qualitative palette (Okabe-Ito, colour-blind safe) for figures with several series: one colour each
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999933", "#882255",
           "#44AA99")
#: figure widths (inches at 100 dpi) for two figures per row and for one full-width figure of the report
HALF, FULL = 6.4, 12.8
#: the floor of a log axis: smaller values (and zeros) are drawn at it
LOG_FLOOR = 1e-9


def series_colours(labels) -> dict[str, str]:
    """One distinct colour per label, in order (labels beyond the palette cycle, with a warning in the
    legend impossible to miss: they get the palette again; callers keep series per axes below its size)."""
    return {label: PALETTE[i % len(PALETTE)] for i, label in enumerate(dict.fromkeys(labels))}


def _legend_outside(ax, *, ncol: int = 3, where: str = "below", **kw) -> None:
    """The legend outside the data: under the axes (``below``) or to their right (``right``)."""
    if where == "right":
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False, **kw)
    else:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=ncol, fontsize=8, frameon=False, **kw)


@contextlib.contextmanager
def _style():
    """The report's figure style (:data:`_RC`) while a figure is made and drawn (matplotlib imported here)."""
    import matplotlib

    with matplotlib.rc_context(_RC):
        yield


def _subplots(nrows: int = 1, ncols: int = 1, *, figsize, **kw):
    """``(figure, axes)`` as ``pyplot.subplots`` makes them, but a :class:`~matplotlib.figure.Figure` on its own
    Agg canvas: no pyplot, no figure registry (nothing to close), no backend selected. ``kw`` go to
    :meth:`Figure.subplots` (``sharex``, ``sharey``, ``squeeze``, ``gridspec_kw``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)  # the renderer _svg measures the crop box with (savefig switches to SVG itself)
    return fig, fig.subplots(nrows, ncols, **kw)


def _svg(fig) -> str:
    """The figure as inline SVG, cropped to its artists plus ``savefig.pad_inches``.

    The crop box comes from ``fig.get_tightbbox`` on the figure's own renderer (each Axes updates its
    ticks and title positions for it) and is handed to ``savefig``: this is what ``bbox_inches="tight"``
    computes, without the extra full draw that matplotlib makes for it (a third of a figure's cost).
    """
    import matplotlib

    pad = float(matplotlib.rcParams["savefig.pad_inches"])
    box = fig.get_tightbbox(fig.canvas.get_renderer()).padded(pad)
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches=box, metadata={"Date": None})
    text = buf.getvalue()
    return text[text.index("<svg"):]  # drop the XML prolog and DOCTYPE: inline in HTML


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
    from matplotlib import ticker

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


def _equal_aspect(ax, xlim, ylim) -> tuple[tuple[float, float], tuple[float, float]]:
    """``xlim``, ``ylim`` widened about their centres so that a metre is as long on both axes of ``ax``'s box
    (what ``adjustable="datalim"`` does when the figure is drawn, but without overriding limits already set,
    and its "Ignoring fixed limits" warning). The axes' position is final: the figures use no layout engine."""
    pos = ax.get_position()
    box = (pos.width * ax.figure.get_figwidth()) / (pos.height * ax.figure.get_figheight())
    (x0, x1), (y0, y1) = xlim, ylim
    if (x1 - x0) / (y1 - y0) < box:
        half, mid = 0.5 * (y1 - y0) * box, 0.5 * (x0 + x1)
        return (mid - half, mid + half), (y0, y1)
    half, mid = 0.5 * (x1 - x0) / box, 0.5 * (y0 + y1)
    return (x0, x1), (mid - half, mid + half)


def _xy_region(ax, region: dict, xlim, ylim):
    """Shade the x-y section of the set ``region`` (``{"name", "S", "T"}``: the rows ``S eta + T <= 0``; rows
    that do not involve the heading) inside the view, exactly.

    The view rectangle is clipped by each half-plane ``s_j . (x, y) + t_j <= 0``
    (a convex polygon, computed, not sampled); the outline is drawn only along
    the constraint lines, not along the edges of the view.
    """
    S, T = np.asarray(region["S"], dtype=float), np.asarray(region["T"], dtype=float)
    norms = np.linalg.norm(S, axis=1)
    rows = np.flatnonzero(np.abs(S[:, 2]) < 1e-12) if S.shape[1] > 2 else np.arange(S.shape[0])
    poly = [np.array([xlim[0], ylim[0]]), np.array([xlim[1], ylim[0]]), np.array([xlim[1], ylim[1]]),
            np.array([xlim[0], ylim[1]])]
    for r in rows:
        poly = _clip_halfplane(poly, S[r, :2], float(T[r]))
        if len(poly) < 3:
            return
    xy = np.array(poly)
    ax.fill(xy[:, 0], xy[:, 1], color="#2e8b57", alpha=0.12, lw=0)
    scale = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    on = np.abs(xy @ S[rows, :2].T + T[rows]) <= 1e-9 * scale * norms[rows]  # (vertices, rows)
    for i in range(len(xy)):
        j = (i + 1) % len(xy)
        if np.any(on[i] & on[j]):
            ax.plot(xy[[i, j], 0], xy[[i, j], 1], color="#2e8b57", lw=1.2)


def trajectory_xy(region: dict, title: str, runs: dict[str, tuple[np.ndarray, str]],
                  reference: np.ndarray | None = None, focus: tuple[str, ...] | None = None) -> str:
    """x-y paths (``runs``: label -> (xy (N, 2), colour), the first sample marked) over the x-y section of
    the set ``region`` (see :func:`_xy_region`).

    The view covers the runs named in ``focus`` (default: all) and the reference, padded; other runs
    are drawn clipped to it (a human-only path that leaves far away shows where it leaves).
    """
    focus = tuple(runs) if focus is None else focus
    with _style():
        fig, ax = _subplots(figsize=(HALF * 0.62, 3.5))
        seen = [np.asarray(runs[k][0])[:, :2] for k in focus] + ([reference[:, :2]] if reference is not None else [])
        allxy = np.concatenate(seen)
        allxy = allxy[np.all(np.isfinite(allxy), axis=1)]
        lo, hi = allxy.min(axis=0), allxy.max(axis=0)
        pad = 0.3 * max(hi - lo) + 0.3
        xlim, ylim = _equal_aspect(ax, (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad))
        _xy_region(ax, region, xlim, ylim)
        if reference is not None:
            ref = np.asarray(reference)
            ax.plot(ref[:, 0], ref[:, 1], ":", color="k", lw=1, label="reference")
        for label, (eta, colour) in runs.items():
            eta = np.asarray(eta)
            ax.plot(eta[:, 0], eta[:, 1], color=colour, lw=1.4, label=label)
            ax.plot(eta[0, 0], eta[0, 1], "o", color=colour, ms=3)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")  # keeps the limits above
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title)
        ax.plot([], [], "s", color="#2e8b57", alpha=0.3, label=f"{region['name'] or 'P_a'} (x-y section)")
        _legend_outside(ax, where="right")
        return _svg(fig)


def error_vs_envelope(t: np.ndarray, e: np.ndarray, psi: np.ndarray, k: float, title: str) -> str:
    """|e_i(t)| against psi_i(t) and the barrier's guarantee psi (2/pi) arctan(k), log scale."""
    labels = ["x (m)", "y (m)", "phi (rad)"]
    t = np.asarray(t)
    with _style():
        fig, axes = _subplots(1, 3, figsize=(9.0, 2.8), sharey=True)
        bound = (2 / np.pi) * np.arctan(k)
        for i, ax in enumerate(axes):
            err = np.maximum(np.abs(e[:, i]), LOG_FLOOR)
            ax.semilogy(t, err, color=AUTO, lw=1.1, label="|e|")
            ax.semilogy(t, psi[:, i], color=ENV, lw=1.1, label="psi (envelope)")
            ax.semilogy(t, bound * psi[:, i], "--", color=ENV, lw=0.9, label=f"barrier bound {bound:.3g} psi")
            ax.set_title(labels[i])
            ax.set_xlabel("t (s)")
        _log_ticks(axes[0].yaxis)  # shared y: one locator and formatter for the three panels
        axes[0].legend(fontsize=7, loc="lower left")
        fig.suptitle(title, fontsize=9, y=1.06)
        return _svg(fig)


def switch_signal(t: np.ndarray, k: np.ndarray, title: str) -> str:
    """The switch k (0 autonomy, 1 human) as a step plot of the samples given (its change points,
    :func:`usv_verify.claims.figure_data.step_points`, draw every switch)."""
    t, k = np.asarray(t), np.asarray(k, dtype=float)
    with _style():
        fig, ax = _subplots(figsize=(9.0, 1.8))
        ax.step(t, k, where="post", color=SHARED, lw=1.0)
        ax.set_ylim(-0.1, 1.1)
        ax.set_yticks([0, 1], ["autonomy (0)", "human (1)"])
        ax.set_xlabel("t (s)")
        ax.set_title(title)
        return _svg(fig)


def _margin_curve(ax, t, m, colour, label: str, minima: dict) -> None:
    """One signed-margin curve and its closest approach: the one given in ``minima`` (the simulator's, over
    every plant step) or else the curve's own, marked and labelled."""
    ax.plot(t, m, color=colour, lw=1.1, label=label)
    if label not in minima and np.any(np.isfinite(m)):
        k = int(np.nanargmin(m))
        minima[label] = (float(t[k]), float(m[k]))
    if label in minima and all(math.isfinite(x) for x in minima[label]):
        tm, mm = minima[label]
        ax.plot([tm], [mm], "v", color=colour, ms=5, label=f"{label}: closest {mm:.3g} at t = {tm:.4g} s")


def _margin_axis(ax) -> None:
    """The zero line and the symmetric-log scale of a margin axis."""
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-3)
    _log_ticks(ax.yaxis)


def margin_over_time(series: dict[str, tuple[np.ndarray, np.ndarray, str]], title: str,
                     minima: dict[str, tuple[float, float]] | None = None) -> str:
    """Signed margin to P_a over time (label -> (t, margin, colour)); 0 is the boundary.

    Each run's closest approach is marked and given in the legend: ``minima``
    (label -> (t, margin), e.g. the simulator's summary over every plant step)
    or else the smallest plotted sample.
    """
    minima = dict(minima or {})
    with _style():
        fig, ax = _subplots(figsize=(9.0, 2.4))
        for label, (t, m, colour) in series.items():
            _margin_curve(ax, np.asarray(t), np.asarray(m, dtype=float), colour, label, minima)
        _margin_axis(ax)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("margin (m/rad)")
        ax.set_title(title)
        ax.legend(fontsize=7, ncol=2)
        return _svg(fig)


def closest_approach_hist(margins: dict[str, dict[str, list[float]]], title: str) -> str:
    """Distribution of the smallest margin of each adversarial trajectory: one panel per scenario
    (scenario -> {series label -> margins}), one colour per series label across panels."""
    from matplotlib.lines import Line2D

    colours = series_colours(lbl for per in margins.values() for lbl in per)
    data = {sc: {k: np.asarray(v, dtype=float) for k, v in per.items() if len(v)} for sc, per in margins.items()}
    data = {sc: per for sc, per in data.items() if per}
    allm = np.concatenate([m for per in data.values() for m in per.values()]) if data else np.zeros(0)
    lo = max(1e-6, float(np.min(np.abs(allm[allm != 0])))) if np.any(allm != 0) else 1e-6
    bins = np.unique(np.sort(np.concatenate([-np.logspace(1, np.log10(lo), 15), np.logspace(np.log10(lo), 1, 15)])))
    cols = 2 if len(data) > 1 else 1
    rows = max(1, -(-len(data) // cols))
    with _style():
        fig, axes = _subplots(rows, cols, figsize=(FULL, 2.2 * rows + 0.6), squeeze=False, sharex=True)
        for ax, (sc, per) in zip(axes.flat, data.items()):
            for label, m in per.items():
                ax.hist(np.clip(m, bins[0], bins[-1]), bins=bins, histtype="step", lw=1.2, color=colours[label],
                        label=label)
            ax.set_xscale("symlog", linthresh=lo)
            _log_ticks(ax.xaxis)
            ax.axvline(0.0, color="k", lw=0.8)
            ax.set_title(sc, fontsize=9)
            ax.set_ylabel("trajectories")
        for ax in list(axes.flat)[len(data):]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("smallest signed margin of a trajectory (m/rad; < 0: left P_a)")
        handles = [Line2D([], [], color=c, lw=1.2) for c in colours.values()]
        fig.legend(handles, list(colours), loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=min(len(colours), 5),
                   fontsize=8, frameon=False)
        fig.suptitle(title, fontsize=10)
        return _svg(fig)


def bar_chart(labels: list[str], values: list[float], title: str, unit: str,
              threshold: float | None = None) -> str:
    with _style():
        fig, ax = _subplots(figsize=(9.0, 0.35 * len(labels) + 1.0))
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
    with _style():
        fig, (a1, a2) = _subplots(2, 1, figsize=(9.0, 4.0), sharex=True)
        w = np.asarray(w)
        for label, (mag, ph) in curves.items():
            db, ph = 20 * np.log10(np.maximum(np.asarray(mag), 1e-300)), np.asarray(ph)
            a1.semilogx(w, db, lw=1.1, label=label)
            a2.semilogx(w, ph, lw=1.1, label=label)
        _log_ticks(a2.xaxis)  # shared x
        a1.axhline(0.0, color="k", lw=0.7)
        a2.axhline(-180.0, color="k", lw=0.7)
        a1.set_ylabel("|L| (dB)")
        a2.set_ylabel("phase (deg)")
        a2.set_xlabel("frequency (rad/s)")
        a1.legend(fontsize=7)
        a1.set_title(title)
        return _svg(fig)


def error_ratio(channels: dict[str, tuple[np.ndarray, np.ndarray]], k: float, title: str) -> str:
    """|e_i(t)| / psi_i(t) per degree of freedom (``channels``: label (x, y, phi) -> (t, ratio)) against the
    barrier's guarantee (2/pi) arctan(k), log scale.

    Theorem 1's claim is ``|e_i| < psi_i (2/pi) arctan(k)``: on this scale it is one horizontal line for all
    three degrees of freedom.
    """
    bound = (2 / np.pi) * np.arctan(k)
    colours = series_colours(channels)
    with _style():
        fig, ax = _subplots(figsize=(HALF, 2.7))
        for label, (t, r) in channels.items():
            r = np.maximum(np.asarray(r, dtype=float), LOG_FLOOR)
            ax.semilogy(np.asarray(t), r, color=colours[label], lw=1.0, label=f"|e_{label}| / psi_{label}")
        ax.axhline(bound, color="k", ls="--", lw=0.9, label=f"barrier guarantee {bound:.3g}")
        ax.axhline(1.0, color=ENV, ls=":", lw=0.9, label="envelope (1)")
        _log_ticks(ax.yaxis)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("|e| / psi")
        ax.set_title(title)
        _legend_outside(ax, ncol=5)
        return _svg(fig)


def margin_and_switch(series: dict[str, tuple[np.ndarray, np.ndarray, str]], switch: tuple[np.ndarray, np.ndarray],
                      title: str, minima: dict[str, tuple[float, float]] | None = None) -> str:
    """The signed margin to P_a (label -> (t, margin, colour), symlog) above the shared run's switch k_sf
    (``switch``: (t, k) at its change points, drawn as steps).

    Each run's closest approach is marked: ``minima`` (label -> (t, margin), e.g. the simulator's summary
    over every plant step) or else the smallest plotted sample.
    """
    tk, k = np.asarray(switch[0]), np.asarray(switch[1], dtype=float)
    minima = dict(minima or {})
    with _style():
        fig, (a1, a2) = _subplots(2, 1, figsize=(HALF, 3.0), sharex=True,
                                     gridspec_kw={"height_ratios": [3, 1]})
        for label, (t, m, colour) in series.items():
            _margin_curve(a1, np.asarray(t), np.asarray(m, dtype=float), colour, label, minima)
        _margin_axis(a1)
        a1.set_ylabel("margin (m/rad)")
        a1.set_title(title)
        a2.step(tk, k, where="post", color=SHARED, lw=0.9)
        a2.set_ylim(-0.15, 1.15)
        a2.set_yticks([0, 1], ["autonomy", "human"])
        a2.set_ylabel("k_sf")
        a2.set_xlabel("t (s)")
        handles, labels = a1.get_legend_handles_labels()  # the margin's legend, under both axes
        a2.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.75), ncol=2, fontsize=8,
                  frameon=False)
        return _svg(fig)


def tracking_error_strategies(errors: dict[str, tuple[np.ndarray, np.ndarray, str]],
                              bounds: dict[str, tuple[float, str]], settle: float, title: str) -> str:
    """Position tracking error (label -> (t, max(|e_x|, |e_y|) (m), colour)) of several controllers, log scale,
    with the paper's stated bounds (label -> (m, colour), dashed) and the settling time T (dotted)."""
    with _style():
        fig, ax = _subplots(figsize=(HALF, 2.9))
        for label, (t, err, colour) in errors.items():
            err = np.maximum(np.asarray(err, dtype=float), LOG_FLOOR)
            ax.semilogy(np.asarray(t), err, color=colour, lw=1.1, label=label)
        for label, (b, colour) in bounds.items():
            ax.axhline(b, color=colour, ls="--", lw=0.9, label=label)
        ax.axvline(settle, color=ENV, ls=":", lw=0.9, label=f"T = {settle:.4g} s")
        _log_ticks(ax.yaxis)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("max(|e_x|, |e_y|) (m)")
        ax.set_title(title)
        _legend_outside(ax, ncol=3)
        return _svg(fig)


def closest_approach_dots(rows: dict[str, list[tuple[str, float, float, bool]]], title: str) -> str:
    """Closest approach of each invariance claim, grouped by scenario (one row each; label ->
    [(variant, smallest margin (m), inter-step slack (m), no exit found)]); one colour per variant across
    rows; for a campaign that found no exit a grey bar spans +-slack around 0 (a closest approach inside it
    cannot exclude an exit between plant steps)."""
    variants = series_colours(v for pts in rows.values() for v, _, _, _ in pts)
    with _style():
        fig, ax = _subplots(figsize=(HALF, 0.55 * len(rows) + 1.3))
        names = list(rows)
        slack_drawn = False
        for y, name in enumerate(names):
            pts = rows[name]
            for j, (variant, m, slack, undecided) in enumerate(pts):
                off = y + 0.6 * (j - (len(pts) - 1) / 2) / max(len(pts), 1)
                if undecided and math.isfinite(slack) and slack > 0:  # the zone where an exit is not excluded
                    ax.plot([-slack, slack], [off, off], color="#bbbbbb", lw=3, solid_capstyle="butt",
                            label=None if slack_drawn else "+- inter-step slack (dt max|V|)")
                    slack_drawn = True
                if math.isfinite(m):
                    ax.plot([m], [off], "o", color=variants[variant], ms=5)
        for variant, colour in variants.items():
            ax.plot([], [], "o", color=colour, ms=5, label=variant)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xscale("symlog", linthresh=1e-4)
        lo, hi = ax.get_xlim()
        ax.set_xticks([x for x in (-1e2, -1.0, -1e-2, -1e-4, 0.0, 1e-4, 1e-2, 1.0, 1e2) if lo <= x <= hi])
        _log_ticks(ax.xaxis)
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(-0.6, len(names) - 0.4)
        ax.invert_yaxis()
        ax.set_xlabel("closest approach to the boundary of P_a (m; < 0: left the set)")
        ax.set_title(title)
        _legend_outside(ax, ncol=3)
        return _svg(fig)


def margins_chart(channels: list[str], loops: dict[str, tuple[list[float], list[float]]], title: str,
                  gain_target: float | None = None, phase_target: float | None = None) -> str:
    """Lower gain margin (factor) and phase margin (deg) per channel for each loop (label -> (gain factors,
    phase margins), one value per channel), as grouped horizontal bars with the targets dashed."""
    colours = series_colours(loops)
    with _style():
        fig, (a1, a2) = _subplots(1, 2, figsize=(HALF, 0.22 * len(channels) * max(len(loops), 1) + 1.0),
                                     sharey=True)
        y = np.arange(len(channels))
        h = 0.8 / max(len(loops), 1)
        for i, (label, (gm, pm)) in enumerate(loops.items()):
            off = y - 0.4 + h * (i + 0.5)
            a1.barh(off, np.nan_to_num(np.asarray(gm, dtype=float)), height=h, color=colours[label], label=label)
            a2.barh(off, np.nan_to_num(np.asarray(pm, dtype=float)), height=h, color=colours[label])
        if gain_target is not None:
            a1.axvline(gain_target, color="k", ls="--", lw=0.9, label=f"target {gain_target:g}")
        if phase_target is not None:
            a2.axvline(phase_target, color="k", ls="--", lw=0.9)
        a1.set_yticks(y, channels)
        a1.invert_yaxis()
        a1.set_xlabel("lowest stable gain factor")
        a2.set_xlabel("phase margin (deg)")
        a1.set_title(title, loc="left")
        _legend_outside(a1, ncol=2)
        return _svg(fig)
