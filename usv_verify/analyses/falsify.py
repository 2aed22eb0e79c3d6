"""Falsification of forward invariance (Theorem 3.1): model + specification + optimizers, batched.

The *model* is the shared closed loop of a scenario under a :class:`~usv_verify.scenarios.reading.Variant`;
the *input space* is an adversary family's unit box (:mod:`usv_verify.analyses.adversaries`); the
*specification* is "the vessel stays in P_a and the closed loop stays defined", with robustness
(:class:`Objective`)

* overall: the minimum over time of the signed margin to P_a (m or rad, positive inside; exact,
  every plant step, from the simulator's summary), and the margin clipped to ``[-2, -1]`` when the
  closed loop breaks (:func:`robustness`: a broken loop is worse than any exit within 1 m, and a
  search is not rewarded for the size of the blow-up after a breach)
  (status other than ``ok``: precondition failed, barrier breached, diverged);
* per face (constraint row ``j``): the minimum over time of that row's margin, from the series
  recorded every ``record_dt`` (default 25 ms); the face on which the overall minimum lies gets the
  exact overall value, so the minimum over faces is the overall robustness exactly, and the other
  faces' values are upper bounds sampled every ``record_dt`` (error at most ``record_dt * max|V|``).

A point whose initial state is not admissible (outside P_a or R_s) is repaired before it is simulated
(:func:`usv_verify.analyses.adversaries.repair`: its initial-state coordinates shrunk towards the
centre); a point that cannot be repaired gets robustness :data:`PENALTY` and is *not* simulated nor
counted against the budget.

*Optimizers*, all batched (one :func:`usv_verify.sim.simulator.simulate` call per population):

* ``uniform``: uniform random points of the box;
* ``cma-es``: a face bandit over IPOP-CMA-ES instances. Each constraint row is an arm with its own
  CMA-ES (``cma`` package, ask/tell with its population as one batch) minimising that face's
  robustness; a UCB1 rule picks the arm to advance by one generation, the arm's value being the best
  (smallest) robustness of that face found by *any* simulation so far, normalised over the arms. An
  instance restarts when ``cma`` says it has converged or stagnated, from a fresh uniform point with
  its population doubled (IPOP). The first instance of each face starts from the best point seen
  for that face (the initial design includes one push straight at each face:
  ``family.face_seeds``);
* ``annealing``: scipy's ``dual_annealing`` (sequential) run as ``n_chains`` independent annealers in
  lock-step: each annealer runs in its own thread and blocks in its objective; when every live
  annealer waits, their points are simulated as one batch and released. The chains' seeds come from
  the search seed, so the result is deterministic;
* ``local``: batched finite-difference descent on the overall robustness from the best case: central
  differences along ``k`` random orthonormal directions (``2k`` simulations, one batch), then a line
  search of 8 step lengths (one batch); the difference step halves when no step improves.

:func:`falsify` runs the methods in turn on one exact budget of simulations, stops at the first
counterexample (unless told not to), when the budget is spent or at a time limit, and returns a
:class:`FalsificationReport`.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from usv_verify.analyses.adversaries import Family, family_from_json, repair
from usv_verify.scenarios.reading import Variant
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.scenarios.shipped import Scenario
from usv_verify.sim.simulator import SimOptions, Status, simulate

__all__ = [
    "PENALTY",
    "robustness",
    "extremal_points",
    "row_text",
    "METHODS",
    "DEFAULT_METHODS",
    "StopReason",
    "Evaluation",
    "Objective",
    "FalsificationReport",
    "falsify",
    "replay_case",
]

#: robustness of a point that cannot be repaired into an admissible initial state (not simulated)
PENALTY = 10.0
#: the optimizers :func:`falsify` knows
METHODS = ("uniform", "cma-es", "annealing", "local")
#: the default portfolio: an initial design, the face bandit, then local refinement
DEFAULT_METHODS = ("uniform", "cma-es", "local")
#: probability that a coordinate of an extremal point is at a bound (see :func:`falsify`)
EXTREMAL_P = 0.9
#: CMA-ES searches ``[-CMA_BOUND, CMA_BOUND]^D`` and the objective clips to the unit box, so that a
#: positive share of its samples lies exactly on the bounds (bang-bang levers)
CMA_BOUND = 1.25
#: discount of the face bandit's statistics per pull (recent progress counts, old progress fades)
GAMMA = 0.95
#: generations without a pay after which a face's CMA-ES instance restarts (IPOP: population doubled)
PATIENCE = 10
#: rows per simulation under a custom ``trace_robustness`` objective (its series at every control sample),
#: fewer on long horizons so that a chunk's series stay within TRACE_MEMORY bytes (about 40 doubles a sample)
TRACE_CHUNK = 16
TRACE_MEMORY = 64e6


def trace_chunk(horizon: float, period: float) -> int:
    """Rows per simulation of a ``trace_robustness`` objective on ``horizon`` s sampled every ``period`` s."""
    samples = horizon / period + 1.0
    return max(1, min(TRACE_CHUNK, int(TRACE_MEMORY / (samples * 40 * 8))))
#: share of the budget of each method when run with others (the last method gets what is left)
_SHARES = {"uniform": 0.1, "cma-es": 1.0, "annealing": 1.0, "local": 0.15}


def robustness(min_margin, broken):
    """The robustness of runs from their smallest margin to P_a (m, negative outside) and whether their
    closed loop broke (status other than ``ok``): the margin, or for a broken loop the margin clipped
    to ``[-2, -1]``."""
    m = np.asarray(min_margin, dtype=float)
    return np.where(np.asarray(broken, dtype=bool), np.clip(np.nan_to_num(m, nan=-2.0), -2.0, -1.0), m)


class StopReason(str, enum.Enum):
    """Why a search stopped."""

    FOUND = "counterexample-found"
    BUDGET = "budget-spent"
    TIME = "time-limit"
    EXHAUSTED = "methods-exhausted"  # every method ended before the budget (e.g. stop_at_first=False never)


@dataclass(frozen=True)
class Evaluation:
    """Outcome of one batch: repaired points ``x`` (B, D), ``simulated`` (B,) bool, overall robustness
    (B,), per-face robustness (B, m) (NaN where not computed), status per row, and the switch's
    *stress* (B,): handovers plus seconds of autonomy (0 where not simulated)."""

    x: np.ndarray
    simulated: np.ndarray
    robustness: np.ndarray
    faces: np.ndarray
    min_margin: np.ndarray
    t_min: np.ndarray
    status: tuple[Status | None, ...]
    messages: tuple[str, ...]
    stress: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Objective:
    """The robustness of points of ``family``'s box for ``sc`` under ``variant`` (see the module docstring).

    ``per_face``: also compute per-face robustness (series recorded every ``record_dt`` s, about 30 %
    slower); otherwise ``faces`` is NaN.

    ``trace_robustness`` (optional): a custom per-trajectory objective ``f(res) -> (B,)`` of a
    :class:`~usv_verify.sim.types.SimResult` simulated with the series at every controller sample (an
    STL requirement's robustness, :mod:`usv_verify.analyses.stl`); it replaces the margin robustness,
    must be finite, and needs ``per_face=False``. Batches are then simulated in chunks of at most
    :data:`TRACE_CHUNK` rows (:func:`trace_chunk`) to bound the series' memory.
    """

    sc: Scenario
    family: Family
    variant: Variant = field(default_factory=Variant)
    per_face: bool = True
    record_dt: float = 0.025
    trace_robustness: Callable[[Any], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if not self.record_dt > 0:
            raise InvalidParameter("record_dt", self.record_dt, "must be > 0 (s)")
        if self.trace_robustness is not None and self.per_face:
            raise InvalidParameter("per_face", True, "must be False with a trace_robustness objective")

    @property
    def n_faces(self) -> int:
        return self.variant.scenario(self.sc).polytope.m

    def __call__(self, x) -> Evaluation:
        sc = self.variant.scenario(self.sc)
        xr, ok = repair(self.family, sc, x)
        B, m = xr.shape[0], sc.polytope.m
        rob = np.full(B, PENALTY)
        faces = np.full((B, m), np.nan)
        mm = np.full(B, np.nan)
        tmin = np.full(B, np.nan)
        status: list = [None] * B
        msgs = [""] * B
        stress = np.zeros(B)
        idx = np.flatnonzero(ok)
        if idx.size:
            r, f, m_, t_, st, ms, sx = self._simulate(sc, xr[idx])
            rob[idx], faces[idx], mm[idx], tmin[idx], stress[idx] = r, f, m_, t_, sx
            for k, i in enumerate(idx):
                status[i], msgs[i] = st[k], ms[k]
        return Evaluation(x=xr, simulated=ok, robustness=rob, faces=faces, min_margin=mm, t_min=tmin,
                          status=tuple(status), messages=tuple(msgs), stress=stress)

    def _simulate(self, sc, x):
        rows = trace_chunk(self.family.horizon, self.variant.dt * self.variant.control_every)
        if self.trace_robustness is not None and x.shape[0] > rows:
            parts = [self._simulate(sc, x[i:i + rows]) for i in range(0, x.shape[0], rows)]
            return tuple(sum((tuple(p[k]) for p in parts), ()) if k in (4, 5) else
                         np.concatenate([p[k] for p in parts]) for k in range(7))
        cases = self.family.decode(sc, x)
        B = cases.batch
        problem = sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick,
                             names=tuple(f"{sc.name}#{i}" for i in range(B)))
        opts = self.variant.options(self.family.horizon)
        every = max(1, int(round(self.record_dt / opts.control_period)))
        custom = self.trace_robustness is not None
        opts = SimOptions(t_final=opts.t_final, dt=opts.dt, control_every=opts.control_every, clock=opts.clock,
                          blend=opts.blend, keep_series=self.per_face or custom, record_every=1 if custom else every)
        res = simulate(problem, [self.variant.mode] * B, opts)
        s = res.summary
        broken = np.array([st is not Status.OK for st in res.status])
        rob = robustness(s.min_margin, broken)
        if custom:
            rob = np.asarray(self.trace_robustness(res), dtype=float).reshape(B)
        m = sc.polytope.m
        faces = np.full((B, m), np.nan)
        if self.per_face:
            with np.errstate(invalid="ignore"):
                rm = sc.polytope.row_margins(res.series.eta)  # (N, B, m)
                finite = np.isfinite(rm)
                faces = np.where(finite.any(axis=0), np.nanmin(np.where(finite, rm, np.inf), axis=0), np.inf)
            # the face holding the overall minimum gets the exact value, so min over faces == overall
            j = np.argmin(faces, axis=1)
            faces[np.arange(B), j] = np.minimum(faces[np.arange(B), j], rob)
            faces = np.maximum(faces, rob[:, None])  # no face below the exact overall minimum
        stress = s.handovers.astype(float) + s.autonomy_time
        return rob, faces, s.min_margin, s.t_min_margin, res.status, res.messages, stress


@dataclass(frozen=True, kw_only=True)
class FalsificationReport:
    """Everything one search saw (a verdict is the claims layer's business).

    ``n_simulations`` simulated trajectories (never above ``budget``); ``best_robustness`` the smallest
    overall robustness (negative: a counterexample) and ``best_case`` its JSON witness (family, unit
    point ``x``, decoded parameters, margin, status); ``found_by`` the method (phase) that found the best
    case; ``simulations_to_first`` trajectories simulated up to and including the first counterexample
    (None if none); ``stop_reason``; ``face_robustness`` the best robustness per constraint row
    (``face_names``); ``phase_simulations`` simulations per method; ``n_unrepairable`` points penalised
    without simulation; ``seconds`` wall time.
    """

    n_simulations: int
    budget: int
    best_robustness: float
    best_case: dict[str, Any] | None
    found_by: str
    simulations_to_first: int | None
    stop_reason: StopReason
    face_robustness: tuple[float, ...]
    face_names: tuple[str, ...]
    phase_simulations: dict[str, int]
    n_unrepairable: int
    seconds: float
    seed: int
    methods: tuple[str, ...]
    family: str
    variant: str

    def __post_init__(self) -> None:
        if self.n_simulations > self.budget:
            raise InvalidParameter("n_simulations", self.n_simulations, f"exceeds the budget {self.budget}")
        if (self.simulations_to_first is None) == (self.best_robustness < 0):
            raise InvalidParameter("simulations_to_first", self.simulations_to_first,
                                   f"must be set exactly when best_robustness < 0 ({self.best_robustness})")

    @property
    def falsified(self) -> bool:
        return self.best_robustness < 0

    def to_json(self) -> dict[str, Any]:
        def f(x):
            return float(x) if math.isfinite(x) else None
        return {"n_simulations": self.n_simulations, "budget": self.budget, "best_robustness": f(self.best_robustness),
                "falsified": self.falsified, "best_case": self.best_case, "found_by": self.found_by,
                "simulations_to_first": self.simulations_to_first, "stop_reason": self.stop_reason.value,
                "face_robustness": dict(zip(self.face_names, (f(r) for r in self.face_robustness))),
                "phase_simulations": self.phase_simulations, "n_unrepairable": self.n_unrepairable,
                "seconds": round(self.seconds, 3), "seed": self.seed, "methods": list(self.methods),
                "family": self.family, "variant": self.variant}


class _Stop(Exception):
    def __init__(self, reason: StopReason):
        super().__init__(reason.value)
        self.reason = reason


class _Ledger:
    """The exact budget, the best case and the log of who found what; raises :class:`_Stop`."""

    def __init__(self, objective: Objective, budget: int, stop_at_first: bool, deadline: float | None):
        self.objective, self.budget, self.stop_at_first, self.deadline = objective, budget, stop_at_first, deadline
        self.used = 0
        self.unrepairable = 0
        self.best = math.inf
        self.best_case: dict | None = None
        self.found_by = ""
        self.first: int | None = None
        self.face_best = np.full(objective.n_faces, math.inf)
        self.face_x: list[np.ndarray | None] = [None] * objective.n_faces
        self.best_x: np.ndarray | None = None
        self.stress_best = -math.inf  # the most handovers + autonomy seconds seen, and where
        self.stress_x: np.ndarray | None = None
        self.phases: dict[str, int] = {}
        self.attempts = 0  # points asked for, simulated or not: bounds a search that cannot simulate

    @property
    def remaining(self) -> int:
        return self.budget - self.used

    def run(self, x: np.ndarray, phase: str) -> Evaluation:
        """Evaluate the rows of ``x`` that fit in the budget (a prefix); raises _Stop after recording."""
        if self.remaining <= 0:
            raise _Stop(StopReason.BUDGET)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise _Stop(StopReason.TIME)
        x = np.clip(np.atleast_2d(np.asarray(x, dtype=float)), -1.0, 1.0)
        self.attempts += x.shape[0]
        if self.attempts > 10 * self.budget + 1000:
            raise _Stop(StopReason.EXHAUSTED)
        # keep the prefix whose simulated rows fit: admissibility is checked (cheaply) before simulating
        _, ok = repair(self.objective.family, self.objective.variant.scenario(self.objective.sc), x)
        cum = np.cumsum(ok)
        keep = int(np.searchsorted(cum, self.remaining, side="right"))
        x = x[:keep]
        ev = self.objective(x)
        self._absorb(ev, phase)
        if self.stop_at_first and self.first is not None:
            raise _Stop(StopReason.FOUND)
        if keep < len(ok) or self.remaining <= 0:
            raise _Stop(StopReason.BUDGET)
        return ev

    def _absorb(self, ev: Evaluation, phase: str) -> None:
        sim = ev.simulated
        n = int(sim.sum())
        self.unrepairable += int((~sim).sum())
        refuted = sim & (ev.robustness < 0)
        if self.first is None and refuted.any():
            self.first = self.used + int(np.cumsum(sim)[np.flatnonzero(refuted)[0]])
        self.used += n
        self.phases[phase] = self.phases.get(phase, 0) + n
        if n == 0:
            return
        i = int(np.argmin(np.where(sim, ev.robustness, np.inf)))
        if ev.robustness[i] < self.best:
            self.best = float(ev.robustness[i])
            self.best_x = ev.x[i].copy()
            self.found_by = phase
            sc = self.objective.variant.scenario(self.objective.sc)
            case = self.objective.family.decode(sc, ev.x[i:i + 1]).row(0)
            case.update({"robustness": self.best, "min_margin": float(ev.min_margin[i]),
                         "t_min_margin": float(ev.t_min[i]), "status": ev.status[i].value,
                         "message": ev.messages[i], "found_by": phase})
            self.best_case = case
        k = int(np.argmax(np.where(sim, ev.stress, -np.inf)))
        if ev.stress[k] > self.stress_best:
            self.stress_best, self.stress_x = float(ev.stress[k]), ev.x[k].copy()
        if self.objective.per_face:
            fr = np.where(sim[:, None], ev.faces, np.inf)
            for j in range(fr.shape[1]):
                k = int(np.argmin(fr[:, j]))
                if fr[k, j] < self.face_best[j]:
                    self.face_best[j] = float(fr[k, j])
                    self.face_x[j] = ev.x[k].copy()


# -- the optimizers ---------------------------------------------------------------------------------

def extremal_points(rng: np.random.Generator, n: int, D: int, p: float = EXTREMAL_P) -> np.ndarray:
    """Points whose coordinates are -1 or +1 with probability ``p`` (each half), uniform otherwise."""
    u = rng.uniform(-1.0, 1.0, (n, D))
    r = rng.uniform(size=(n, D))
    u[r < p / 2] = -1.0
    u[(r >= p / 2) & (r < p)] = 1.0
    return u


def _uniform(ledger: _Ledger, rng: np.random.Generator, D: int, budget: int, batch: int, seeds=(),
             extremal: bool = False) -> None:
    """Uniform points in batches; with ``extremal`` (the portfolio's initial design) the face seeds
    first, then every other point from :func:`extremal_points`."""
    seeds = [s for s in seeds if s is not None]
    if seeds:
        ledger.run(np.array(seeds[:budget]), "face-seed")
        budget -= min(len(seeds), budget)
    done = 0
    while done < budget:
        n = min(batch, budget - done)
        x = rng.uniform(-1.0, 1.0, (n, D))
        if extremal:
            x[1::2] = extremal_points(rng, x[1::2].shape[0], D)
        ledger.run(x, "initial-design" if extremal else "uniform")
        done += n


def _ucb_arm(gain: np.ndarray, pulls: np.ndarray, c: float = 1.0) -> int:
    """Discounted UCB1: ``gain`` (discounted) improvements per arm, ``pulls`` discounted pulls."""
    fresh = np.flatnonzero(pulls == 0)
    if fresh.size:
        return int(fresh[0])
    return int(np.argmax(gain / pulls + c * np.sqrt(math.log(max(pulls.sum(), 1.0 + 1e-9)) / pulls)))


def _improved(old: float, new: float) -> bool:
    """A pull *pays* when it lowers the face's best robustness by 5 % of its size (at least 1e-7)."""
    return new < old - max(0.05 * abs(old), 1e-7) if math.isfinite(old) else math.isfinite(new)


def _cma_bandit(ledger: _Ledger, rng: np.random.Generator, D: int, budget: int, sigma0: float = 0.5) -> None:
    """The face bandit: arms ``0..m-1`` are the constraint rows (minimise that face's robustness), arm
    ``m`` is the switch's stress (maximise handovers + autonomy seconds: a sampled-data switch can only
    be overrun at a handover, so a run that chatters against a face has the most chances; Theorem 3's
    continuous-time argument says nothing about them)."""
    import cma

    m = ledger.face_best.size
    arms = m + 1
    pulls = np.zeros(arms)  # discounted pulls and pays per arm, discount GAMMA
    pays = np.zeros(arms)
    es: list = [None] * arms
    restarts = np.zeros(arms, dtype=int)
    idle = np.zeros(arms, dtype=int)  # generations of each arm's instance since it last paid
    base_pop = 4 + int(3 * math.log(D))
    start = ledger.used
    per_face = ledger.objective.per_face

    def value(j):
        if j == m:
            return -ledger.stress_best
        return ledger.face_best[j] if per_face else ledger.best

    def new_es(j):
        seen = ledger.stress_x if j == m else ledger.face_x[j]
        if restarts[j] == 0 and seen is not None:
            x0 = seen
        else:  # restarts alternate between an extremal and a uniform start
            x0 = extremal_points(rng, 1, D)[0] if restarts[j] % 2 else rng.uniform(-1, 1, D)
        opts = {"bounds": [-CMA_BOUND, CMA_BOUND], "popsize": base_pop * 2 ** int(restarts[j]), "verbose": -9,
                "seed": int(rng.integers(1, 2**31 - 1)), "tolfun": 1e-7, "tolx": 1e-6,
                "tolstagnation": 30, "maxiter": 10**6}
        return cma.CMAEvolutionStrategy(np.clip(x0, -0.999 * CMA_BOUND, 0.999 * CMA_BOUND), sigma0, opts)

    while ledger.used - start < budget:
        j = _ucb_arm(pays, pulls)
        if es[j] is None or es[j].stop() or idle[j] >= PATIENCE:
            if es[j] is not None:
                restarts[j] += 1
            es[j], idle[j] = new_es(j), 0
        X = np.array(es[j].ask())
        X = X[: max(1, budget - (ledger.used - start))] if len(X) > budget - (ledger.used - start) else X
        old = value(j)
        ev = ledger.run(X, "cma-es/stress" if j == m else f"cma-es/row{j}")
        paid = _improved(old, value(j))
        pulls *= GAMMA
        pays *= GAMMA
        pulls[j] += 1.0
        pays[j] += float(paid)
        idle[j] = 0 if paid else idle[j] + 1
        if j == m:
            f = -ev.stress
        else:
            f = ev.faces[:, j] if per_face else ev.robustness
        # a repaired initial state costs a tie-breaking penalty only (robustness differences are ~1e-5 m)
        moved = np.sum((ev.x - np.clip(X[: len(ev.x)], -1.0, 1.0)) ** 2, axis=1)
        f = np.where(ev.simulated, f, PENALTY) + 1e-9 * moved
        if len(f) == es[j].popsize:  # a population cut short by the budget ends the search anyway
            es[j].tell(list(X), list(f))


def _local(ledger: _Ledger, rng: np.random.Generator, D: int, budget: int, batch: int) -> None:
    if ledger.best_x is None:
        _uniform(ledger, rng, D, min(batch, budget), batch)
    start = ledger.used
    x, fx = ledger.best_x.copy(), ledger.best
    h = 0.05
    k = max(1, min(D, batch // 2))
    steps = np.geomspace(0.005, 0.5, 8)
    while ledger.used - start < budget and h > 1e-5:
        Q, _ = np.linalg.qr(rng.standard_normal((D, k)))
        dirs = Q.T  # (k, D) orthonormal
        ev = ledger.run(np.concatenate([x + h * dirs, x - h * dirs]), "local")
        if len(ev.robustness) < 2 * k:
            return
        fp, fm = ev.robustness[:k], ev.robustness[k:]
        g = ((fp - fm) / (2 * h)) @ dirs
        gn = np.linalg.norm(g)
        if not np.isfinite(gn) or gn == 0:
            h *= 0.5
            continue
        trial = np.clip(x - steps[:, None] * g / gn, -1.0, 1.0)
        ev = ledger.run(trial, "local")
        i = int(np.argmin(ev.robustness))
        if ev.robustness[i] < fx:
            x, fx = ev.x[i].copy(), float(ev.robustness[i])
        else:
            h *= 0.5


class _Abort(Exception):
    pass


def _annealing(ledger: _Ledger, rng: np.random.Generator, D: int, budget: int, n_chains: int) -> None:
    """``n_chains`` scipy dual annealers in lock-step threads, one batched simulation per round."""
    from scipy.optimize import dual_annealing

    n_chains = max(1, min(n_chains, budget))
    per_chain = max(1, budget // n_chains)
    cond = threading.Condition()
    requests: dict[int, np.ndarray] = {}
    replies: dict[int, float | None] = {}
    alive = set(range(n_chains))
    seeds = [int(s) for s in rng.integers(1, 2**31 - 1, n_chains)]

    def worker(i):
        def f(x):
            with cond:
                requests[i] = np.array(x, dtype=float)
                cond.notify_all()
                cond.wait_for(lambda: i in replies)
                r = replies.pop(i)
            if r is None:
                raise _Abort
            return r
        try:
            dual_annealing(f, bounds=[(-1.0, 1.0)] * D, maxfun=per_chain, rng=seeds[i], no_local_search=True)
        except _Abort:
            pass
        finally:
            with cond:
                alive.discard(i)
                requests.pop(i, None)
                cond.notify_all()

    threads = [threading.Thread(target=worker, args=(i,), daemon=True) for i in range(n_chains)]
    for t in threads:
        t.start()
    stop: _Stop | None = None
    try:
        while True:
            with cond:
                cond.wait_for(lambda: all(i in requests for i in alive))
                if not alive:
                    break
                order = sorted(requests)
                X = np.array([requests.pop(i) for i in order])
            try:
                ev = ledger.run(X, "annealing")
                vals = list(np.where(ev.simulated, ev.robustness, PENALTY))
            except _Stop as err:
                stop, vals = err, []
            with cond:
                for k, i in enumerate(order):
                    replies[i] = float(vals[k]) if k < len(vals) and stop is None else None
                cond.notify_all()
            if stop is not None:
                break
    finally:
        with cond:
            for i in list(alive):
                replies.setdefault(i, None)
            cond.notify_all()
        for t in threads:
            t.join()
    if stop is not None:
        raise stop


def _shares(methods: Sequence[str], budget: int) -> list[int]:
    w = np.array([_SHARES[m] for m in methods], dtype=float)
    fixed = [m in ("uniform", "local") for m in methods]
    out = []
    rest = budget
    big = [i for i, f in enumerate(fixed) if not f]
    for i, m in enumerate(methods):
        if fixed[i] and len(methods) > 1:
            out.append(int(round(w[i] * budget)))
        else:
            out.append(0)
    rest = budget - sum(out)
    for i in big:
        out[i] = rest // len(big)
    if not big:
        out[-1] += rest
    return out


def falsify(sc: Scenario, family: Family, variant: Variant | None = None, *, budget: int, seed: int,
            methods: Sequence[str] = DEFAULT_METHODS, batch: int = 64, stop_at_first: bool = True,
            time_limit: float | None = None, per_face: bool = True, n_chains: int = 16,
            progress: Callable[[str], None] | None = None,
            trace_robustness: Callable[[Any], np.ndarray] | None = None) -> FalsificationReport:
    """Search ``family``'s box for a run of ``sc`` under ``variant`` that leaves P_a or breaks the loop.

    Parameters
    ----------
    budget : int
        Exact number of simulated trajectories (never exceeded; unrepairable points cost nothing).
    seed : int
        The whole search is a deterministic function of the seed.
    methods : sequence of str
        From :data:`METHODS`, run in this order on shares of the budget (uniform 10 %, local 15 %, the
        rest split between cma-es and annealing; a method's unused share passes on to the next).
    batch : int
        Batch size of the uniform and local phases (CMA-ES uses its own population).
    stop_at_first : bool
        Stop at the first counterexample (``stop_reason`` ``counterexample-found``).
    time_limit : float, optional
        Seconds; checked before every batch.
    per_face : bool
        Compute per-face robustness (needed by the face bandit; ``face_robustness`` is NaN otherwise).
    trace_robustness : callable, optional
        A custom objective replacing the margin robustness (:class:`Objective`; needs ``per_face=False``).
    """
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise InvalidParameter("budget", budget, "must be an integer >= 1 (simulations)")
    for m in methods:
        if m not in METHODS:
            raise UnknownName("method", m, list(METHODS))
    if not methods:
        raise InvalidParameter("methods", methods, f"needs at least one of {list(METHODS)}")
    variant = variant if variant is not None else Variant()
    t0 = time.perf_counter()
    objective = Objective(sc=sc, family=family, variant=variant, per_face=per_face,
                          trace_robustness=trace_robustness)
    ledger = _Ledger(objective, int(budget), stop_at_first, None if time_limit is None else t0 + time_limit)
    rng = np.random.default_rng(seed)
    D = family.dimension
    psc = variant.scenario(sc)
    seeds = []
    for j in range(psc.polytope.m):
        lev = family.face_seeds(psc, j)
        seeds.append(None if lev is None else np.concatenate([lev, np.zeros(D - lev.size)]))
    shares = _shares(list(methods), int(budget))
    reason = StopReason.EXHAUSTED
    try:
        carry = 0
        for k, (m, share) in enumerate(zip(methods, shares)):
            last = k == len(methods) - 1
            quota = ledger.remaining if last else min(share + carry, ledger.remaining)
            before = ledger.used
            if quota > 0:
                if m == "uniform":
                    portfolio = len(methods) > 1
                    _uniform(ledger, rng, D, quota, batch, seeds if portfolio else (), extremal=portfolio)
                elif m == "cma-es":
                    _cma_bandit(ledger, rng, D, quota)
                elif m == "annealing":
                    _annealing(ledger, rng, D, quota, n_chains)
                elif m == "local":
                    _local(ledger, rng, D, quota, batch)
                else:  # pragma: no cover - checked above
                    raise UnknownName("method", m, list(METHODS))
            carry = max(0, quota - (ledger.used - before))
            if progress is not None:
                progress(f"{m}: {ledger.used}/{budget} simulations, best {ledger.best:.4g}")
        if ledger.remaining > 0 and len(methods) > 1:  # the methods ended early: spend the rest on the design
            _uniform(ledger, rng, D, ledger.remaining, batch, extremal=True)
        if ledger.remaining <= 0:
            reason = StopReason.BUDGET
    except _Stop as stop:
        reason = stop.reason
    if ledger.first is not None and stop_at_first:
        reason = StopReason.FOUND
    names = tuple(f"row {j}: {row_text(psc, j)}" for j in range(psc.polytope.m))
    return FalsificationReport(
        n_simulations=ledger.used, budget=int(budget), best_robustness=ledger.best, best_case=ledger.best_case,
        found_by=ledger.found_by, simulations_to_first=ledger.first, stop_reason=reason,
        face_robustness=tuple(float(r) if per_face else math.nan for r in ledger.face_best), face_names=names,
        phase_simulations=dict(ledger.phases), n_unrepairable=ledger.unrepairable,
        seconds=time.perf_counter() - t0, seed=int(seed), methods=tuple(methods), family=family.name,
        variant=variant.name)


def row_text(sc: Scenario, j: int) -> str:
    """Constraint row ``j`` of ``sc``'s set as text (``+1 x -1 <= 0``)."""
    s, t = sc.polytope.S[j], sc.polytope.T[j]
    terms = " ".join(f"{c:+g} {n}" for c, n in zip(s, ("x", "y", "phi")) if c != 0)
    return f"{terms} {t:+g} <= 0"


def replay_case(sc: Scenario, variant: Variant | None, case: dict[str, Any], *, per_face: bool = True) -> Evaluation:
    """Re-simulate a witness (``report.best_case``) from its family and unit point."""
    family = family_from_json(case["family"])
    objective = Objective(sc=sc, family=family, variant=variant if variant is not None else Variant(),
                          per_face=per_face)
    return objective(np.asarray(case["x"], dtype=float)[None])
