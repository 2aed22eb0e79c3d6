"""Dwell: how long the autonomy holds control once engaged, at a ladder of controller periods.

:func:`dwell_ladder` reads the autonomy's hold durations (:func:`hold_durations`) from the shared-mode switch
series of a campaign's trajectories (:func:`case_holds`) at each controller-period factor (plant step cut with
it); :func:`quantiles` summarizes a distribution of them (or of any per-hand-over value).
"""

from __future__ import annotations

import time

import numpy as np

from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim.simulator import Mode, simulate

from .states import HandoverCampaign

__all__ = ["hold_durations", "dwell_ladder", "case_holds", "quantiles"]


def hold_durations(k: np.ndarray, t: np.ndarray) -> tuple[list[float], list[float]]:
    """Durations (s) of the runs of ``k == 0`` in one row's switch series ``k`` at times ``t``: complete
    holds (ended by a hand-back) and censored ones (still engaged at the end)."""
    on = np.asarray(k) == 0.0
    if on.size == 0:
        return [], []
    t = np.asarray(t, dtype=float)
    edge = np.diff(on.astype(np.int8))
    starts = np.flatnonzero(edge == 1) + 1  # first sample of each run
    ends = np.flatnonzero(edge == -1) + 1  # first sample after it
    if on[0]:
        starts = np.concatenate([[0], starts])
    done = (t[ends] - t[starts[:len(ends)]]).tolist()
    cens = [float(t[-1] - t[starts[-1]])] if len(starts) > len(ends) else []
    return done, cens


def dwell_ladder(sc: Scenario, camp: HandoverCampaign, factors) -> list[dict]:
    """Per controller-period factor ``f`` (period ``h/f``, plant step ``dt/f``): the autonomy's hold
    durations over the campaign's trajectories (same inputs), from the switch series at every control
    sample (default engine: compiled where it applies)."""
    rungs = []
    for f in factors:
        done, cens, per_case, t0, engine = [], [], {}, time.perf_counter(), ""
        for _label, prob, horizon in camp.inputs:
            res = case_holds(sc, prob, horizon, f)
            engine = res[0]
            for name, (d, c) in zip(prob.names, res[1]):
                done += d
                cens += c
                per_case[name] = (d, c)
        period = sc.dt / f * sc.control_every
        rungs.append({"factor": int(f), "control_period": period, "dt": sc.dt / f,
                      "engagements": len(done) + len(cens), "holds": done, "censored": cens, "per_case": per_case,
                      "seconds": round(time.perf_counter() - t0, 2), "engine": engine})
    return rungs


def case_holds(sc: Scenario, problem, horizon: float, factor: int) -> tuple[str, list]:
    """The autonomy's hold durations of each row of ``problem`` in shared mode at controller period
    ``h / factor`` (plant step ``dt / factor``): ``(engine, [(complete, censored), ...])``."""
    opts = sc.sim_options(t_final=horizon, dt=sc.dt / factor, keep_series=True, record_every=1)
    res = simulate(problem, Mode.SHARED, opts)
    kser, tt = res.series.k, res.series.t
    return res.engine, [hold_durations(kser[:, i], tt) for i in range(problem.batch)]


def quantiles(values, qs=(0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0)) -> dict | None:
    """``{"min", "q10", ..., "max", "n"}`` of ``values`` (None when empty)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return None
    names = {0.0: "min", 1.0: "max", 0.5: "median"}
    out = {names.get(q, f"q{int(round(q * 100))}"): float(np.quantile(a, q)) for q in qs}
    out["n"] = int(a.size)
    return out
