"""The hand-over figure: the autonomy-only path from each failing hand-over state, drawn over the set.

:func:`handover_figure` draws a ``handover`` figure record of a results document (its data computed by
:func:`usv_verify.claims.figure_data.handover_figure_data` from the claims' shared analysis: the paths of
the holds of ``thm3.autonomy-after-handover``, already decimated) into a drawn figure (``id``, ``kind``,
``svg``, ``caption``), like the other figures of :mod:`usv_verify.output.report_figures`.
"""

from __future__ import annotations

import numpy as np

from .figures import HALF, _equal_aspect, _legend_outside, _style, _subplots, _svg, _xy_region, series_colours
from .formatting import num

__all__ = ["handover_figure"]


def handover_figure(record: dict) -> dict | None:
    """The drawn figure of a ``handover`` record (``{"id", "kind", "data"}``), or None when it has no path."""
    doc = record["data"]
    paths = doc.get("paths") or []
    if not paths:
        return None
    region = doc["region"]
    colours = series_colours([p["label"] for p in paths])
    with _style():
        fig, ax = _subplots(figsize=(HALF * 0.8, 3.8))
        xy = np.concatenate([np.column_stack([np.asarray(p["x"], dtype=float), np.asarray(p["y"], dtype=float)])
                             for p in paths])
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        pad = 0.1 * max(hi - lo) + 0.2
        xlim, ylim = _equal_aspect(ax, (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad))
        _xy_region(ax, region, xlim, ylim)
        for p in paths:
            c = colours[p["label"]]
            o = p["outcome"]
            tail = (f"leaves by {num(o['depth']):.3g} via {o['exit_face']}" if num(o["min_margin"]) < 0 else o["status"])
            ax.plot(np.asarray(p["x"], dtype=float), np.asarray(p["y"], dtype=float), color=c, lw=1.2,
                    label=f"{p['label']}: {tail}")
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
        ax.plot([], [], "s", color="#2e8b57", alpha=0.3, label=f"{region['name'] or 'P_a'} (x-y section)")
        _legend_outside(ax, where="below", ncol=1)
        svg = _svg(fig)
    label = "the paper's autonomy" if rd.get("name") == "paper" else f"reading {rd['name']} (not the paper's)"
    caption = (f"{doc['set']}, {label}: the vessel's path with the switch held on the autonomy for {doc['hold']:g} s "
               f"from {len(paths)} of the {doc['n_failing']} failing hand-over states (of {doc['n_handover_states']}; "
               f"dots: the hand-over state{', crosses: the target' if any(p.get('reference') is not None for p in paths) else ''}).")
    return {"id": record["id"], "kind": "handover", "svg": svg, "caption": caption}
