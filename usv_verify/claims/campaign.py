"""One falsification campaign and the replays that turn its runs into evidence.

The one campaign of the suite: the invariance claims (Theorem 3.1: the margin to P_a) and the
user's STL requirements (:mod:`usv_verify.claims.requirement_claims`: a custom per-trajectory
robustness, ``trace_robustness``) both run it. A campaign simulates the scenario's own case first
(its joystick on the finest piecewise grid, its initial state), then spends the rest of an exact
trajectory budget on the multiscale search of :mod:`usv_verify.analyses.multiscale` over the
scenario's whole horizon (``[simulation] t_final``): every time scale of the human at once, and after
the first counterexample a fixed share of the budget (``deep_share``) on the deepest exit. A budget
above :data:`PART_TRAJECTORIES` is cut into independent parts with their own seeds (a fixed function
of the budget), run on the context's executor.

:func:`replay_run` re-simulates one case (a witness's, or a candidate's) at the campaign's period or
with the plant step divided; :func:`case_ladder` runs its controller-period ladder
(:mod:`usv_verify.analyses.ladder`); :func:`exit_detail` gathers, for an exit from P_a, its margin
(m, negative outside), the time and the face where it is smallest, its status, the margin with the
plant step halved, and its ladder.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from usv_verify.analyses.adversaries import PiecewiseFamily, family_from_json
from usv_verify.analyses.objective import Objective, robustness, row_text
from usv_verify.analyses.ladder import PeriodLadder, period_ladder
from usv_verify.analyses.multiscale import DesignSample, MultiscaleReport, Run, default_arms, search
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import Scenario
from usv_verify.sim.compiled import current_preference, preferred_engine
from usv_verify.sim.simulator import SimResult, simulate

__all__ = ["PART_TRAJECTORIES", "Candidate", "Campaign", "run_campaign", "run_robustness", "paper_point", "replay_run",
           "case_ladder", "LadderMemo", "exit_detail", "arms_doc", "variant_doc"]

#: trajectories per independent part of one campaign (a larger budget is cut into parts)
PART_TRAJECTORIES = 50_000
#: default share of a campaign's budget spent deepening its first counterexample
DEEP_SHARE = 0.25


@dataclass(frozen=True)
class Candidate:
    """A run the verdict may rest on: robustness, its JSON case (with margin, time, status, message),
    the arm and phase that found it, and the campaign's trajectories up to and including it."""

    robustness: float
    case: dict
    found_by: str
    simulations: int


def variant_doc(variant: Variant) -> dict:
    """The reading's settings as a witness records them."""
    return {"name": variant.name, "mode": variant.mode.value, "clock": variant.clock.value,
            "blend": variant.blend.value, "dt": variant.dt, "control_every": variant.control_every}


def arms_doc(horizon: float) -> list[dict]:
    """The JSON of the families a campaign over ``horizon`` searches (a witness's family is one of them)."""
    return [f.to_json() for f in default_arms(horizon)]


def _candidate(run: Run, offset: int) -> Candidate:
    case = {**run.case, "robustness": run.robustness, "min_margin": run.min_margin, "t_min_margin": run.t_min_margin,
            "status": run.status, "message": run.message, "found_by": f"{run.arm} ({run.phase})"}
    return Candidate(run.robustness, case, case["found_by"], offset + run.simulation)


@dataclass
class Campaign:
    """What the search saw for one reading of one scenario (the claim turns it into a verdict)."""

    variant: Variant
    budget: int
    horizon: float
    paper_case: dict
    paper_robustness: float
    reports: list[MultiscaleReport] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def n_trajectories(self) -> int:
        return 1 + sum(r.n_simulations for r in self.reports)

    @property
    def n_design(self) -> int:
        """Independent draws of the initial designs (the campaign's random sample)."""
        return sum(r.design.n for r in self.reports)

    def design(self) -> dict:
        """The exits among the independent design draws of every part, with a two-sided 95 % Clopper-Pearson
        interval (:class:`~usv_verify.analyses.multiscale.DesignSample`)."""
        return DesignSample(n=self.n_design, exits=sum(r.design.exits for r in self.reports),
                            distribution=self.reports[0].design.distribution if self.reports else "").to_json()

    def _offsets(self) -> list[int]:
        out, used = [], 1
        for r in self.reports:
            out.append(used)
            used += r.n_simulations
        return out

    def paper(self) -> Candidate:
        return Candidate(self.paper_robustness, self.paper_case, "paper-grid", 1)

    def candidates(self) -> list[Candidate]:
        """The paper's case, then each part's deepest run and counterexamples, smallest robustness first
        (the paper's case first on ties)."""
        out = [self.paper()]
        for off, r in zip(self._offsets(), self.reports):
            runs = r.counterexamples() or ([r.deepest] if r.deepest is not None else [])
            out += [_candidate(run, off) for run in runs]
        return sorted(out, key=lambda c: c.robustness)

    def best(self) -> Candidate:
        """The deepest run of the campaign (the closest approach when nothing exits)."""
        return self.candidates()[0]

    def counterexamples(self) -> list[Candidate]:
        return [c for c in self.candidates() if c.robustness < 0]

    def first(self) -> Candidate | None:
        """The campaign's first counterexample, in simulation order."""
        if self.paper_robustness < 0:
            return self.paper()
        firsts = [_candidate(r.first, off) for off, r in zip(self._offsets(), self.reports) if r.first is not None]
        return min(firsts, key=lambda c: c.simulations) if firsts else None

    def deepest_defined(self) -> Candidate | None:
        """The deepest exit whose closed loop stayed defined (status ``ok``)."""
        runs = [_candidate(r.deepest_defined, off) for off, r in zip(self._offsets(), self.reports)
                if r.deepest_defined is not None]
        if self.paper_robustness < 0 and self.paper_case.get("status") == "ok":
            runs.append(self.paper())
        return min(runs, key=lambda c: c.robustness) if runs else None

    @property
    def violated(self) -> bool:
        return self.best().robustness < 0

    @property
    def simulations_to_first(self) -> int | None:
        f = self.first()
        return None if f is None else f.simulations

    def to_json(self) -> dict:
        def part(r):
            doc = r.to_json()
            for key in ("first", "deepest", "deepest_defined"):
                if doc[key] is not None:
                    doc[key] = {k: v for k, v in doc[key].items() if k != "case"}
            return doc
        return {"budget": self.budget, "horizon": self.horizon, "n_trajectories": self.n_trajectories,
                "n_design": self.n_design, "paper_robustness": self.paper_robustness,
                "parts": [part(r) for r in self.reports], "simulations_to_first": self.simulations_to_first,
                "seconds": round(self.seconds, 2)}


def paper_point(sc: Scenario, family: PiecewiseFamily) -> np.ndarray:
    """The scenario's own case as a point of ``family``'s box ("paper-grid"): its joystick sampled on
    the segment grid, its initial state as offsets from ``eta_d(0)`` clipped to the box (so it is the
    paper's case only where the box contains it; the witness says what was run)."""
    levers = np.stack([sc.joystick.evaluate(float(t))[0] for t in family.times])
    eta_d0, _ = sc.reference.evaluate(0.0)
    off = np.asarray(family.init.init_offset)
    spd = np.asarray(family.init.init_speed)
    with np.errstate(divide="ignore", invalid="ignore"):
        u_eta = np.where(off > 0, (sc.eta0 - eta_d0[0]) / off, 0.0)
        u_V = np.where(spd > 0, sc.V0 / spd, 0.0)
    return np.clip(np.concatenate([levers.reshape(-1), u_eta, u_V]), -1.0, 1.0)


def run_robustness(res: SimResult) -> float:
    """The robustness of a one-row simulation (:func:`usv_verify.analyses.objective.robustness`)."""
    return float(robustness(res.summary.min_margin[:1], [res.status[0].value != "ok"])[0])


def _paper_case(sc: Scenario, variant: Variant, arms: tuple, trace_robustness=None) -> tuple[dict, float]:
    """The scenario's own case on the finest piecewise arm, simulated as the search simulates its points."""
    grid = [f for f in arms if isinstance(f, PiecewiseFamily)][-1]
    psc = variant.scenario(sc)
    ev = Objective(sc=sc, family=grid, variant=variant,
                   trace_robustness=trace_robustness)(paper_point(psc, grid)[None])
    row0 = grid.decode(psc, ev.x).row(0)
    rob = float(ev.robustness[0]) if bool(ev.simulated[0]) else math.inf  # not admissible: not a candidate
    return ({**row0, "robustness": rob, "min_margin": float(ev.min_margin[0]), "t_min_margin": float(ev.t_min[0]),
             "status": ev.status[0].value if ev.status[0] is not None else "not-admissible",
             "message": ev.messages[0], "found_by": "paper-grid"}, rob)


def run_campaign(sc: Scenario, variant: Variant, n_trajectories: int, seed: int, horizon: float,
                 executor=None, *, arms: tuple | None = None, trace_robustness=None,
                 deep_share: float = DEEP_SHARE) -> Campaign:
    """The paper's case, then the multiscale search on the rest of the exact budget over ``horizon`` (s),
    in parts of at most :data:`PART_TRAJECTORIES` (on ``executor`` when it has several workers).

    ``arms``: default :func:`~usv_verify.analyses.multiscale.default_arms` over ``horizon``;
    ``trace_robustness``: a custom per-trajectory robustness (an STL requirement's; its parts then run
    in this process, since the objective may count what it sees); ``deep_share``: the share of the
    budget spent deepening the first counterexample (0: stop there)."""
    t0 = time.perf_counter()
    arms = tuple(arms) if arms is not None else default_arms(horizon)
    paper, rob0 = _paper_case(sc, variant, arms, trace_robustness)
    camp = Campaign(variant=variant, budget=int(n_trajectories), horizon=float(horizon), paper_case=paper,
                    paper_robustness=rob0)
    left = int(n_trajectories) - 1
    if left > 0:
        n_parts = max(1, math.ceil(left / PART_TRAJECTORIES))
        sizes = [left // n_parts + (1 if i < left % n_parts else 0) for i in range(n_parts)]
        seeds = [seed + 104_729 * i for i in range(n_parts)]
        common = dict(horizon=float(horizon), arms=arms, deep_share=deep_share)
        if (n_parts > 1 and executor is not None and executor.workers > 1 and variant.patch is None
                and trace_robustness is None):
            engines = [current_preference()] * n_parts
            camp.reports = list(executor.map(_search_part, [sc] * n_parts, [variant] * n_parts, sizes, seeds,
                                             engines, [common] * n_parts))
        else:
            camp.reports = [_search_part(sc, variant, n, s, None, {**common, "trace_robustness": trace_robustness})
                            for n, s in zip(sizes, seeds)]
    camp.seconds = time.perf_counter() - t0
    return camp


def _search_part(sc: Scenario, variant: Variant, budget: int, seed: int, engine: str | None,
                 kwargs: dict) -> MultiscaleReport:
    # CMA-ES decomposes a D x D covariance every few generations; a multi-threaded BLAS on this size
    # only contends with the simulations (measured: eigh of 126 x 126 took 352 ms on 2 threads under
    # load, 2.3 ms on one)
    with threadpool_limits(limits=1, user_api="blas"), preferred_engine(engine):
        return search(sc, variant, budget=budget, seed=seed, **kwargs)


def replay_run(sc: Scenario, variant: Variant, case: dict, refine: int = 1, *, keep_series: bool = False) -> SimResult:
    """Simulate one witness case (its family and unit point) under ``variant``, plant step / refine."""
    family = family_from_json(case["family"])
    psc = variant.scenario(sc)
    cases = family.decode(psc, np.asarray(case["x"], dtype=float)[None])
    problem = psc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick, names=(f"{sc.name}#witness",))
    opts = variant.options(family.horizon, refine=refine)
    if keep_series:
        opts = replace(opts, keep_series=True, record_every=1)
    return simulate(problem, variant.mode, opts)


def case_ladder(sc: Scenario, variant: Variant, case: dict) -> PeriodLadder:
    """The controller-period ladder of one case (:mod:`usv_verify.analyses.ladder`)."""
    def run(dt, control_every):
        res = replay_run(sc, replace(variant, dt=dt, control_every=control_every), case)
        return float(res.summary.min_margin[0]), res.status[0].value, res.messages[0]
    return period_ladder(run, dt=variant.dt, control_every=variant.control_every)


def _face(sc: Scenario, variant: Variant, case: dict) -> dict:
    """The constraint row of P_a on which the run comes closest to (or goes furthest past) its face."""
    res = replay_run(sc, variant, case, keep_series=True)
    P = variant.scenario(sc).polytope
    with np.errstate(invalid="ignore"):
        rm = P.row_margins(res.series.eta)[:, 0, :]  # (N, m)
    rm = np.where(np.isfinite(rm), rm, np.inf)
    i, j = np.unravel_index(int(np.argmin(rm)), rm.shape)
    return {"row": int(j), "constraint": row_text(variant.scenario(sc), int(j)), "t_sample": float(res.series.t[i])}


class LadderMemo:
    """The controller-period ladders of one verdict's runs, each computed once (keyed by the run's
    position in the campaign)."""

    def __init__(self, sc: Scenario, variant: Variant):
        self.sc, self.variant, self._done = sc, variant, {}

    def __call__(self, cand: Candidate) -> PeriodLadder:
        key = (cand.simulations, cand.found_by)
        if key not in self._done:
            self._done[key] = case_ladder(self.sc, self.variant, cand.case)
        return self._done[key]


def exit_detail(sc: Scenario, variant: Variant, cand: Candidate, ladders: LadderMemo | None = None) -> dict:
    """One run, re-simulated for the evidence: margin (m), time, face, status, the halved-step margin
    and status, and its controller-period ladder (from ``ladders`` when given)."""
    case = cand.case
    fine = replay_run(sc, variant, case, refine=2)
    ladder = (ladders or LadderMemo(sc, variant))(cand)
    return {"margin": case["min_margin"], "t": case["t_min_margin"], "face": _face(sc, variant, case),
            "status": case["status"], "loop_broke": case["status"] != "ok", "message": case["message"],
            "robustness": cand.robustness, "found_by": cand.found_by, "simulations": cand.simulations,
            "period": variant.dt * variant.control_every,
            "halved_step_margin": float(fine.summary.min_margin[0]), "halved_step_status": fine.status[0].value,
            "period_ladder": ladder.to_json()}

