"""The hand-over figure: the autonomy-only path from each failing hand-over state, drawn over the set.

:func:`handover_figure` only draws what :func:`usv_verify.claims.handover_claims.failing_paths` computed
(the paths of the holds of ``thm3.autonomy-after-handover``); :func:`handover_figure_for` does both for a
scenario and a budget. The result is a figure entry of the report (``id``, ``kind``, ``svg``, ``caption``),
like the scenario figures of :mod:`usv_verify.output.report`.
"""

from __future__ import annotations

import numpy as np

from usv_verify.scenarios.scenario import Scenario

from .figures import (HALF, _equal_aspect, _legend_outside, _style, _subplots, _svg, _xy_region, decimate,
                      series_colours)

__all__ = ["handover_figure", "handover_figure_for"]


def handover_figure(sc: Scenario, doc: dict) -> dict | None:
    """The figure entry for ``doc`` (from ``failing_paths``), or None when no hand-over fails."""
    paths = doc.get("paths") or []
    if not paths:
        return None
    P = sc.polytope
    colours = series_colours([p["label"] for p in paths])
    with _style():
        fig, ax = _subplots(figsize=(HALF * 0.8, 3.8))
        xy = np.concatenate([np.asarray(p["eta"])[:, :2] for p in paths])
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        pad = 0.1 * max(hi - lo) + 0.2
        xlim, ylim = _equal_aspect(ax, (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad))
        _xy_region(ax, P, xlim, ylim)
        for p in paths:
            eta = np.asarray(p["eta"])
            eta = eta[np.all(np.isfinite(eta), axis=1)]
            c = colours[p["label"]]
            i = decimate(eta[:, 0], eta[:, 1])
            o = p["outcome"]
            tail = (f"leaves by {o['depth']:.3g} via {o['exit_face']}" if o["min_margin"] < 0 else o["status"])
            ax.plot(eta[i, 0], eta[i, 1], color=c, lw=1.2, label=f"{p['label']}: {tail}")
            ax.plot(p["handover"][0], p["handover"][1], "o", color=c, ms=4)
            if p.get("reference") is not None:
                ax.plot(p["reference"][0], p["reference"][1], "x", color=c, ms=5)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")  # keeps the limits above
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        rd = doc["reading"]
        ax.set_title(f"{doc['set']}: autonomy only from failing hand-overs ({rd['name']})")
        ax.plot([], [], "s", color="#2e8b57", alpha=0.3, label=f"{P.name or 'P_a'} (x-y section)")
        _legend_outside(ax, where="below", ncol=1)
        svg = _svg(fig)
    label = "the paper's autonomy" if rd.get("name") == "paper" else f"reading {rd['name']} (not the paper's)"
    caption = (f"{doc['set']}, {label}: the vessel's path with the switch held on the autonomy for {doc['hold']:g} s "
               f"from {len(paths)} of the {doc['n_failing']} failing hand-over states (of {doc['n_handover_states']}; "
               f"dots: the hand-over state{', crosses: the target' if any(p.get('reference') is not None for p in paths) else ''}).")
    return {"id": f"{sc.name}-handover-{rd['name']}", "kind": "handover", "svg": svg, "caption": caption}


def handover_figure_for(sc: Scenario, budget, reading=None, max_paths: int = 8) -> dict | None:
    """Compute (through the claims' shared analysis) and draw the figure of ``sc`` under ``reading``."""
    from usv_verify.claims.handover_claims import failing_paths
    from usv_verify.model.handover_readings import PAPER_HANDOVER
    return handover_figure(sc, failing_paths(sc, budget, PAPER_HANDOVER if reading is None else reading, max_paths))
