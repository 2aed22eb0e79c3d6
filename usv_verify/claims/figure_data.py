"""The data of the report's figures: the simulations and analyses they show, decimated for drawing.

Each function here computes (simulates, or runs a claim's own analysis) and returns plain data: the
series a figure draws, already decimated (:func:`decimate`, :func:`step_points`), and the facts its
caption and the page's tables state. Nothing here draws; :mod:`usv_verify.output` draws these records
from the results document (:mod:`usv_verify.claims.session`) alone.

Every control sample is recorded (``record_every=1``), so no switch, dip or spike falls between two
recorded samples; decimation then keeps, per bucket, the first and last sample and every extremum of
each drawn quantity (and the edges of NaN gaps), so the drawn line covers the same range as the full
series in every bucket, and a 0/1 switch signal keeps exactly its change points (lossless for a step
plot). The margin figure marks each run's closest approach as the simulator's summary found it over
every plant step.

Records (``kind``): ``xy`` (x-y paths over the set's x-y section), ``margin`` (signed margins and the
shared run's switch), ``error-ratio`` (autonomy-mode |e|/psi), ``fig56`` (the paper's Fig. 5-6
tracking errors), ``handover`` (autonomy-only paths from failing hand-over states).
"""

from __future__ import annotations

import math
import re

import numpy as np

from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim.simulator import Mode, simulate
from usv_verify.verdicts import Verdict

from .context import RunContext
from .registry import ClaimRun

__all__ = ["BUCKETS", "FIG56_OF", "decimate", "step_points", "scenario_figure_data", "fig56_figure_data",
           "figure_tasks", "handover_figure_data", "handover_figures", "region_data", "anchor"]

#: buckets per drawn line (longer series only): a bucket keeps its first and last sample and the minimum
#: and maximum of each decimated quantity, so a line has at most 4 (a path decimated on x and y: 6) per bucket
BUCKETS = 400
#: the paper's Fig. 5 shows the error of the Fig. 3 (straight-line) runs, Fig. 6 that of the Fig. 4 runs
FIG56_OF = {"Fig. 3": "Fig. 5", "Fig. 4": "Fig. 6"}
#: the log-scale floor the drawn errors and ratios are clipped to (decimation picks extrema of the drawn values)
LOG_FLOOR = 1e-9


# -- decimation ----------------------------------------------------------------------------

def decimate(*ys, buckets: int = BUCKETS) -> np.ndarray:
    """Sorted indices of the samples to draw for the series ``ys`` (each of length N, sharing one x).

    Series of at most ``4 * buckets`` samples are kept whole. Longer ones are
    cut into ``buckets`` consecutive buckets of equal length; each keeps its
    first and last sample and, for every ``y`` in ``ys``, the samples of its
    minimum and maximum (NaN ignored), plus both sides of every change between
    finite and NaN (so gaps stay gaps). Every extremum of every bucket is
    kept: the drawn line covers the same range as the full series in each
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


def _path(xy: np.ndarray) -> dict:
    """An x-y path decimated on x and y together: every bucket keeps the samples of its extreme x and y."""
    xy = np.asarray(xy)
    i = decimate(xy[:, 0], xy[:, 1])
    return {"x": xy[i, 0], "y": xy[i, 1]}


def _curve(t: np.ndarray, y: np.ndarray, key: str, floor: float | None = None) -> dict:
    """A time series decimated on the values drawn (``y`` clipped below at ``floor`` on a log axis)."""
    y = np.asarray(y, dtype=float)
    i = decimate(y if floor is None else np.maximum(y, floor))
    return {"t": np.asarray(t)[i], key: y[i]}


def region_data(polytope) -> dict:
    """The set a figure shades: its name and the rows ``S eta + T <= 0``."""
    return {"name": polytope.name or "P_a", "S": np.asarray(polytope.S), "T": np.asarray(polytope.T)}


def anchor(text: str) -> str:
    """The HTML anchor of a claim id or a figure's name (the page's ``c-<anchor>``, ``fig-<id>``)."""
    return re.sub(r"[^A-Za-z0-9_-]+", "-", text)


# -- the scenario figures and Fig. 5-6 ---------------------------------------------------------------

def _facts(sm, se, i: int) -> dict:
    """What one run of a scenario figure did, from the simulator's summary of that run (and its series)."""
    exit_t = float(sm.first_exit_time[i])
    final = se.eta[-1, i, :2] - se.eta_d[-1, i, :2]
    return {"min_margin": float(sm.min_margin[i]), "t_min_margin": float(sm.t_min_margin[i]),
            "first_exit_time": exit_t if math.isfinite(exit_t) else None, "handovers": int(sm.handovers[i]),
            "autonomy_time": float(sm.autonomy_time[i]), "final_position_error": float(np.hypot(*final))}


def scenario_figure_data(sc: Scenario) -> dict:
    """Human-only, shared and autonomy runs of one scenario over its own horizon (one batched simulation):
    ``{"facts", "figures": [xy, margin, error-ratio]}``; captions and facts come from the same run."""
    T = sc.t_final
    prob = sc.problem(eta0=np.tile(sc.eta0, (3, 1)), V0=np.tile(sc.V0, (3, 1)),
                      names=(f"{sc.name} human", f"{sc.name} shared", f"{sc.name} auto"))
    res = simulate(prob, [Mode.HUMAN, Mode.SHARED, Mode.AUTO], sc.sim_options(t_final=T, record_every=1))
    se, sm, name = res.series, res.summary, sc.name
    facts = {"human": _facts(sm, se, 0), "shared": _facts(sm, se, 1), "horizon": T, "scenario": name,
             "figure": sc.figure, "set": sc.polytope.name or "P_a"}
    k_sw = step_points(se.k[:, 1])
    figs = [{"id": f"{anchor(name)}-xy", "kind": "xy", "data": {
                "region": region_data(sc.polytope), "reference": _path(se.eta_d[:, 0, :2]), "focus": ["shared"],
                "runs": {"human only": _path(se.eta[:, 0, :2]), "shared": _path(se.eta[:, 1, :2])}}},
            {"id": f"{anchor(name)}-margin", "kind": "margin", "data": {
                "runs": {"human only": _curve(se.t, se.margin[:, 0], "margin"),
                         "shared": _curve(se.t, se.margin[:, 1], "margin")},
                "switch": {"t": se.t[k_sw], "k": se.k[k_sw, 1]}}}]
    k = getattr(getattr(sc.controller, "gains", None), "k_eta", None)
    if k is not None:
        ratio = np.abs(se.e_eta[:, 2]) / se.psi_eta[:, 2]
        after = se.t >= getattr(sc.controller, "settling_time", 0.0)
        worst = float(np.nanmax(ratio[after])) if np.any(after) else float("nan")
        figs.append({"id": f"{anchor(name)}-err", "kind": "error-ratio", "data": {
            "k_eta": float(k), "worst_after_T": worst,
            "channels": {lbl: _curve(se.t, ratio[:, i], "ratio", LOG_FLOOR) for i, lbl in enumerate(("x", "y", "phi"))}}})
    return {"facts": facts, "figures": figs}


def fig56_figure_data(sc: Scenario, fig_name: str) -> dict:
    """The paper's Fig. 5 or 6 for one scenario: autonomy-mode position error of FTPPC, classic PPC and no
    PPC (the designs of the ``fig5.*`` claims) over the scenario's horizon."""
    from usv_verify.model.controller import PAPER_DESIGN

    from .closed_loop import NO_PPC_DESIGN, PPC_DESIGN

    T, settle = sc.t_final, PAPER_DESIGN.settling_time
    errors, facts = {}, {}
    for label, design in (("no PPC", NO_PPC_DESIGN), ("classic PPC", PPC_DESIGN), ("FTPPC", PAPER_DESIGN)):
        res = simulate(sc.problem(controller=design), Mode.AUTO, sc.sim_options(record_every=1))
        t, e = res.series.t, res.series.e_eta[:, 0, :2]
        err = np.abs(e).max(axis=1)
        after = t >= settle
        errors[label] = _curve(t, err, "error", LOG_FLOOR)
        facts[label] = {"max_all": float(np.nanmax(err)), "max_after_T": float(np.nanmax(err[after])),
                        "status": res.status[0].value}
    return {"facts": {"figure": fig_name, "scenario": sc.name, "horizon": T, "settle": settle, "runs": facts},
            "figures": [{"id": f"{anchor(fig_name)}-{anchor(sc.name)}", "kind": "fig56", "data": {"runs": errors}}]}


def figure_tasks(scenarios: list[Scenario], paper: bool) -> list[tuple]:
    """(function, *args) for every simulation-backed figure: each scenario's own, and with the paper's
    scenarios the Fig. 5-6 reproduction on the first scenario of Fig. 3 and of Fig. 4. Top-level functions
    of picklable arguments: they run on the claims' process pool."""
    tasks: list[tuple] = [(scenario_figure_data, sc) for sc in scenarios]
    if paper:
        firsts = {}
        for sc in scenarios:
            if sc.figure in FIG56_OF:
                firsts.setdefault(FIG56_OF[sc.figure], sc)
        tasks.extend((fig56_figure_data, sc, fig) for fig, sc in sorted(firsts.items()))
    return tasks


# -- the hand-over figure ----------------------------------------------------------------------------

def handover_figure_data(sc: Scenario, run, reading=None, max_paths: int = 8) -> dict | None:
    """The autonomy-only paths from the failing hand-over states of ``sc`` under ``reading`` (default: the
    paper's), computed by the claims' shared analysis
    (:func:`usv_verify.claims.handover_claims.failing_paths`), as a figure record; None when none fails."""
    from usv_verify.model.handover_readings import PAPER_HANDOVER

    from .handover_claims import failing_paths
    doc = failing_paths(sc, run, PAPER_HANDOVER if reading is None else reading, max_paths)
    if not doc.get("paths"):
        return None
    paths = []
    for p in doc["paths"]:
        eta = np.asarray(p["eta"], dtype=float)
        eta = eta[np.all(np.isfinite(eta), axis=1)]
        paths.append({"label": p["label"], **_path(eta[:, :2]), "handover": np.asarray(p["handover"])[:2],
                      "reference": None if p.get("reference") is None else np.asarray(p["reference"])[:2],
                      "outcome": p["outcome"]})
    rd = doc["reading"]
    return {"id": f"{sc.name}-handover-{rd['name']}", "kind": "handover", "data": {
        "region": region_data(sc.polytope), "set": doc["set"], "reading": rd, "hold": doc["hold"],
        "n_failing": doc["n_failing"], "n_handover_states": doc["n_handover_states"], "paths": paths}}


def handover_figures(runs: list[ClaimRun], scenarios, ctx: RunContext) -> list[dict]:
    """The hand-over figure record of every scenario whose ``thm3.autonomy-after-handover`` claim came out
    falsified in this run. The paths are recomputed by the claim's own deterministic analysis at the same
    budget (the claims may have run in other processes), so the figure shows the states the claim's verdict
    rests on."""
    failed = {r.claim.tag("set") for r in runs
              if r.claim.family == "thm3.autonomy-after-handover" and r.result.verdict is Verdict.FALSIFIED}
    out = []
    for sc in scenarios:
        if {sc.polytope.name, sc.name} & failed:
            fig = handover_figure_data(sc, ctx)
            if fig is not None:
                out.append(fig)
    return out
