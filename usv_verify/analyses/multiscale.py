"""The invariance campaign's search: every time scale of the human at once, budget by progress.

One exact budget of simulated trajectories is shared by *arms*, each an adversary family of
:mod:`usv_verify.analyses.adversaries` at one resolution (:func:`default_arms`): open-loop
piecewise-constant levers of 3, 6, 12, 24 and 48 segments, one lever pulse, one lever step, a periodic
lever pulse train per channel (periods of 2 control periods to 0.5 s) and the closed-loop ``policy`` human. Every arm minimises the same robustness
(:class:`~usv_verify.analyses.objective.Objective`: the minimum over time of the signed margin to P_a,
``<= -1`` when the closed loop breaks), so their results are comparable and no verdict rests on one
family.

1. **Initial design** (``design_share`` of the budget, split evenly over the arms): each arm's
   pushes straight at each face (``face_seeds``), then independent points, alternately uniform on the
   unit box and *extremal* (each coordinate at a bound with probability 0.9). The independent points
   are the campaign's random sample: their exit count gives a Clopper-Pearson interval on the exit
   rate of that mixture.
2. **Bandit**: each arm holds an IPOP-CMA-ES instance (``cma``, ask/tell, one population per
   simulation batch). A discounted UCB1 rule picks the arm to advance by one generation; an arm's
   reward is the progress of that generation: half its own relative improvement, half whether it
   beat the campaign's best. An instance restarts when it converges, stagnates or has not paid for
   :data:`PATIENCE` generations, with its population doubled.
3. **Coarse to fine** (FalStar's adaptive refinement): a piecewise arm's point is exactly a point of
   the next finer arm (each segment split in two, :func:`lift`). An arm's first instance starts from
   the coarser arm's best when that is better than its own; whenever a coarse arm improves past the
   finer arm's best, its lifted point is injected into the finer arm's population; restarts alternate
   between the coarser arm's lifted best and fresh starts.
4. **Deepest exit**: after the first counterexample the search goes on for ``deep_share`` of the
   budget (never beyond it), the bandit still minimising the robustness -- i.e. maximising the
   violation -- and its last third spent on batched finite-difference descent from the deepest point.
   ``deep_share = 0`` stops at the first counterexample.

The result (:class:`MultiscaleReport`) keeps the first counterexample with the simulations it took,
the deepest run (smallest robustness; the closest approach when nothing exits; a broken loop counts
as deeper than any exit within 1 m), the deepest exit whose closed loop stayed defined (status
``ok``: its margin is a geometric depth, not a blow-up after a breach), each arm's best, the design
sample, and why the search stopped. A verdict is the claims layer's business.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from usv_verify.errors import InvalidParameter
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import Scenario
from usv_verify.verdicts import clopper_pearson_interval

from .adversaries import (Family, InitialDomain, PiecewiseFamily, PolicyFamily, PulseFamily, PulseTrainFamily,
                          StepFamily)
from .objective import CMA_BOUND, EXTREMAL_P, PENALTY, Evaluation, Objective, StopReason, extremal_points

__all__ = ["RESOLUTIONS", "PATIENCE", "default_arms", "arm_label", "lift", "Run", "ArmStats", "DesignSample",
           "MultiscaleReport", "search"]

#: segment counts of the piecewise arms, coarse to fine (each twice the last: lifting is exact)
RESOLUTIONS = (3, 6, 12, 24, 48)
#: generations without a reward after which an arm's CMA-ES instance restarts
PATIENCE = 8
#: discount of the bandit's statistics per pull (recent progress counts, old progress fades)
GAMMA = 0.95


def default_arms(horizon: float, init: InitialDomain | None = None,
                 resolutions: Sequence[int] = RESOLUTIONS) -> tuple[Family, ...]:
    """The arms of a campaign over ``horizon`` (s): the policy human, one pulse, one step, then the
    piecewise levers at ``resolutions`` segments (coarse to fine), then the pulse train (the time scales
    below the finest segment, down to the control period)."""
    init = InitialDomain() if init is None else init
    fams: list[Family] = [PolicyFamily(horizon=horizon, init=init), PulseFamily(horizon=horizon, init=init),
                          StepFamily(horizon=horizon, init=init)]
    fams += [PiecewiseFamily(horizon=horizon, n_segments=n, init=init) for n in resolutions]
    fams.append(PulseTrainFamily(horizon=horizon, init=init))
    return tuple(fams)


def arm_label(family: Family) -> str:
    """``piecewise/12``, ``pulse``, ``step``, ``pulse-train``, ``policy``."""
    return f"piecewise/{family.n_segments}" if isinstance(family, PiecewiseFamily) else family.name


def lift(x: np.ndarray, coarse: PiecewiseFamily, fine: PiecewiseFamily) -> np.ndarray:
    """The point of ``fine``'s box that runs the same joystick as ``x`` (D,) of ``coarse``'s: each fine
    segment takes the lever of the coarse segment holding its start (exact when ``fine.n_segments``
    is a multiple of ``coarse.n_segments`` on the same horizon); the initial state is kept."""
    if fine.horizon != coarse.horizon:
        raise InvalidParameter("fine.horizon", fine.horizon, f"must equal the coarse horizon {coarse.horizon}")
    levers = np.asarray(x[: coarse.lever_dimension], dtype=float).reshape(coarse.n_segments, 3)
    idx = np.minimum((np.arange(fine.n_segments) * coarse.n_segments) // fine.n_segments, coarse.n_segments - 1)
    return np.concatenate([levers[idx].reshape(-1), np.asarray(x[coarse.lever_dimension:], dtype=float)])


@dataclass(frozen=True, kw_only=True)
class Run:
    """One simulated trajectory the search kept: its JSON case (family, unit point, decoded
    parameters), robustness, margin (m, negative outside) and its time (s), status, the arm and phase
    that simulated it, and ``simulation``, its 1-based index in the campaign."""

    case: dict[str, Any]
    robustness: float
    min_margin: float
    t_min_margin: float
    status: str
    message: str
    arm: str
    phase: str
    simulation: int

    @property
    def exits(self) -> bool:
        return self.robustness < 0

    def to_json(self) -> dict[str, Any]:
        return {"robustness": _finite(self.robustness), "margin": _finite(self.min_margin),
                "t": _finite(self.t_min_margin), "status": self.status, "message": self.message,
                "arm": self.arm, "phase": self.phase, "simulations": self.simulation, "case": self.case}


@dataclass(frozen=True, kw_only=True)
class ArmStats:
    """What one arm did: simulations, bandit pulls, CMA-ES restarts, lifted starts it received, best."""

    label: str
    family: dict[str, Any]
    simulations: int
    pulls: int
    restarts: int
    lifted: int
    best: Run | None

    def to_json(self) -> dict[str, Any]:
        return {"arm": self.label, "family": self.family, "simulations": self.simulations, "pulls": self.pulls,
                "restarts": self.restarts, "lifted_starts": self.lifted,
                "best_robustness": None if self.best is None else _finite(self.best.robustness),
                "best_status": None if self.best is None else self.best.status}


@dataclass(frozen=True, kw_only=True)
class DesignSample:
    """The independent points of the initial design: ``n`` draws, ``exits`` of them leave P_a or break
    the loop; ``rate`` with its two-sided 95 % Clopper-Pearson interval."""

    n: int
    exits: int
    distribution: str

    def interval(self) -> tuple[float, float] | None:
        return None if self.n == 0 else clopper_pearson_interval(self.exits, self.n)

    def to_json(self) -> dict[str, Any]:
        ci = self.interval()
        return {"n": self.n, "exits": self.exits, "rate": None if self.n == 0 else self.exits / self.n,
                "clopper_pearson_95": None if ci is None else list(ci), "distribution": self.distribution}


@dataclass(frozen=True, kw_only=True)
class MultiscaleReport:
    """Everything one campaign search saw (see the module docstring)."""

    budget: int
    n_simulations: int
    horizon: float
    seed: int
    stop_reason: StopReason
    first: Run | None
    deepest: Run | None
    deepest_defined: Run | None
    arms: tuple[ArmStats, ...]
    design: DesignSample
    deep_budget: int
    deep_simulations: int
    n_unrepairable: int
    seconds: float

    def __post_init__(self) -> None:
        if self.n_simulations > self.budget:
            raise InvalidParameter("n_simulations", self.n_simulations, f"exceeds the budget {self.budget}")
        if (self.first is None) != (self.deepest is None or not self.deepest.exits):
            raise InvalidParameter("first", self.first, "must be set exactly when the deepest run exits")

    @property
    def falsified(self) -> bool:
        return self.first is not None

    def counterexamples(self) -> list[Run]:
        """The deepest run, the first counterexample and every arm's best that exits, deepest first,
        each once."""
        runs = [r for r in [self.deepest, self.first, *(a.best for a in self.arms)] if r is not None and r.exits]
        seen, out = set(), []
        for r in sorted(runs, key=lambda r: r.robustness):
            if r.simulation not in seen:
                seen.add(r.simulation)
                out.append(r)
        return out

    def to_json(self) -> dict[str, Any]:
        return {"budget": self.budget, "n_simulations": self.n_simulations, "horizon": self.horizon,
                "seed": self.seed, "stop_reason": self.stop_reason.value,
                "first": None if self.first is None else self.first.to_json(),
                "deepest": None if self.deepest is None else self.deepest.to_json(),
                "deepest_defined": None if self.deepest_defined is None else self.deepest_defined.to_json(),
                "arms": [a.to_json() for a in self.arms], "design": self.design.to_json(),
                "deep_budget": self.deep_budget, "deep_simulations": self.deep_simulations,
                "n_unrepairable": self.n_unrepairable, "seconds": round(self.seconds, 3)}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class _Stop(Exception):
    def __init__(self, reason: StopReason):
        super().__init__(reason.value)
        self.reason = reason


@dataclass
class _Arm:
    """One arm's state: its objective, CMA-ES instance and bandit statistics."""

    family: Family
    objective: Objective
    label: str
    es: Any = None
    restarts: int = 0
    idle: int = 0
    pulls: float = 0.0
    pays: float = 0.0
    n_pulls: int = 0
    simulations: int = 0
    lifted: int = 0
    best: Run | None = None
    best_x: np.ndarray | None = None

    @property
    def best_robustness(self) -> float:
        return math.inf if self.best is None else self.best.robustness


@dataclass
class _Ledger:
    """The exact budget (capped after the first counterexample), the kept runs, the design sample."""

    budget: int
    deep_budget: int
    deadline: float | None
    used: int = 0
    cap: int = 0
    unrepairable: int = 0
    attempts: int = 0
    first: Run | None = None
    deepest: Run | None = None
    deepest_defined: Run | None = None
    design_n: int = 0
    design_exits: int = 0
    deep_used: int = 0
    progress: Callable[[str], None] | None = None

    def __post_init__(self) -> None:
        self.cap = self.budget

    @property
    def remaining(self) -> int:
        return self.cap - self.used

    def run(self, arm: _Arm, x: np.ndarray, phase: str, *, sample: bool = False) -> Evaluation:
        """Evaluate the rows of ``x`` that fit (a prefix); ``sample``: they are independent design draws."""
        if self.remaining <= 0:
            raise _Stop(StopReason.FOUND if self.first is not None else StopReason.BUDGET)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise _Stop(StopReason.TIME)
        self.attempts += len(x)
        if self.attempts > 50 * self.budget + 1000:  # every point unrepairable: nothing can be simulated
            raise _Stop(StopReason.EXHAUSTED)
        ev = arm.objective(np.asarray(x, dtype=float))
        sim = ev.simulated
        fits = np.cumsum(sim) <= self.remaining
        keep = int(np.flatnonzero(fits)[-1]) + 1 if fits.any() else 0
        ev = ev.prefix(keep)
        self._absorb(arm, ev, phase, sample)
        return ev

    def _absorb(self, arm: _Arm, ev: Evaluation, phase: str, sample: bool) -> None:
        sim = ev.simulated
        self.unrepairable += int((~sim).sum())
        for i in np.flatnonzero(sim):
            if self.used >= self.cap:  # the cap fell inside this batch (its first counterexample): the rest is not seen
                break
            self.used += 1
            if self.first is not None:
                self.deep_used += 1
            if sample:
                self.design_n += 1
                self.design_exits += int(ev.robustness[i] < 0)
            arm.simulations += 1
            rob = float(ev.robustness[i])
            if ev.status[i].value == "ok" and rob < 0 and (
                    self.deepest_defined is None or rob < self.deepest_defined.robustness):
                self.deepest_defined = self._record(arm, ev, i, phase)
            if rob < arm.best_robustness or (self.first is None and rob < 0):
                run = self._record(arm, ev, i, phase)
                if rob < arm.best_robustness:
                    arm.best, arm.best_x = run, ev.x[i].copy()
                if self.deepest is None or rob < self.deepest.robustness:
                    self.deepest = run
                if self.first is None and rob < 0:
                    self.first = run
                    self.cap = min(self.budget, self.used + self.deep_budget)
                    if self.progress is not None:
                        self.progress(f"first counterexample after {self.used} simulations ({arm.label})")

    def _record(self, arm: _Arm, ev: Evaluation, i: int, phase: str) -> Run:
        cases = arm.family.decode(arm.objective.variant.scenario(arm.objective.sc), ev.x[i][None])
        return Run(case=cases.row(0), robustness=float(ev.robustness[i]), min_margin=float(ev.min_margin[i]),
                   t_min_margin=float(ev.t_min[i]), status=ev.status[i].value, message=ev.messages[i],
                   arm=arm.label, phase=phase, simulation=self.used)


# -- the phases ---------------------------------------------------------------------------------------

def _seeds(arm: _Arm) -> np.ndarray:
    """The arm's pushes straight at each face (distinct), with the initial state at the reference."""
    sc = arm.objective.variant.scenario(arm.objective.sc)
    D, out = arm.family.dimension, []
    for j in range(sc.polytope.m):
        lev = arm.family.face_seeds(sc, j)
        if lev is not None:
            p = np.concatenate([lev, np.zeros(D - lev.size)])
            if not any(np.array_equal(p, q) for q in out):
                out.append(p)
    return np.array(out).reshape(-1, D)


def _design(ledger: _Ledger, arms: list[_Arm], rng: np.random.Generator, n_design: int) -> None:
    """Per arm: its face pushes (at most half its share), then independent draws, half uniform and
    half extremal (the campaign's random sample)."""
    per_arm = max(2, n_design // len(arms))
    for arm in arms:
        seeds = _seeds(arm)[: per_arm // 2]
        if len(seeds):
            ledger.run(arm, seeds, "face-seed")
        n = per_arm - len(seeds)
        x = rng.uniform(-1.0, 1.0, (n, arm.family.dimension))
        x[1::2] = extremal_points(rng, x[1::2].shape[0], arm.family.dimension)
        ledger.run(arm, x, "design", sample=True)


def _coarser(arms: list[_Arm], arm: _Arm) -> _Arm | None:
    """The next coarser piecewise arm (the one whose points lift exactly into ``arm``'s)."""
    if not isinstance(arm.family, PiecewiseFamily):
        return None
    best = None
    for a in arms:
        f = a.family
        if isinstance(f, PiecewiseFamily) and f.n_segments < arm.family.n_segments \
                and arm.family.n_segments % f.n_segments == 0 and (best is None or f.n_segments > best.family.n_segments):
            best = a
    return best


def _finer(arms: list[_Arm], arm: _Arm) -> list[_Arm]:
    return [a for a in arms if _coarser(arms, a) is arm]


def _new_es(arm: _Arm, arms: list[_Arm], rng: np.random.Generator):
    """A CMA-ES instance for ``arm``: the first from its best (or the coarser arm's lifted best when
    better), restarts cycling through the lifted coarse best, an extremal and a uniform start."""
    import cma

    D = arm.family.dimension
    coarse = _coarser(arms, arm)
    lifted = None if coarse is None or coarse.best_x is None else lift(coarse.best_x, coarse.family, arm.family)
    sigma = 0.5
    if arm.restarts == 0:
        x0 = arm.best_x if arm.best_x is not None else rng.uniform(-1, 1, D)
        if lifted is not None and coarse.best_robustness < arm.best_robustness:
            x0, sigma = lifted, 0.3
            arm.lifted += 1
    else:
        kind = arm.restarts % 3
        if kind == 1 and lifted is not None:
            x0, sigma = lifted, 0.3
            arm.lifted += 1
        elif kind == 2:
            x0 = extremal_points(rng, 1, D)[0]
        else:
            x0 = rng.uniform(-1, 1, D)
    pop = (4 + int(3 * math.log(D))) * 2 ** min(arm.restarts, 4)
    opts = {"bounds": [-CMA_BOUND, CMA_BOUND], "popsize": pop, "verbose": -9,
            "seed": int(rng.integers(1, 2**31 - 1)), "tolfun": 1e-7, "tolx": 1e-6, "tolstagnation": 30,
            "maxiter": 10**6}
    return cma.CMAEvolutionStrategy(np.clip(x0, -0.999 * CMA_BOUND, 0.999 * CMA_BOUND), sigma, opts)


def _ucb(arms: list[_Arm], c: float = 0.5) -> _Arm:
    fresh = [a for a in arms if a.n_pulls == 0]
    if fresh:
        return fresh[0]
    total = max(sum(a.pulls for a in arms), 1.0 + 1e-9)
    scores = [a.pays / a.pulls + c * math.sqrt(math.log(total) / a.pulls) for a in arms]
    return arms[int(np.argmax(scores))]


def _reward(old_arm: float, new_arm: float, old_global: float) -> float:
    """Progress of one generation in [0, 1]: half the arm's relative improvement, half whether it beat
    the campaign's best."""
    if not math.isfinite(new_arm):
        return 0.0
    own = 1.0 if not math.isfinite(old_arm) else min(1.0, max(0.0, (old_arm - new_arm) / max(abs(old_arm), 1e-4)))
    return 0.5 * own + 0.5 * float(new_arm < old_global)


def _pull(ledger: _Ledger, arms: list[_Arm], arm: _Arm, rng: np.random.Generator) -> None:
    """Advance ``arm``'s CMA-ES by one generation (one batch), update the bandit, lift improvements."""
    if arm.es is None or arm.es.stop() or arm.idle >= PATIENCE:
        if arm.es is not None:
            arm.restarts += 1
        arm.es, arm.idle = _new_es(arm, arms, rng), 0
    X = np.array(arm.es.ask())
    old_arm = arm.best_robustness
    old_global = math.inf if ledger.deepest is None else ledger.deepest.robustness
    ev = ledger.run(arm, X[: max(1, ledger.remaining)], "deep" if ledger.first is not None else "bandit")
    r = _reward(old_arm, arm.best_robustness, old_global)
    for a in arms:
        a.pulls *= GAMMA
        a.pays *= GAMMA
    arm.pulls += 1.0
    arm.pays += r
    arm.n_pulls += 1
    arm.idle = 0 if r > 0 else arm.idle + 1
    moved = np.sum((ev.x - np.clip(X[: len(ev.x)], -1.0, 1.0)) ** 2, axis=1)
    f = np.where(ev.simulated, ev.robustness, PENALTY) + 1e-9 * moved
    if len(f) == arm.es.popsize:
        arm.es.tell(list(X), list(f))
    if arm.best_robustness < old_arm:
        for fine in _finer(arms, arm):
            if fine.es is not None and arm.best_robustness < fine.best_robustness:
                fine.es.inject([np.clip(lift(arm.best_x, arm.family, fine.family), -CMA_BOUND, CMA_BOUND)])
                fine.lifted += 1


def _descent(ledger: _Ledger, arm: _Arm, rng: np.random.Generator, budget: int, batch: int = 16) -> None:
    """Batched finite-difference descent on the robustness from ``arm``'s best point: central
    differences along ``k`` random orthonormal directions, then 8 step lengths along the gradient."""
    x, fx = arm.best_x.copy(), arm.best_robustness
    D = x.size
    h, k = 0.05, max(1, min(D, batch // 2))
    steps = np.geomspace(0.005, 0.5, 8)
    start = ledger.used
    while ledger.used - start < budget and h > 1e-5:
        Q, _ = np.linalg.qr(rng.standard_normal((D, k)))
        ev = ledger.run(arm, np.clip(np.concatenate([x + h * Q.T, x - h * Q.T]), -1, 1), "deep-descent")
        if len(ev.robustness) < 2 * k:
            return
        g = ((ev.robustness[:k] - ev.robustness[k:]) / (2 * h)) @ Q.T
        gn = np.linalg.norm(g)
        if not np.isfinite(gn) or gn == 0:
            h *= 0.5
            continue
        ev = ledger.run(arm, np.clip(x - steps[:, None] * g / gn, -1.0, 1.0), "deep-descent")
        i = int(np.argmin(ev.robustness))
        if ev.robustness[i] < fx:
            x, fx = ev.x[i].copy(), float(ev.robustness[i])
        else:
            h *= 0.5


def _check(budget, design_share, deep_share) -> None:
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise InvalidParameter("budget", budget, "must be an integer >= 1 (simulations)")
    if not 0.0 <= design_share < 1.0:
        raise InvalidParameter("design_share", design_share, "must be in [0, 1)")
    if not 0.0 <= deep_share <= 1.0:
        raise InvalidParameter("deep_share", deep_share, "must be in [0, 1]")


def search(sc: Scenario, variant: Variant | None = None, *, budget: int, seed: int, horizon: float,
           arms: Sequence[Family] | None = None, design_share: float = 0.1, deep_share: float = 0.25,
           time_limit: float | None = None, progress: Callable[[str], None] | None = None,
           trace_robustness: Callable[[Any], np.ndarray] | None = None) -> MultiscaleReport:
    """Search every arm for a run of ``sc`` under ``variant`` that leaves P_a or breaks the loop (or,
    with ``trace_robustness``, whose custom robustness is negative: an STL requirement's).

    Parameters
    ----------
    budget : int
        Exact number of simulated trajectories, never exceeded (unrepairable points cost nothing).
    seed : int
        The search is a deterministic function of its arguments and the seed.
    horizon : float
        Every trajectory's length (s); the arms' horizon when ``arms`` is None.
    arms : sequence of Family, optional
        Default :func:`default_arms` over ``horizon``.
    design_share : float
        Share of the budget for the initial design.
    deep_share : float
        Share of the budget spent after the first counterexample on deepening it (0: stop there).
    trace_robustness : callable, optional
        ``f(res) -> (B,)`` replacing the margin robustness of every arm's
        :class:`~usv_verify.analyses.objective.Objective` (see there).
    """
    _check(budget, design_share, deep_share)
    variant = variant if variant is not None else Variant()
    fams = tuple(arms) if arms is not None else default_arms(horizon)
    if not fams or any(f.horizon != horizon for f in fams):
        raise InvalidParameter("arms", [arm_label(f) for f in fams], f"must be non-empty, each on horizon {horizon:g} s")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    state = [_Arm(family=f, objective=Objective(sc=sc, family=f, variant=variant,
                                                        trace_robustness=trace_robustness), label=arm_label(f))
             for f in fams]
    deep = int(math.ceil(deep_share * budget))
    ledger = _Ledger(budget=int(budget), deep_budget=deep, deadline=None if time_limit is None else t0 + time_limit,
                     progress=progress)
    reason = StopReason.BUDGET
    try:
        _design(ledger, state, rng, max(2 * len(state), int(round(design_share * budget))))
        descended = False
        while ledger.remaining > 0:
            if ledger.first is not None and not descended and ledger.remaining <= deep // 3:
                descended = True
                best = min(state, key=lambda a: a.best_robustness)
                _descent(ledger, best, rng, ledger.remaining)
                continue
            _pull(ledger, state, _ucb(state), rng)
        reason = StopReason.FOUND if ledger.first is not None else StopReason.BUDGET
    except _Stop as stop:
        reason = stop.reason
    return MultiscaleReport(
        budget=int(budget), n_simulations=ledger.used, horizon=float(horizon), seed=int(seed), stop_reason=reason,
        first=ledger.first, deepest=ledger.deepest, deepest_defined=ledger.deepest_defined,
        arms=tuple(ArmStats(label=a.label, family=a.family.to_json(), simulations=a.simulations, pulls=a.n_pulls,
                            restarts=a.restarts, lifted=a.lifted, best=a.best) for a in state),
        design=DesignSample(n=ledger.design_n, exits=ledger.design_exits, distribution=_distribution(fams)),
        deep_budget=deep, deep_simulations=ledger.deep_used, n_unrepairable=ledger.unrepairable,
        seconds=time.perf_counter() - t0)


def _distribution(fams: Sequence[Family]) -> str:
    labels = ", ".join(arm_label(f) for f in fams)
    return (f"an equal number of points on each arm ({labels}); on each, half uniform on the unit box and half "
            f"with each coordinate at a bound with probability {EXTREMAL_P:g} (else uniform); "
            f"{fams[0].init.describe()}")
