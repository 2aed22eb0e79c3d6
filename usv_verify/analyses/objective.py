"""The falsifier's objective: the robustness of points of an adversary family's box, batched.

The *model* is the shared closed loop of a scenario under a :class:`~usv_verify.scenarios.reading.Variant`;
the *input space* is an adversary family's unit box (:mod:`usv_verify.analyses.adversaries`); the
*specification* is "the vessel stays in P_a and the closed loop stays defined", with robustness
(:class:`Objective`) the minimum over time of the signed margin to P_a (m or rad, positive inside;
exact, every plant step, from the simulator's summary), and the margin clipped to ``[-2, -1]`` when
the closed loop breaks (status other than ``ok``: precondition failed, barrier breached, diverged;
:func:`robustness`: a broken loop is worse than any exit within 1 m, and a search is not rewarded
for the size of the blow-up after a breach). A custom per-trajectory robustness (an STL
requirement's) may replace it (``trace_robustness``).

A point whose initial state is not admissible (outside P_a or R_s) is repaired before it is simulated
(:func:`usv_verify.analyses.adversaries.repair`: its initial-state coordinates shrunk towards the
centre); a point that cannot be repaired gets robustness :data:`PENALTY` and is *not* simulated nor
counted against a budget. The search that minimises it is :mod:`usv_verify.analyses.multiscale`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from usv_verify.analyses.adversaries import Family, family_from_json, repair
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import Scenario
from usv_verify.sim.simulator import Status, simulate

__all__ = ["PENALTY", "EXTREMAL_P", "CMA_BOUND", "robustness", "extremal_points", "row_text", "StopReason",
           "Evaluation", "Objective", "replay_case", "trace_chunk"]

#: robustness of a point that cannot be repaired into an admissible initial state (not simulated)
PENALTY = 10.0
#: probability that a coordinate of an extremal point is at a bound (:func:`extremal_points`)
EXTREMAL_P = 0.9
#: CMA-ES searches ``[-CMA_BOUND, CMA_BOUND]^D`` and the objective clips to the unit box, so that a
#: positive share of its samples lies exactly on the bounds (bang-bang levers)
CMA_BOUND = 1.25
#: rows per simulation under a custom ``trace_robustness`` objective (its series at every control sample),
#: fewer on long horizons so that a chunk's series stay within TRACE_MEMORY bytes (about 40 doubles a sample)
TRACE_CHUNK = 16
TRACE_MEMORY = 64e6


def trace_chunk(horizon: float, period: float) -> int:
    """Rows per simulation of a ``trace_robustness`` objective on ``horizon`` s sampled every ``period`` s."""
    samples = horizon / period + 1.0
    return max(1, min(TRACE_CHUNK, int(TRACE_MEMORY / (samples * 40 * 8))))


def robustness(min_margin, broken):
    """The robustness of runs from their smallest margin to P_a (m, negative outside) and whether their
    closed loop broke (status other than ``ok``): the margin, or for a broken loop the margin clipped
    to ``[-2, -1]``."""
    m = np.asarray(min_margin, dtype=float)
    return np.where(np.asarray(broken, dtype=bool), np.clip(np.nan_to_num(m, nan=-2.0), -2.0, -1.0), m)


def extremal_points(rng: np.random.Generator, n: int, D: int, p: float = EXTREMAL_P) -> np.ndarray:
    """Points whose coordinates are -1 or +1 with probability ``p`` (each half), uniform otherwise."""
    u = rng.uniform(-1.0, 1.0, (n, D))
    r = rng.uniform(size=(n, D))
    u[r < p / 2] = -1.0
    u[(r >= p / 2) & (r < p)] = 1.0
    return u


def row_text(sc: Scenario, j: int) -> str:
    """Constraint row ``j`` of ``sc``'s set as text (``+1 x -1 <= 0``)."""
    s, t = sc.polytope.S[j], sc.polytope.T[j]
    terms = " ".join(f"{c:+g} {n}" for c, n in zip(s, ("x", "y", "phi")) if c != 0)
    return f"{terms} {t:+g} <= 0"


class StopReason(str, enum.Enum):
    """Why a search stopped."""

    FOUND = "counterexample-found"
    BUDGET = "budget-spent"
    TIME = "time-limit"
    EXHAUSTED = "methods-exhausted"  # the search ended before its budget


@dataclass(frozen=True)
class Evaluation:
    """Outcome of one batch: repaired points ``x`` (B, D), ``simulated`` (B,) bool, robustness (B,), the
    smallest margin and its time, status and message per row, and the switch's *stress* (B,):
    handovers plus seconds of autonomy (0 where not simulated)."""

    x: np.ndarray
    simulated: np.ndarray
    robustness: np.ndarray
    min_margin: np.ndarray
    t_min: np.ndarray
    status: tuple[Status | None, ...]
    messages: tuple[str, ...]
    stress: np.ndarray

    def prefix(self, n: int) -> "Evaluation":
        """The first ``n`` rows."""
        return Evaluation(x=self.x[:n], simulated=self.simulated[:n], robustness=self.robustness[:n],
                          min_margin=self.min_margin[:n], t_min=self.t_min[:n], status=self.status[:n],
                          messages=self.messages[:n], stress=self.stress[:n])


@dataclass(frozen=True, kw_only=True)
class Objective:
    """The robustness of points of ``family``'s box for ``sc`` under ``variant`` (see the module docstring).

    ``trace_robustness`` (optional): a custom per-trajectory objective ``f(res) -> (B,)`` of a
    :class:`~usv_verify.sim.types.SimResult` simulated with the series at every controller sample (an
    STL requirement's robustness, :mod:`usv_verify.analyses.stl`); it replaces the margin robustness and
    must be finite. Batches are then simulated in chunks of at most :data:`TRACE_CHUNK` rows
    (:func:`trace_chunk`) to bound the series' memory.
    """

    sc: Scenario
    family: Family
    variant: Variant = field(default_factory=Variant)
    trace_robustness: Callable[[Any], np.ndarray] | None = None

    def __call__(self, x) -> Evaluation:
        sc = self.variant.scenario(self.sc)
        xr, ok = repair(self.family, sc, x)
        B = xr.shape[0]
        rob = np.full(B, PENALTY)
        mm = np.full(B, np.nan)
        tmin = np.full(B, np.nan)
        status: list = [None] * B
        msgs = [""] * B
        stress = np.zeros(B)
        idx = np.flatnonzero(ok)
        if idx.size:
            r, m_, t_, st, ms, sx = self._simulate(sc, xr[idx])
            rob[idx], mm[idx], tmin[idx], stress[idx] = r, m_, t_, sx
            for k, i in enumerate(idx):
                status[i], msgs[i] = st[k], ms[k]
        return Evaluation(x=xr, simulated=ok, robustness=rob, min_margin=mm, t_min=tmin,
                          status=tuple(status), messages=tuple(msgs), stress=stress)

    def _simulate(self, sc, x):
        rows = trace_chunk(self.family.horizon, self.variant.dt * self.variant.control_every)
        if self.trace_robustness is not None and x.shape[0] > rows:
            parts = [self._simulate(sc, x[i:i + rows]) for i in range(0, x.shape[0], rows)]
            return tuple(sum((tuple(p[k]) for p in parts), ()) if k in (3, 4) else
                         np.concatenate([p[k] for p in parts]) for k in range(6))
        cases = self.family.decode(sc, x)
        B = cases.batch
        problem = sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick,
                             names=tuple(f"{sc.name}#{i}" for i in range(B)))
        opts = self.variant.options(self.family.horizon)
        custom = self.trace_robustness is not None
        opts = replace(opts, keep_series=custom, record_every=1)  # the variant's faults and engine kept
        res = simulate(problem, [self.variant.mode] * B, opts)
        s = res.summary
        rob = robustness(s.min_margin, [st is not Status.OK for st in res.status])
        if custom:
            rob = np.asarray(self.trace_robustness(res), dtype=float).reshape(B)
        stress = s.handovers.astype(float) + s.autonomy_time
        return rob, s.min_margin, s.t_min_margin, res.status, res.messages, stress


def replay_case(sc: Scenario, variant: Variant | None, case: dict[str, Any]) -> Evaluation:
    """Re-simulate a witness case (``{"family": ..., "x": ...}``) from its family and unit point."""
    family = family_from_json(case["family"])
    objective = Objective(sc=sc, family=family, variant=variant if variant is not None else Variant())
    return objective(np.asarray(case["x"], dtype=float)[None])
