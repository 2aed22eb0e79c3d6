"""The report's figures, drawn from a results document: each figure record's data and the claims' evidence.

:func:`simulation_figures` draws the ``figures.simulations`` blocks of a document (per scenario its x-y
paths, margins and switch, and autonomy error over the envelope; the paper's Fig. 5-6), with captions from
the same block's facts; :func:`claim_figures` draws what the claims' evidence holds (closest approaches,
margins, the distribution of the adversarial trajectories' closest approaches) and the ``figures.handover``
records. A drawn figure is ``{"id", "kind", "svg", "caption"}`` (``full``: spans the row).
"""

from __future__ import annotations

import numpy as np

from . import figures
from .formatting import fmt_length, num
from .handover_figures import handover_figure

__all__ = ["FIG56_STATED", "simulation_figures", "claim_figures", "run_words"]

#: what the paper's section IV states for Fig. 5 and 6: controller -> (bound (m), "<" or ">", measured on)
FIG56_STATED = {"Fig. 5": {"no PPC": (0.025, ">"), "classic PPC": (0.015, "<"), "FTPPC": (0.001, "<")},
                "Fig. 6": {"no PPC": (0.025, ">"), "classic PPC": (0.018, "<"), "FTPPC": (0.001, "<")}}
#: the paper's colours: black no PPC, blue PPC, yellow FTPPC
_FIG56_COLOURS = {"no PPC": "#000000", "classic PPC": "#1f5fa8", "FTPPC": "#d4a000"}
_RUN_COLOURS = {"human only": figures.HUMAN, "shared": figures.SHARED}


def _arr(x) -> np.ndarray:
    """A float array from a document's list (``"nan"``/``"inf"`` strings read as the numbers they encode)."""
    return np.asarray(x, dtype=float)


def _tag(claim: dict, key: str) -> str | None:
    vals = [t.partition(":")[2] for t in claim.get("tags", ()) if t.partition(":")[0] == key]
    return vals[0] if vals else None


def run_words(label: str, f: dict, set_name: str) -> str:
    """One run of a scenario figure in words: where it leaves the set (or that it stays), its closest approach."""
    exit_txt = (f"leaves {set_name} at t = {num(f['first_exit_time']):.3g} s" if f["first_exit_time"] is not None
                else f"stays in {set_name}")
    return f"{label} {exit_txt}, closest approach {fmt_length(f['min_margin'])} at t = {num(f['t_min_margin']):.4g} s"


# -- the simulations' figures ---------------------------------------------------------------------

def _xy(fig: dict, facts: dict) -> dict:
    d, name, T, s = fig["data"], facts["scenario"], facts["horizon"], facts["set"]
    runs = {lbl: (np.column_stack([_arr(p["x"]), _arr(p["y"])]), _RUN_COLOURS.get(lbl, figures.AUTO))
            for lbl, p in d["runs"].items()}
    ref = d.get("reference")
    svg = figures.trajectory_xy(d["region"], f"{name}: x-y paths over {T:g} s", runs,
                                reference=None if ref is None else np.column_stack([_arr(ref["x"]), _arr(ref["y"])]),
                                focus=tuple(d.get("focus") or runs))
    caption = (f"{run_words('human only', facts['human'], s)}; {run_words('shared', facts['shared'], s)}. "
               f"{s}'s x-y section shaded; the view follows the shared run (the human-only path leaves it).")
    return {"svg": svg, "caption": caption}


def _margin(fig: dict, facts: dict) -> dict:
    d, name, s, sh = fig["data"], facts["scenario"], facts["set"], facts["shared"]
    series = {lbl: (_arr(c["t"]), _arr(c["margin"]), _RUN_COLOURS.get(lbl, figures.AUTO)) for lbl, c in d["runs"].items()}
    minima = {lbl: (num(facts[key]["t_min_margin"]), num(facts[key]["min_margin"]))
              for lbl, key in (("human only", "human"), ("shared", "shared")) if lbl in series}
    svg = figures.margin_and_switch(series, (_arr(d["switch"]["t"]), _arr(d["switch"]["k"])),
                                    f"{name}: signed margin to {s} and the switch", minima=minima)
    caption = (f"signed margin (negative: outside); shared mode switches {sh['handovers']} times "
               f"and spends {num(sh['autonomy_time']):.3g} s in autonomy.")
    return {"svg": svg, "caption": caption}


def _error_ratio(fig: dict, facts: dict) -> dict:
    d, k = fig["data"], num(fig["data"]["k_eta"])
    svg = figures.error_ratio({lbl: (_arr(c["t"]), _arr(c["ratio"])) for lbl, c in d["channels"].items()}, k,
                              f"{facts['scenario']}: |e| / psi in autonomy mode")
    caption = (f"autonomy-mode error over its envelope; largest |e|/psi after T: {num(d['worst_after_T']):.3g} "
               f"against the barrier's guarantee {(2 / np.pi) * np.arctan(k):.3g}.")
    return {"svg": svg, "caption": caption}


def _fig56(fig: dict, facts: dict) -> dict:
    name, sc = facts["figure"], facts["scenario"]
    errors = {lbl: (_arr(c["t"]), _arr(c["error"]), _FIG56_COLOURS.get(lbl, figures.AUTO))
              for lbl, c in fig["data"]["runs"].items()}
    bounds = {f"{lbl}: paper {op} {b:g} m": (b, _FIG56_COLOURS[lbl]) for lbl, (b, op) in FIG56_STATED.get(name, {}).items()}
    svg = figures.tracking_error_strategies(errors, bounds, num(facts["settle"]), f"{name} ({sc}): tracking error")
    caption = (f"{name} reproduced on {sc}, autonomy mode, {facts['horizon']:g} s (the scenario's horizon): max |e| "
               + "; ".join(f"{lbl} {fmt_length(f['max_all'])} over the run, {fmt_length(f['max_after_T'])} after T"
                           for lbl, f in facts["runs"].items()) + ".")
    return {"svg": svg, "caption": caption}


_DRAW = {"xy": _xy, "margin": _margin, "error-ratio": _error_ratio, "fig56": _fig56}


def simulation_figures(doc: dict) -> list[dict]:
    """Each ``figures.simulations`` block of ``doc`` with its figures drawn: ``{"facts", "figures"}``; a scenario
    block's captions start with the scenario and its horizon."""
    out = []
    for block in doc["figures"]["simulations"]:
        facts = block["facts"]
        head = "" if "runs" in facts else f"{facts['scenario']}, {facts['horizon']:g} s (the scenario's horizon): "
        drawn = []
        for fig in block["figures"]:
            d = _DRAW[fig["kind"]](fig, facts)
            drawn.append({"id": fig["id"], "kind": fig["kind"], "svg": d["svg"], "caption": head + d["caption"]})
        out.append({"facts": facts, "figures": drawn})
    return out


# -- the claims' figures ----------------------------------------------------------------------------

def _closest_approach_figure(claims: list[dict]) -> dict | None:
    rows: dict[str, list] = {}
    for c in claims:
        ev, tags = c["evidence"], c.get("tags", ())
        if "study:invariance" in tags and "smallest_margin" in ev and "study:robustness" not in tags:
            label = str(ev.get("scenario") or _tag(c, "set") or c["id"])
            variant = _tag(c, "reading") or c["id"]
            rows.setdefault(label, []).append((variant, num(ev["smallest_margin"]), num(ev.get("inter_step_slack")),
                                               c["verdict"] != "falsified"))
    if not rows:
        return None
    return {"id": "closest-approach", "kind": "campaign", "caption": (
        "Closest approach to the boundary of P_a found by each invariance campaign, per scenario and reading "
        "(one colour per reading); the grey bar is +- the inter-step slack dt max|V|: a closest approach inside "
        "it cannot exclude an exit between plant steps (verdict inconclusive)."),
        "svg": figures.closest_approach_dots(rows, "closest approach per scenario and reading")}


def _margins_figure(claims: list[dict]) -> dict | None:
    by_id = {c["id"]: c["evidence"] for c in claims}
    cont = (by_id.get("margins.settled") or {}).get("continuous") or {}
    chans = [c for c in cont.get("channels", []) if isinstance(c, dict) and "phase_margin_deg" in c]
    if not chans:
        return None
    names = [c["channel"] for c in chans]
    loops = {"continuous": ([num(c.get("gain_margin_low")) for c in chans],
                            [num(c.get("phase_margin_deg")) for c in chans])}
    for s in (by_id.get("margins.sampled") or {}).get("sampled", []) or []:
        ch = ((s.get("margins") or {}).get("channels") or {}) if isinstance(s, dict) else {}
        if all(n in ch for n in names):
            loops[f"sampled {num(s.get('h_ms')):g} ms"] = ([num(ch[n].get("gain_margin_low")) for n in names],
                                                           [num(ch[n].get("phase_margin_deg")) for n in names])
    targets = (by_id.get("margins.settled") or {}).get("targets") or {}
    low = (targets.get("gain_factor_range") or [None])[0]
    return {"id": "margins", "kind": "campaign", "caption": (
        "Loop-at-a-time margins at the plant input (margins.settled, margins.sampled): the factor the loop gain "
        "may fall to before instability, and the phase margin, against the engineering targets (dashed)."),
        "svg": figures.margins_chart(names, loops, "margins of the settled loop", gain_target=low,
                                     phase_target=targets.get("phase_margin_deg"))}


def _histogram_figure(claims: list[dict]) -> dict | None:
    samples: dict[str, dict[str, list]] = {}
    for c in claims:
        ms = c["evidence"].get("margins_sample")
        if ms and "reading:human-only" not in c.get("tags", ()):
            samples.setdefault(_tag(c, "set") or "-", {})[_tag(c, "reading") or c["id"]] = [num(x) for x in ms]
    if not samples:
        return None
    return {"id": "closest-approach-hist", "kind": "campaign", "full": True, "caption": (
        "Distribution of the closest approach of every adversarial trajectory, one panel per set, one colour "
        "per reading."), "svg": figures.closest_approach_hist(samples, "closest approach of every trajectory")}


def claim_figures(doc: dict) -> list[dict]:
    """The figures of the claims' evidence (closest approaches, margins, the trajectories' distribution) and
    the hand-over figures of ``doc``, drawn."""
    claims = doc["claims"]
    out = [f for f in (_closest_approach_figure(claims), _margins_figure(claims), _histogram_figure(claims))
           if f is not None]
    for record in doc["figures"]["handover"]:
        fig = handover_figure(record)
        if fig is not None:
            out.append({"full": True, **fig})
    return out
