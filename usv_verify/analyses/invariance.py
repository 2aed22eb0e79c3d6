"""Forward invariance of P_a under the shared switch (Theorem 3.1): shared vocabulary and the first search.

The claims search with :mod:`usv_verify.analyses.falsify` over the families of
:mod:`usv_verify.analyses.adversaries`; from this module they use :class:`Variant` (the reading
under test) and :func:`in_safe_set` (Theorem 3's premise). The rest below --
the open-loop five-segment domain and its uniform / Hypothesis / differential-evolution search,
``campaign`` and ``random_campaign`` -- is the earlier search, kept for
``benchmarks/falsifier_efficiency.py`` and the executor tests (it is what the new falsifier was
measured against); no claim uses it.

The quantitative robustness of one closed-loop run is the minimum over time of
the signed margin to P_a (:meth:`Polytope.signed_margin`, positive inside).
A run *refutes* invariance when that minimum is negative, or when the shared
closed loop stops being defined (status other than ``ok``: the autonomy's
precondition fails at a handover, its barrier is breached, or the state
diverges).

Three searches, all batched (one simulation advances a whole batch):

1. uniform random joystick sequences and initial states in R_s;
2. Hypothesis over the same domain, steered by ``hypothesis.target`` towards
   the smallest margin of each batch;
3. scipy's ``differential_evolution`` with ``vectorized=True``: each
   generation's population is one batched simulation.

Sound handling of the switch. The margin is evaluated after every plant step
(``dt = 2.5 ms`` by default); between steps the vessel moves at most
``dt * max|V|``, which is reported as the inter-step slack. A verdict is
confirmed by re-simulating the decisive run with the plant step halved and the
controller period kept: a counterexample that does not survive halving is
``inconclusive``, and a smallest margin that changes sign is re-decided on the
finer run.

The domain: piecewise-constant joystick sequences of ``n_segments`` equal
segments (dwell ``horizon / n_segments``), levers in ``[-1, 1]^3``; initial
states ``eta0 = eta_d(0) + delta`` with ``|delta_i| <= init_offset`` and
``|V0_i| <= init_speed``, kept only when inside P_a and in R_s (every group
safe, eq. 20) -- the premise of Theorem 2.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from usv_verify import _validate as v
from usv_verify.model.constraints import constraint_groups
from usv_verify.errors import InvalidParameter
from usv_verify.model.human import Joystick
from usv_verify.scenarios.shipped import Scenario
from usv_verify.model.shared import BlendLaw, row_conditions
from usv_verify.sim.executor import Executor, chunk_size_for, positive_int
from usv_verify.sim.simulator import ClockMode, Mode, Problem, SimOptions, SimResult, Status, simulate
from usv_verify.model.plant import body_to_earth

__all__ = [
    "AdversaryDomain",
    "Variant",
    "Candidates",
    "RunOutcome",
    "SearchReport",
    "sample_candidates",
    "paper_case",
    "evaluate",
    "falsify",
    "campaign",
    "evaluate_variants",
    "evaluate_pairs",
    "replay_witness",
    "random_campaign",
]


@dataclass(frozen=True, kw_only=True)
class AdversaryDomain:
    """What the adversarial human may do (units: s, m, rad, m/s, rad/s)."""

    horizon: float = 15.0
    n_segments: int = 5
    init_offset: tuple[float, float, float] = (0.1, 0.1, 0.1)
    init_speed: tuple[float, float, float] = (0.05, 0.05, 0.05)

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon", v.positive("horizon", self.horizon))
        if not isinstance(self.n_segments, int) or self.n_segments < 1:
            raise InvalidParameter("n_segments", self.n_segments, "must be an integer >= 1")
        for key in ("init_offset", "init_speed"):
            arr = v.finite_array(key, getattr(self, key), (3,))
            if np.any(arr < 0):
                raise InvalidParameter(key, arr.tolist(), "entries must be >= 0")
            object.__setattr__(self, key, tuple(float(x) for x in arr))

    @property
    def dwell(self) -> float:
        return self.horizon / self.n_segments

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_segments) * self.dwell

    def describe(self) -> str:
        return (f"piecewise-constant joystick, {self.n_segments} segments of {self.dwell:g} s, levers in "
                f"[-1, 1]^3, horizon {self.horizon:g} s; eta0 = eta_d(0) + delta, |delta| <= "
                f"{list(self.init_offset)}, |V0| <= {list(self.init_speed)}, eta0 in P_a and in R_s")

    @property
    def dimension(self) -> int:
        return 3 * self.n_segments + 6


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which reading of the shared law is under test, and robustness modifications."""

    name: str = "consistent"
    mode: Mode = Mode.SHARED
    clock: ClockMode = ClockMode.RESTART
    blend: BlendLaw = BlendLaw.CONSISTENT
    dt: float = 0.0025
    control_every: int = 1
    patch: Callable[[Scenario], Scenario] | None = None

    def options(self, horizon: float, *, refine: int = 1) -> SimOptions:
        return SimOptions(t_final=horizon, dt=self.dt / refine, control_every=self.control_every * refine,
                          clock=self.clock, blend=self.blend, keep_series=False)

    def scenario(self, sc: Scenario) -> Scenario:
        return sc if self.patch is None else self.patch(sc)


@dataclass(frozen=True)
class Candidates:
    """A batch of adversarial cases: ``eta0``, ``V0`` (B, 3) and lever values (B, K, 3)."""

    eta0: np.ndarray
    V0: np.ndarray
    levers: np.ndarray

    @property
    def batch(self) -> int:
        return self.eta0.shape[0]

    def take(self, rows) -> "Candidates":
        return Candidates(self.eta0[rows], self.V0[rows], self.levers[rows])

    def row(self, i: int) -> dict[str, Any]:
        return {"eta0": self.eta0[i].tolist(), "V0": self.V0[i].tolist(), "levers": self.levers[i].tolist()}


def in_safe_set(sc: Scenario, eta: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``(eta, V) in R_s`` (every group safe, eq. 20) and ``eta`` in P_a, shape (B,)."""
    P = sc.polytope
    groups = constraint_groups(P)
    rs, rd = row_conditions(P.values(eta), body_to_earth(eta[:, 2], V) @ P.S.T, sc.switch)
    safe = rs[:, groups.rows].all(axis=-1).all(axis=-1) & ~rd[:, groups.rows].any(axis=-1).any(axis=-1)
    return safe & (P.signed_margin(eta) > 0)


def decode(sc: Scenario, domain: AdversaryDomain, x: np.ndarray) -> Candidates:
    """Map points of the unit box ``[-1, 1]^D`` (rows of ``x``) to candidates."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    K = domain.n_segments
    levers = np.clip(x[:, : 3 * K].reshape(-1, K, 3), -1.0, 1.0)
    delta = x[:, 3 * K: 3 * K + 3] * np.asarray(domain.init_offset)
    vel = x[:, 3 * K + 3: 3 * K + 6] * np.asarray(domain.init_speed)
    eta_d0, _ = sc.reference.evaluate(0.0)
    return Candidates(eta0=eta_d0[0] + delta, V0=vel, levers=levers)


def paper_case(sc: Scenario, domain: AdversaryDomain) -> Candidates:
    """The scenario's own initial state and joystick, sampled onto the segment grid."""
    levers = np.stack([sc.joystick.evaluate(float(t))[0] for t in domain.times])[None]
    return Candidates(eta0=sc.eta0[None], V0=sc.V0[None], levers=levers)


def sample_candidates(sc: Scenario, domain: AdversaryDomain, n: int, rng: np.random.Generator,
                      max_tries: int = 50) -> Candidates:
    """``n`` uniform candidates whose initial state is in P_a and in R_s (rejection sampling)."""
    chunks, have = [], 0
    for _ in range(max_tries):
        cand = decode(sc, domain, rng.uniform(-1.0, 1.0, (max(2 * n, 8), domain.dimension)))
        ok = in_safe_set(sc, cand.eta0, cand.V0)
        if ok.any():
            chunks.append(cand.take(np.flatnonzero(ok)))
            have += int(ok.sum())
        if have >= n:
            break
    if have < n:
        raise InvalidParameter("init_offset", domain.init_offset,
                               f"only {have} of {n} sampled initial states are in R_s; shrink the domain")
    return Candidates(*(np.concatenate([getattr(c, f) for c in chunks])[:n] for f in ("eta0", "V0", "levers")))


@dataclass(frozen=True)
class RunOutcome:
    """Per-candidate outcome of one batched simulation."""

    robustness: np.ndarray  # min signed margin over time (m or rad); -inf-like for a broken loop
    min_margin: np.ndarray
    status: tuple[Status, ...]
    messages: tuple[str, ...]
    t_min: np.ndarray
    max_speed: np.ndarray
    handovers: np.ndarray

    @property
    def refuted(self) -> np.ndarray:
        return (self.min_margin < 0) | np.array([s is not Status.OK for s in self.status])


def _problem(sc: Scenario, domain: AdversaryDomain, cand: Candidates, names=None) -> Problem:
    joystick = Joystick(kind="piecewise", times=domain.times, values=cand.levers)
    B = cand.batch
    return sc.problem(eta0=cand.eta0, V0=cand.V0, joystick=joystick,
                      names=names or tuple(f"{sc.name}#{i}" for i in range(B)))


def evaluate(sc: Scenario, domain: AdversaryDomain, variant: Variant, cand: Candidates,
             refine: int = 1) -> RunOutcome:
    """Simulate every candidate (one batch) and return its robustness."""
    return evaluate_variants(sc, domain, [variant], cand, refine=refine)[0]


def batchable(variants: list[Variant]) -> bool:
    """Variants that differ only in mode, clock and blend law run in one batched simulation."""
    v0 = variants[0]
    return all(v.patch is None and v.dt == v0.dt and v.control_every == v0.control_every for v in variants)


def evaluate_variants(sc: Scenario, domain: AdversaryDomain, variants: list[Variant], cand: Candidates,
                      refine: int = 1) -> list[RunOutcome]:
    """Every candidate under every variant; one batched simulation when :func:`batchable`."""
    if len(variants) > 1 and not batchable(variants):
        return [evaluate_variants(sc, domain, [v], cand, refine)[0] for v in variants]
    nv = len(variants)
    tiled = Candidates(np.tile(cand.eta0, (nv, 1)), np.tile(cand.V0, (nv, 1)), np.tile(cand.levers, (nv, 1, 1)))
    return _run_rows(sc, domain, [v for v in variants for _ in range(cand.batch)], tiled, refine, nv)


def evaluate_pairs(sc: Scenario, domain: AdversaryDomain, variants: list[Variant], cases: list[dict],
                   refine: int = 1) -> list[RunOutcome]:
    """Case ``k`` under variant ``k`` (one row each), batched when :func:`batchable`."""
    if not batchable(variants):
        return [replay_witness(sc, domain, v, c, refine) for v, c in zip(variants, cases)]
    cand = Candidates(eta0=np.array([c["eta0"] for c in cases], dtype=float),
                      V0=np.array([c["V0"] for c in cases], dtype=float),
                      levers=np.array([c["levers"] for c in cases], dtype=float))
    return _run_rows(sc, domain, list(variants), cand, refine, len(variants))


def _simulate(problem, modes, options, clocks, blends) -> SimResult:
    """One batched simulation in this process (a campaign is split over workers by its caller, with an
    explicit executor: :func:`random_campaign`, or the falsifier's parts in
    :func:`usv_verify.claims.invariance_claims.run_campaign`)."""
    return simulate(problem, modes, options, clocks=clocks, blends=blends)


def _run_rows(sc, domain, row_variants: list[Variant], cand: Candidates, refine: int, n_out: int):
    """One simulation with a variant per row; the outcome split into ``n_out`` equal blocks."""
    v0 = row_variants[0]
    res: SimResult = _simulate(
        _problem(v0.scenario(sc), domain, cand), [v.mode for v in row_variants],
        v0.options(domain.horizon, refine=refine),
        [v.clock for v in row_variants], [v.blend for v in row_variants])
    nv, B = n_out, cand.batch // n_out
    s = res.summary
    broken = np.array([st is not Status.OK for st in res.status])
    # a broken closed loop counts as a violation of depth 1 (m): it is ranked first
    rob = np.where(broken, np.minimum(s.min_margin, -1.0), s.min_margin)
    whole = RunOutcome(robustness=rob, min_margin=s.min_margin, status=res.status, messages=res.messages,
                       t_min=s.t_min_margin, max_speed=s.max_speed, handovers=s.handovers)
    return [_slice_outcome(whole, slice(k * B, (k + 1) * B)) for k in range(nv)]


@dataclass
class SearchReport:
    """Everything a falsification campaign saw (the claim turns it into a verdict)."""

    n_trajectories: int = 0
    n_simulations: int = 0
    best_robustness: float = math.inf
    best_case: dict[str, Any] | None = None
    best_phase: str = ""
    first_violation_at: int | None = None  # trajectories simulated until the first violation
    margins: list[float] = field(default_factory=list)  # min margin of every trajectory (for histograms)
    phases: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    refined: "RunOutcome | None" = None  # the decisive case re-run with the plant step halved

    def absorb(self, phase: str, cand: Candidates, out: RunOutcome) -> None:
        self.n_simulations += 1
        self.phases[phase] = self.phases.get(phase, 0) + cand.batch
        i = int(np.argmin(out.robustness))
        if self.first_violation_at is None and out.refuted.any():
            self.first_violation_at = self.n_trajectories + int(np.flatnonzero(out.refuted)[0]) + 1
        self.n_trajectories += cand.batch
        self.margins.extend(float(m) for m in out.min_margin)
        if out.robustness[i] < self.best_robustness:
            self.best_robustness = float(out.robustness[i])
            self.best_phase = phase
            self.best_case = {**cand.row(i), "min_margin": float(out.min_margin[i]),
                              "t_min_margin": float(out.t_min[i]), "status": out.status[i].value,
                              "message": out.messages[i], "handovers": int(out.handovers[i])}

    @property
    def violated(self) -> bool:
        return self.best_robustness < 0


def falsify(sc: Scenario, domain: AdversaryDomain, variant: Variant, *, n_random: int, batch: int,
            hypothesis_batches: int, de_generations: int, seed: int,
            stop_at_first: bool = True, progress: Callable[[str], None] | None = None) -> SearchReport:
    """Run the three searches in turn (stopping at the first violation if asked)."""
    t0 = time.perf_counter()
    rep = SearchReport()
    rng = np.random.default_rng(seed)

    def note(msg):
        if progress is not None:
            progress(msg)

    # 0. the scenario's own case (the paper's human input, e.g. Fig. 3's red line)
    own = paper_case(sc, domain)
    rep.absorb("paper", own, evaluate(sc, domain, variant, own))
    if stop_at_first and rep.violated:
        rep.seconds = time.perf_counter() - t0
        return rep

    # 1. uniform random
    done = 0
    while done < n_random:
        cand = sample_candidates(sc, domain, min(batch, n_random - done), rng)
        rep.absorb("random", cand, evaluate(sc, domain, variant, cand))
        done += cand.batch
        note(f"random {done}/{n_random}, best margin {rep.best_robustness:.3g}")
        if stop_at_first and rep.violated:
            rep.seconds = time.perf_counter() - t0
            return rep

    # 2. Hypothesis, targeted at the smallest margin of each batch
    if hypothesis_batches > 0:
        _hypothesis_search(sc, domain, variant, rep, batch, hypothesis_batches, seed, stop_at_first)
        note(f"hypothesis, best margin {rep.best_robustness:.3g}")
        if stop_at_first and rep.violated:
            rep.seconds = time.perf_counter() - t0
            return rep

    # 3. differential evolution, vectorized: one batched simulation per generation
    if de_generations > 0:
        _de_search(sc, domain, variant, rep, batch, de_generations, seed, stop_at_first)
        note(f"differential evolution, best margin {rep.best_robustness:.3g}")
    rep.seconds = time.perf_counter() - t0
    return rep


def _slice_outcome(out: RunOutcome, r: slice) -> RunOutcome:
    return RunOutcome(robustness=out.robustness[r], min_margin=out.min_margin[r], status=out.status[r],
                      messages=out.messages[r], t_min=out.t_min[r], max_speed=out.max_speed[r],
                      handovers=out.handovers[r])


def campaign(sc: Scenario, domain: AdversaryDomain, variants: list[Variant], *, n_random: int, batch: int,
             hypothesis_batches: int, de_generations: int, seed: int) -> dict[str, SearchReport]:
    """:func:`falsify` for several variants at once.

    The paper case and the uniform random candidates are the same for every
    variant and run in one batched simulation (rows = variants x candidates);
    the adaptive searches (Hypothesis, differential evolution) then run for
    each variant that is still unrefuted. Each report is what :func:`falsify`
    with ``stop_at_first=True`` would give for that variant on the same seed,
    except that the random phase is not cut short at the first violation.
    """
    t0 = time.perf_counter()
    reports = {v.name: SearchReport() for v in variants}
    rng = np.random.default_rng(seed)
    own = paper_case(sc, domain)
    chunks = []
    done = 0
    while done < n_random:
        chunks.append(sample_candidates(sc, domain, min(batch, n_random - done), rng))
        done += chunks[-1].batch
    groups = [variants] if batchable(variants) else [[v] for v in variants]
    for k, cand in enumerate(chunks or [None]):
        # the paper's own case rides along with the first random chunk (one simulation)
        lead = own if k == 0 else None
        both = cand if lead is None else (lead if cand is None else Candidates(
            np.concatenate([lead.eta0, cand.eta0]), np.concatenate([lead.V0, cand.V0]),
            np.concatenate([lead.levers, cand.levers])))
        for group in groups:
            live = [var for var in group if not reports[var.name].violated]
            if not live:
                continue
            for var, out in zip(live, evaluate_variants(sc, domain, live, both)):
                if lead is not None:  # keep the phases apart in the report
                    n0 = lead.batch
                    reports[var.name].absorb("paper", lead, _slice_outcome(out, slice(0, n0)))
                    if both.batch > n0:
                        reports[var.name].absorb("random", cand, _slice_outcome(out, slice(n0, None)))
                else:
                    reports[var.name].absorb("random", cand, out)
    for var in variants:
        rep = reports[var.name]
        if not rep.violated and hypothesis_batches > 0:
            _hypothesis_search(sc, domain, var, rep, batch, hypothesis_batches, seed, True)
        if not rep.violated and de_generations > 0:
            _de_search(sc, domain, var, rep, batch, de_generations, seed, True)
    # confirm every decisive case with the plant step halved, in one batched simulation
    cases = [reports[var.name].best_case for var in variants]
    for var, out in zip(variants, evaluate_pairs(sc, domain, variants, cases, refine=2)):
        reports[var.name].refined = out
    for var in variants:
        reports[var.name].seconds = time.perf_counter() - t0
    return reports


class _Found(Exception):
    pass


def _hypothesis_search(sc, domain, variant, rep, batch, n_batches, seed, stop_at_first):
    from hypothesis import HealthCheck, Phase, given, settings, target
    from hypothesis import seed as hseed
    from hypothesis import strategies as st

    D = domain.dimension
    unit = st.floats(-1.0, 1.0, allow_nan=False)
    rows = st.lists(st.lists(unit, min_size=D, max_size=D), min_size=batch, max_size=batch)

    @settings(max_examples=n_batches, deadline=None, database=None, derandomize=False,
              phases=[Phase.generate, Phase.target],
              suppress_health_check=list(HealthCheck))
    @hseed(seed)
    @given(rows)
    def search(x):
        x = np.asarray(x)
        # Hypothesis starts from its minimal example (every row zero) and repeats rows while it
        # shrinks: simulate each distinct row once
        _, first = np.unique(x, axis=0, return_index=True)
        cand = decode(sc, domain, x[np.sort(first)])
        ok = in_safe_set(sc, cand.eta0, cand.V0)
        if not ok.any():
            return
        cand = cand.take(np.flatnonzero(ok))
        out = evaluate(sc, domain, variant, cand)
        rep.absorb("hypothesis", cand, out)
        target(-float(np.min(out.robustness)), label="minus min margin")
        if stop_at_first and out.refuted.any():
            raise _Found

    try:
        search()
    except _Found:
        pass


def _de_search(sc, domain, variant, rep, batch, generations, seed, stop_at_first):
    from scipy.optimize import differential_evolution

    D = domain.dimension

    def cost(xT):  # vectorized: xT has shape (D, S)
        cand = decode(sc, domain, xT.T)
        ok = in_safe_set(sc, cand.eta0, cand.V0)
        values = np.full(cand.batch, 10.0)  # outside R_s at t = 0: not a valid case
        if ok.any():
            idx = np.flatnonzero(ok)
            sub = cand.take(idx)
            out = evaluate(sc, domain, variant, sub)
            rep.absorb("differential-evolution", sub, out)
            values[idx] = out.robustness
            if stop_at_first and out.refuted.any():
                raise _Found
        return values

    popsize = max(1, batch // D)
    try:
        differential_evolution(cost, bounds=[(-1.0, 1.0)] * D, vectorized=True, updating="deferred",
                               popsize=popsize, maxiter=generations, seed=seed, polish=False, tol=0.0,
                               init="latinhypercube")
    except _Found:
        pass


def replay_witness(sc: Scenario, domain: AdversaryDomain, variant: Variant, case: dict,
                   refine: int = 1) -> RunOutcome:
    """Re-simulate one witness case (batch of one), optionally with the plant step refined."""
    cand = Candidates(eta0=np.atleast_2d(case["eta0"]), V0=np.atleast_2d(case["V0"]),
                      levers=np.asarray(case["levers"], dtype=float)[None])
    return evaluate(sc, domain, variant, cand, refine=refine)


# -- distributed random search -----------------------------------------------------------------

def _evaluate_chunk(sc, domain, variants, cand):
    return evaluate_variants(sc, domain, list(variants), cand)


def _refine_cases(sc, domain, variants, cases):
    return evaluate_pairs(sc, domain, list(variants), cases, refine=2)


def random_campaign(scenario, domain, variants, *, n_random: int, chunk_size: int | None, seed: int,
                    executor: "Executor", include_paper: bool = False, refine: bool = True) -> dict:
    """The uniform random search of :func:`usv_verify.analyses.invariance.campaign`, chunked over ``executor``.

    The ``n_random`` candidates are drawn in this process from
    ``np.random.default_rng(seed)`` (one :func:`~usv_verify.analyses.invariance.sample_candidates`
    call, so they do not depend on the chunking); each chunk of ``chunk_size``
    candidates is evaluated under every variant in one task
    (:func:`~usv_verify.analyses.invariance.evaluate_variants`), and the outcomes are
    absorbed into one :class:`~usv_verify.analyses.invariance.SearchReport` per variant
    in candidate order. So the smallest margin, the best case,
    ``first_violation_at``, ``margins`` and the phases are the same for any
    chunk size, executor and worker count (``n_simulations`` counts the chunks).
    Unlike :func:`campaign`, the random phase of a variant is not cut short
    once it is violated, and there is no Hypothesis / differential-evolution
    phase (they are sequential).

    ``include_paper``: the scenario's own case is absorbed first (phase
    ``"paper"``, one more task), as :func:`campaign` does. ``refine``: the
    decisive case of every variant is re-run with the plant step halved (one
    more task) and stored in ``report.refined``, so that
    :func:`~usv_verify.claims.invariance_claims.invariance_verdict` needs no
    further simulation. Returns ``{variant.name: SearchReport}``.
    """
    t0 = time.perf_counter()
    variants = list(variants)
    if not variants:
        raise InvalidParameter("variants", variants, "needs at least one variant")
    names = [var.name for var in variants]
    if len(set(names)) != len(names):
        raise InvalidParameter("variants", names, "variant names must be distinct")
    n_random = positive_int("n_random", n_random)
    size = chunk_size_for(chunk_size, n_random, executor)
    cand = sample_candidates(scenario, domain, n_random, np.random.default_rng(seed))
    chunks = [("random", cand.take(slice(i, i + size))) for i in range(0, n_random, size)]
    if include_paper:
        chunks.insert(0, ("paper", paper_case(scenario, domain)))
    n = len(chunks)
    outs = executor.map(_evaluate_chunk, [scenario] * n, [domain] * n, [variants] * n, [c for _, c in chunks])
    reports = {var.name: SearchReport() for var in variants}
    for (phase, c), per_variant in zip(chunks, outs):
        for var, out in zip(variants, per_variant):
            reports[var.name].absorb(phase, c, out)
    if refine:
        fine, = executor.map(_refine_cases, [scenario], [domain], [variants],
                             [[reports[var.name].best_case for var in variants]])
        for var, out in zip(variants, fine):
            reports[var.name].refined = out
    seconds = time.perf_counter() - t0
    for rep in reports.values():
        rep.seconds = seconds
    return reports
