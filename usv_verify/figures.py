"""Figures for the safety report, as self-contained inline SVG strings.

Computing lives elsewhere: every function here only reads result objects
(simulation series, claim evidence) and draws. Output is deterministic
(fixed SVG hash salt, no date metadata), so two runs give identical figures.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .constraints import Polytope  # noqa: E402

__all__ = ["trajectory_xy", "error_vs_envelope", "switch_signal", "margin_over_time", "closest_approach_hist",
           "bar_chart", "bode_plot"]

_RC = {"svg.hashsalt": "usv-verify", "svg.fonttype": "none", "font.size": 9, "axes.grid": True,
       "grid.alpha": 0.3, "figure.dpi": 100}
HUMAN, SHARED, AUTO, ENV = "#c0392b", "#1f5fa8", "#2e8b57", "#7f7f7f"


def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]  # drop the XML prolog and DOCTYPE: inline in HTML


def _xy_region(ax, P: Polytope, xlim, ylim):
    """Shade the x-y section of P_a (rows that do not involve the heading)."""
    rows = np.flatnonzero(np.abs(P.S[:, 2]) < 1e-12)
    xs = np.linspace(*xlim, 300)
    ys = np.linspace(*ylim, 300)
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X, Y, np.zeros_like(X)], axis=-1).reshape(-1, 3)
    vals = (pts @ P.S[rows].T + P.T[rows]) / P.row_norms[rows]
    inside = (vals.max(axis=1) <= 0).reshape(X.shape)
    ax.contourf(X, Y, inside.astype(float), levels=[0.5, 1.5], colors=["#2e8b57"], alpha=0.12)
    ax.contour(X, Y, inside.astype(float), levels=[0.5], colors=["#2e8b57"], linewidths=1.2)


def trajectory_xy(P: Polytope, title: str, runs: dict[str, tuple[np.ndarray, str]],
                  reference: np.ndarray | None = None) -> str:
    """x-y paths (``runs``: label -> (eta (N, 3), colour)) over the x-y section of P_a."""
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
            ax.plot(reference[:, 0], reference[:, 1], ":", color="k", lw=1, label="reference")
        for label, (eta, colour) in runs.items():
            eta = np.asarray(eta)
            ax.plot(eta[:, 0], eta[:, 1], color=colour, lw=1.4, label=label)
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
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(1, 3, figsize=(9.0, 2.8), sharey=True)
        bound = (2 / np.pi) * np.arctan(k)
        for i, ax in enumerate(axes):
            ax.semilogy(t, np.maximum(np.abs(e[:, i]), 1e-9), color=AUTO, lw=1.1, label="|e|")
            ax.semilogy(t, psi[:, i], color=ENV, lw=1.1, label="psi (envelope)")
            ax.semilogy(t, bound * psi[:, i], "--", color=ENV, lw=0.9, label=f"barrier bound {bound:.3g} psi")
            ax.set_title(labels[i])
            ax.set_xlabel("t (s)")
        axes[0].legend(fontsize=7, loc="lower left")
        fig.suptitle(title, fontsize=9, y=1.06)
        return _svg(fig)


def switch_signal(t: np.ndarray, k: np.ndarray, title: str) -> str:
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 1.8))
        ax.step(t, k, where="post", color=SHARED, lw=1.0)
        ax.set_ylim(-0.1, 1.1)
        ax.set_yticks([0, 1], ["autonomy (0)", "human (1)"])
        ax.set_xlabel("t (s)")
        ax.set_title(title)
        return _svg(fig)


def margin_over_time(series: dict[str, tuple[np.ndarray, np.ndarray, str]], title: str) -> str:
    """Signed margin to P_a over time (label -> (t, margin, colour)); 0 is the boundary."""
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.0, 2.4))
        for label, (t, m, colour) in series.items():
            ax.plot(t, m, color=colour, lw=1.1, label=label)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("margin (m/rad)")
        ax.set_title(title)
        ax.legend(fontsize=7)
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
        for label, (mag, ph) in curves.items():
            a1.semilogx(w, 20 * np.log10(np.maximum(mag, 1e-300)), lw=1.1, label=label)
            a2.semilogx(w, ph, lw=1.1, label=label)
        a1.axhline(0.0, color="k", lw=0.7)
        a2.axhline(-180.0, color="k", lw=0.7)
        a1.set_ylabel("|L| (dB)")
        a2.set_ylabel("phase (deg)")
        a2.set_xlabel("frequency (rad/s)")
        a1.legend(fontsize=7)
        a1.set_title(title)
        return _svg(fig)
