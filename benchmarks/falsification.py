"""Benchmark: simulations to the first counterexample of forward invariance of P_a, side by side.

Usage::

    nice -n 10 python benchmarks/falsification.py --anytime  # full run (5 seeds, budgets 100/300/1000/1500,
                                                             # several hours with the loop faults at 5 seeds): writes the results and the CSV
    python benchmarks/falsification.py --quick               # smoke run, under 2 minutes, writes nothing
    # the full run split over processes (one at a time on a shared machine), then merged:
    nice -n 10 python benchmarks/falsification.py --methods usv-verify uniform --part /tmp/a.json
    nice -n 10 python benchmarks/falsification.py --methods psy-taliro-uniform psy-taliro-dual-annealing --part /tmp/b.json
    python benchmarks/falsification.py --merge /tmp/a.json /tmp/b.json
    # new targets only, merged into the committed results (the old targets are read back, not rerun):
    nice -n 10 python benchmarks/falsification.py --targets NAME ... --part /tmp/new.json
    python benchmarks/falsification.py --merge benchmarks/falsification_results.json /tmp/new.json

``--ks`` and ``--hit-n`` change the baselines' control points and the points per arm of the hit rates. The
last four planted targets are faults with memory (:mod:`planted_faults`: replaced steps of the loop, run on
the numpy engine only, about ten times the cost of a simulation of the others on this machine).

Every method minimises the same robustness, :class:`usv_verify.analyses.objective.Objective`
(min over time of the signed margin to P_a; ``[-2, -1]`` for a broken closed loop;
an inadmissible initial state is repaired, or skipped and not counted), on the same 6 initial-state
coordinates (the family's :class:`InitialDomain` box) and the same 3 lever channels in [-1, 1].

Methods and configurations (``CONFIGS``):

* ``usv-verify``: :func:`usv_verify.analyses.multiscale.search` with its default arms
  (``default_arms(horizon, init)``: nine, the pulse train included) and ``deep_share=0`` (stops at the
  first counterexample); with ``--anytime`` (as measured) one run per seed at the largest budget, read
  at every budget like the baselines; without it one run per seed *and per budget* (its initial design
  is a share of the budget);
* ``psy-taliro-uniform/K``, ``psy-taliro-dual-annealing/K`` for K = 5, 10, 20, 40: PSY-TaLiRo 3.2 set
  up as its users would: ``TestOptions(tspan=(0, T), static_inputs={6 initial-state coordinates},
  signals={u1, u2, u3: SignalInput(control_points=[(-1, 1)] * K)})`` with the default signal factory
  (``pchip`` through K control points at ``linspace(0, T, K, endpoint=False)``), ``UniformRandom()`` or
  ``DualAnnealing(min_cost=0)``. The signal is sampled every :data:`GRID` s and held (:class:`PchipFamily`,
  checked against PSY-TaLiRo's own ``Signal.at_times`` on every run's first sample) and clipped to
  [-1, 1] (pchip overshoots only when extrapolating past the last control point);
* ``uniform/K``: plain uniform search of the piecewise-constant family with K segments
  (:class:`usv_verify.analyses.adversaries.PiecewiseFamily`).

The uniform methods' samples do not depend on the outcomes, so they are simulated in batches and the
first counterexample read off (the count PSY-TaLiRo's sequential loop would stop at); dual annealing is
PSY-TaLiRo's own ``staliro.staliro`` loop, one simulation per sample. A seed without a counterexample
counts as the budget in the median. The baselines' first-hit counts do not depend on the budget, so
their success at a smaller budget is read from the run at the largest one.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from scipy.interpolate import PchipInterpolator

from usv_verify.analyses.adversaries import InitialDomain, PiecewiseFamily, _FamilyBase, _check_horizon
from usv_verify.analyses.objective import Objective, extremal_points
from usv_verify.analyses.multiscale import arm_label, default_arms, search
from usv_verify.model.human import Joystick
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import get_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from planted_faults import FrozenIncrementalLever, GrowingGrace, TakeoverHoldoff, TapTakeBack  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "falsification_results.json"
ARCH = HERE / "falsification_arch.csv"
#: control points per lever channel of every baseline
KS = (5, 10, 20, 40)
#: sampling grid (s) of the interpolated PSY-TaLiRo signals (4 control periods of 2.5 ms)
GRID = 0.01
SEEDS = 5
BUDGETS = (100, 300, 1000, 1500)
HIT_SEED = 12345
HIT_N = (256, 128)  # uniform and extremal points per arm for the hit rates
METHODS = ("usv-verify", "psy-taliro-uniform", "psy-taliro-dual-annealing", "uniform")
PROPERTY = "G(margin_P_a >= 0 and closed loop defined)"


# -- the PSY-TaLiRo signal as a family of the suite ---------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class PchipFamily(_FamilyBase):
    """PSY-TaLiRo's default signal: per lever channel, ``pchip`` through ``n_points`` control values at
    ``linspace(0, horizon, n_points, endpoint=False)``, sampled every ``resolution`` s and held, clipped
    to [-1, 1]. ``D = 3 n_points + 6``; the lever coordinates are channel-major (u1's points, u2's, u3's)."""

    horizon: float = 15.0
    n_points: int = 10
    resolution: float = GRID
    init: InitialDomain = field(default_factory=InitialDomain)
    name: ClassVar[str] = "pchip"

    def __post_init__(self) -> None:
        _check_horizon(self)

    @property
    def lever_dimension(self) -> int:
        return 3 * self.n_points

    @property
    def control_times(self) -> np.ndarray:
        return np.linspace(0.0, self.horizon, self.n_points, endpoint=False)

    @property
    def grid(self) -> np.ndarray:
        return np.arange(int(math.ceil(self.horizon / self.resolution - 1e-9))) * self.resolution

    def signal_values(self, xl: np.ndarray) -> np.ndarray:
        """(B, N, 3) lever values on :attr:`grid` of the lever coordinates ``xl`` (B, 3 K)."""
        K = self.n_points
        out = np.empty((xl.shape[0], self.grid.size, 3))
        for c in range(3):
            out[:, :, c] = PchipInterpolator(self.control_times, xl[:, c * K:(c + 1) * K], axis=1)(self.grid)
        return np.clip(out, -1.0, 1.0)

    def _joystick(self, xl):
        return Joystick(kind="piecewise", times=self.grid, values=self.signal_values(xl))

    def describe(self) -> str:
        return (f"PSY-TaLiRo pchip signal, {self.n_points} control points per lever over {self.horizon:g} s, "
                f"sampled every {self.resolution:g} s; {self.init.describe()}; D = {self.dimension}")

    def _json_fields(self):
        return {"n_points": self.n_points, "resolution": self.resolution}

    def _lever_params(self, xl):
        return {"control_times": self.control_times.tolist(),
                "control_values": xl.reshape(3, self.n_points).T.tolist()}


# -- planted faults -----------------------------------------------------------------------------------

def thresholds(scale):
    """Switch thresholds b1, b2 scaled by ``scale`` (too small: the autonomy is called too late)."""
    def patch(sc):
        return dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * scale,
                                                                  b2=sc.switch.b2 * scale))
    return patch


def lever_gain(g):
    """A stronger lever: joystick gain times ``g`` (per channel if a triple)."""
    def patch(sc):
        return dataclasses.replace(sc, joystick_gain=sc.joystick_gain * np.asarray(g, dtype=float))
    return patch


def both(*patches):
    def patch(sc):
        for p in patches:
            sc = p(sc)
        return sc
    return patch


@dataclass(frozen=True)
class Target:
    name: str
    description: str
    scenario: str
    horizon: float
    variant: Variant
    kind: str  # "shipped", "planted" or "control" (a planted target's design without its fault)
    needs: str = ""  # what its counterexamples need, as measured by the hit rates
    init: InitialDomain = field(default_factory=InitialDomain)


def _targets() -> list[Target]:
    out = []
    for name in ("paper-fig3-pa1", "paper-fig3-pa2", "paper-fig4-pa3", "paper-fig4-pa4"):
        sc = get_scenario(name)
        out.append(Target(name, f"{name} as shipped, consistent reading, shipped period, horizon {sc.t_final:g} s",
                          name, float(sc.t_final), Variant(name="consistent"), "shipped"))
    out += PLANTED
    return out


PLANTED: list[Target] = []  # filled below (see the README for how they were chosen)


def family_of(method: str, K: int, t: Target):
    if method == "uniform":
        return PiecewiseFamily(horizon=t.horizon, n_segments=K, init=t.init)
    return PchipFamily(horizon=t.horizon, n_points=K, init=t.init)


def objective(t: Target, fam) -> Objective:
    return Objective(sc=get_scenario(t.scenario), family=fam, variant=t.variant)


# -- the methods --------------------------------------------------------------------------------------

class _Log:
    """Simulated rows in order: the first counterexample's 1-based index, the best robustness up to it."""

    def __init__(self, budget: int):
        self.budget, self.n, self.first, self.best, self.x = budget, 0, None, math.inf, None

    def absorb(self, ev) -> None:
        for k in np.flatnonzero(ev.simulated):
            if self.first is not None or self.n >= self.budget:
                return
            self.n += 1
            r = float(ev.robustness[k])
            if r < self.best:
                self.best, self.x = r, ev.x[k].tolist()
            if r < 0:
                self.first = self.n

    def result(self, seconds: float) -> dict:
        return {"first": self.first, "n": self.n, "seconds": round(seconds, 3), "robustness": self.best,
                "x": self.x if self.first is not None else None}


def run_uniform(t: Target, K: int, seed: int, budget: int, chunk: int = 256) -> dict:
    """Plain uniform search of the K-segment piecewise-constant family (numpy seed ``10_000 + seed``)."""
    fam = family_of("uniform", K, t)
    ob = objective(t, fam)
    rng = np.random.default_rng(10_000 + seed)
    log, t0 = _Log(budget), time.perf_counter()
    while log.first is None and log.n < budget:
        n = min(chunk, budget - log.n)
        log.absorb(ob(rng.uniform(-1.0, 1.0, (n, fam.dimension))))
    return log.result(time.perf_counter() - t0)


def _staliro_options(t: Target, K: int, seed: int, budget: int):
    import staliro
    from staliro.signals import SignalInput
    return staliro.TestOptions(
        tspan=(0.0, t.horizon), static_inputs={f"init{i}": (-1.0, 1.0) for i in range(6)},
        signals={f"u{c + 1}": SignalInput(control_points=[(-1.0, 1.0)] * K) for c in range(3)},
        iterations=budget, runs=1, seed=seed + 1)


def _to_unit(values, K: int) -> np.ndarray:
    """PSY-TaLiRo's sample (6 static values, then u1's K points, u2's, u3's) as a point of PchipFamily."""
    v = np.asarray(values, dtype=float)
    return np.concatenate([v[6:6 + 3 * K], v[:6]])


def _check_signals(fam: PchipFamily, inputs, x: np.ndarray) -> None:
    """The family's lever signal is PSY-TaLiRo's own (its ``pchip`` factory), up to the clip."""
    ours = fam.signal_values(x[None, :fam.lever_dimension])[0]
    for c in range(3):
        theirs = np.clip(np.asarray(inputs.signals[f"u{c + 1}"].at_times(fam.grid.tolist())), -1.0, 1.0)
        if not np.allclose(ours[:, c], theirs, atol=1e-9):
            raise AssertionError("PchipFamily does not reproduce PSY-TaLiRo's pchip signal")


def run_staliro(t: Target, K: int, seed: int, budget: int, kind: str) -> dict:
    """PSY-TaLiRo 3.2 on the pchip signal with K control points per lever.

    ``dual-annealing``: ``staliro.staliro(costfunc, DualAnnealing(min_cost=0.0), options)``, its own
    sequential loop. ``uniform``: PSY-TaLiRo's ``UniformRandom()`` driven with the run seed
    ``staliro.staliro`` would give it (``default_rng(options.seed).integers(0, 2**32 - 1)``) through its
    ``ObjFunc`` protocol with a batched ``eval_samples`` (without ``min_cost`` it asks for the whole budget
    in one call): the samples its loop draws, simulated in chunks until the first counterexample.
    """
    import staliro
    from staliro.optimizers import DualAnnealing, Optimizer, UniformRandom

    fam = family_of("psy-taliro", K, t)
    ob = objective(t, fam)
    opts = _staliro_options(t, K, seed, budget)
    log, t0, checked = _Log(budget), time.perf_counter(), []

    def check(inputs, x):
        if not checked:
            _check_signals(fam, inputs, x)
            checked.append(True)

    if kind == "uniform":
        class Batched:
            def eval_sample(self, sample):
                return self.eval_samples([sample])[0]

            def eval_samples(self, samples, chunk=256):
                samples = list(samples)
                check(opts.parse_sample(samples[0]), _to_unit(samples[0].values, K))
                out = []
                for i in range(0, len(samples), chunk):
                    if log.first is not None or log.n >= budget:
                        out += [math.inf] * (len(samples) - i)  # PSY-TaLiRo stops here (min_cost 0)
                        break
                    ev = ob(np.array([_to_unit(s.values, K) for s in samples[i:i + chunk]]))
                    log.absorb(ev)
                    out += [float(r) for r in ev.robustness]
                return out

        run_seed = int(np.random.default_rng(opts.seed).integers(0, 2**32 - 1, dtype=int))
        UniformRandom().optimize(Batched(), Optimizer.Params(seed=run_seed, budget=budget,
                                                             input_bounds=opts.intervals()))
    else:
        @staliro.costfunc
        def cost(inputs):
            x = _to_unit(inputs.sample.values, K)
            check(inputs, x)
            ev = ob(x[None])
            log.absorb(ev)
            return float(ev.robustness[0])

        staliro.staliro(cost, DualAnnealing(min_cost=0.0), opts)
    return log.result(time.perf_counter() - t0)


def run_usv(t: Target, seed: int, budget: int) -> dict:
    t0 = time.perf_counter()
    rep = search(get_scenario(t.scenario), t.variant, budget=budget, seed=seed, horizon=t.horizon,
                 arms=default_arms(t.horizon, init=t.init), deep_share=0.0)
    f = rep.first
    best = rep.deepest
    return {"first": None if f is None else f.simulation, "n": rep.n_simulations,
            "seconds": round(time.perf_counter() - t0, 3),
            "robustness": None if best is None else best.robustness,
            "x": None if f is None else f.case["x"], "arm": None if f is None else f.arm,
            "phase": None if f is None else f.phase}


def configs(method: str, ks=KS) -> list[str]:
    return ["default"] if method == "usv-verify" else [f"K{k}" for k in ks]


def run_config(t: Target, method: str, config: str, seed: int, budget: int) -> dict:
    if method == "usv-verify":
        return run_usv(t, seed, budget)
    K = int(config[1:])
    if method == "uniform":
        return run_uniform(t, K, seed, budget)
    if method == "psy-taliro-uniform":
        return run_staliro(t, K, seed, budget, "uniform")
    if method == "psy-taliro-dual-annealing":
        return run_staliro(t, K, seed, budget, "dual-annealing")
    raise ValueError(method)


# -- hit rates per arm / resolution -------------------------------------------------------------------

def hit_families(t: Target, ks=KS):
    fams = [(arm_label(f), f) for f in default_arms(t.horizon, init=t.init)]
    fams += [(f"uniform/K{k} (piecewise-constant)", family_of("uniform", k, t)) for k in ks]
    fams += [(f"psy-taliro/K{k} (pchip)", family_of("psy-taliro", k, t)) for k in ks]
    return fams


def hit_rates(t: Target, n_uniform: int, n_extremal: int, ks=KS) -> dict:
    """Exit rate of ``n_uniform`` uniform and ``n_extremal`` extremal points of each arm's box
    (numpy seed :data:`HIT_SEED`), simulated points only."""
    out = {}
    for label, fam in hit_families(t, ks):
        rng = np.random.default_rng(HIT_SEED)
        ob = objective(t, fam)
        row = {}
        for kind, n in (("uniform", n_uniform), ("extremal", n_extremal)):
            if n == 0:
                continue
            x = rng.uniform(-1.0, 1.0, (n, fam.dimension)) if kind == "uniform" else extremal_points(rng, n, fam.dimension)
            ev = ob(x)
            sim = ev.simulated
            row[kind] = {"n": int(sim.sum()), "exits": int((sim & (ev.robustness < 0)).sum())}
            row[kind]["rate"] = row[kind]["exits"] / max(row[kind]["n"], 1)
        out[label] = row
    return out


SMALL_INIT = InitialDomain(init_offset=(0.02, 0.02, 0.02), init_speed=(0.01, 0.01, 0.01))
PLANTED_HORIZON = 12.0
PLANTED += [
    Target("pa1-thresholds-x0.35", "P_a1, switch thresholds b1/b2 x0.35 (0.105/0.1575 m): the autonomy is "
           "called too late", "paper-fig3-pa1", PLANTED_HORIZON,
           Variant(name="thresholds-x0.35", patch=thresholds(0.35)), "planted", "coarse pushes"),
    Target("pa3-lever-x0.3-small-init", "P_a3 as shipped (falsified on the default domain), joystick gain x0.3, "
           "initial offsets <= 0.02, speeds <= 0.01", "paper-fig4-pa3", PLANTED_HORIZON,
           Variant(name="lever-x0.3", patch=lever_gain(0.3)), "planted", "coarse pushes", SMALL_INIT),
    Target("pa1-period-x16", "P_a1, controller/switch period 16 x 2.5 ms = 40 ms", "paper-fig3-pa1",
           PLANTED_HORIZON, Variant(name="period-x16", control_every=16), "planted", "medium resolution"),
    Target("pa4-period-x24", "P_a4 (open quadrant), controller/switch period 24 x 2.5 ms = 60 ms", "paper-fig4-pa4",
           PLANTED_HORIZON, Variant(name="period-x24", control_every=24), "planted", "coarse pushes"),
    Target("pa4-period-x40-lever-x0.3", "P_a4, period 40 x 2.5 ms = 100 ms and joystick gain x0.3",
           "paper-fig4-pa4", PLANTED_HORIZON,
           Variant(name="period-x40-lever-x0.3", control_every=40, patch=lever_gain(0.3)), "planted",
           "bang-bang levers"),
    Target("pa1-thresholds-x0.5", "P_a1, switch thresholds b1/b2 x0.5 (0.15/0.225 m)", "paper-fig3-pa1",
           PLANTED_HORIZON, Variant(name="thresholds-x0.5", patch=thresholds(0.5)), "planted", "bang-bang levers"),
]


def _loop_fault(name: str, fault, needs: str) -> Target:
    """A planted fault with memory (benchmarks/planted_faults.py) on P_a1 from the small initial domain.

    The unfaulted loop is not free of exits there (the control target ``pa1-small-init-unfaulted``): a
    method's success on a loop fault is the fault's only where its first counterexample comes much sooner
    than on the control, and replays as an exit of the faulted loop only (the benchmark's README)."""
    return Target(name, f"P_a1, small initial domain, {fault.description}", "paper-fig3-pa1", PLANTED_HORIZON,
                  Variant(name=fault.name, faults=fault.faults()), "planted", needs, SMALL_INIT)


# faults with memory: numpy engine only (see planted_faults.py), so about 10x the cost of a simulation above
PLANTED += [
    _loop_fault("pa1-hold-off-retriggered", TakeoverHoldoff(), "fine time structure"),
    _loop_fault("pa1-tap-take-back", TapTakeBack(), "fine time structure"),
    _loop_fault("pa1-lever-frozen-in-auto", FrozenIncrementalLever(), "closed-loop human"),
    _loop_fault("pa1-grace-growing", GrowingGrace(), "closed-loop human"),
    # the control of the four: the same design, domain and horizon without a fault
    Target("pa1-small-init-unfaulted", "P_a1, small initial domain, no fault: the loop faults' control",
           "paper-fig3-pa1", PLANTED_HORIZON, Variant(name="consistent"), "control", "", SMALL_INIT),
]


# -- summaries, goals, files --------------------------------------------------------------------------

def summarise(runs: dict, budgets) -> dict:
    """``runs``: budget (str) -> per-seed results (the baselines: one list, read at every budget)."""
    out = {}
    for b in budgets:
        rs = runs.get(str(b), runs.get(str(max(budgets))))
        firsts = [r["first"] if r["first"] is not None and r["first"] <= b else None for r in rs]
        out[str(b)] = {"firsts": firsts,
                       "median_simulations": float(np.median([b if f is None else f for f in firsts])),
                       "success_rate": float(np.mean([f is not None for f in firsts]))}
    top = runs[str(max(budgets))] if str(max(budgets)) in runs else next(iter(runs.values()))
    sims, secs = sum(r["n"] for r in top), sum(r["seconds"] for r in top)
    # "anytime": every budget read off the largest budget's runs (the baselines always; usv-verify where it
    # was run with --anytime); "separate": one search per budget
    reading = "separate" if all(str(b) in runs for b in budgets) and len(budgets) > 1 else "anytime"
    return {"budgets": out, "seeds_run": len(top), "budget_reading": reading,
            "median_simulations": out[str(max(budgets))]["median_simulations"],
            "success_rate": out[str(max(budgets))]["success_rate"], "simulations": sims,
            "seconds": round(secs, 2), "ms_per_simulation": round(1e3 * secs / max(sims, 1), 3),
            "first_arms": [r.get("arm") for r in top] if "arm" in top[0] else None}


def _key(s: dict, budgets):
    """Best configuration: smallest median at the largest budget, then the highest success at each budget
    from the largest down, then the smallest mean count."""
    bs = sorted(budgets, reverse=True)
    f = [max(budgets) if x is None else x for x in s["budgets"][str(max(budgets))]["firsts"]]
    return (s["median_simulations"], *[-s["budgets"][str(b)]["success_rate"] for b in bs], float(np.mean(f)))


def best_configs(ms: dict, budgets) -> dict:
    """Per baseline family (``psy-taliro``, ``uniform``), its best configuration by :func:`_key`."""
    B = max(budgets)
    best = {}
    for fam, names in (("psy-taliro", ("psy-taliro-uniform", "psy-taliro-dual-annealing")), ("uniform", ("uniform",))):
        cands = [(m, c, s) for m in names if m in ms for c, s in ms[m].items()]
        if not cands:
            continue
        m, c, s = min(cands, key=lambda mcs: _key(mcs[2], budgets))
        best[fam] = {"method": m, "config": c, "median_simulations": s["median_simulations"],
                     "success_rate": s["success_rate"], "censored": s["median_simulations"] >= B}
    return best


def goals(entry: dict, budgets) -> dict:
    ms = entry["methods"]
    if "usv-verify" not in ms:
        return {}
    usv = ms["usv-verify"]["default"]
    out = {}
    best = best_configs(ms, budgets)
    out["best"] = best
    u = usv["median_simulations"]
    for fam, factor in (("psy-taliro", 3.0), ("uniform", 10.0)):
        if fam not in best:
            continue
        o = best[fam]["median_simulations"]
        ratio = o / u if u > 0 else math.inf
        out[f"median_ratio_vs_{fam}"] = round(ratio, 3)
        out[f"median_{factor:g}x_vs_{fam}"] = bool(ratio >= factor)
        out[f"median_vs_{fam}_is_lower_bound"] = bool(best[fam]["censored"])
    # success at every budget >= every baseline configuration's (not only the best one's)
    worst = {}
    for b in budgets:
        theirs = max(s["budgets"][str(b)]["success_rate"] for m in ms if m != "usv-verify" for s in ms[m].values())
        worst[str(b)] = {"usv-verify": usv["budgets"][str(b)]["success_rate"], "best_baseline": theirs,
                         "met": bool(usv["budgets"][str(b)]["success_rate"] >= theirs)}
    out["success_at_budgets"] = worst
    out["success_met"] = all(w["met"] for w in worst.values())
    out["all_met"] = bool(out.get("median_3x_vs_psy-taliro") and out.get("median_10x_vs_uniform") and out["success_met"])
    return out


def run_part(targets, methods, seeds, budgets, ks, hit_n, progress, part, save, anytime=False):
    """Every (target, method) not already in ``part``; ``save(part)`` after each (the run can resume).
    ``anytime``: usv-verify too runs once, at the largest budget, read at every budget (as the baselines)."""
    for t in targets:
        e = part["targets"].setdefault(t.name, {"raw": {}})
        if any(hit_n) and "hit_rates" not in e:
            t0 = time.perf_counter()
            e["hit_rates"] = hit_rates(t, *hit_n, ks=ks)
            best = max(e["hit_rates"].items(), key=lambda kv: kv[1]["uniform"]["rate"])
            progress(f"{t.name}: hit rates done in {time.perf_counter() - t0:.0f} s (best uniform: {best[0]} "
                     f"{best[1]['uniform']['exits']}/{best[1]['uniform']['n']})")
            save(part)
        for m in methods:
            if m in e["raw"]:
                continue
            t0 = time.perf_counter()
            raw = {}
            for c in configs(m, ks):
                if m == "usv-verify" and not anytime:
                    raw[c] = {str(b): [run_config(t, m, c, s, b) for s in seeds] for b in budgets}
                else:
                    raw[c] = {str(max(budgets)): [run_config(t, m, c, s, max(budgets)) for s in seeds]}
                fs = [r["first"] for r in raw[c][str(max(budgets))]]
                progress(f"{t.name} / {m}/{c}: firsts {fs} ({time.perf_counter() - t0:.0f} s)")
            e["raw"][m] = raw
            save(part)
    return part


def _run_family(t: Target, method: str, config: str, run: dict):
    """The family whose unit box a run's counterexample ``x`` lives in."""
    if method == "usv-verify":
        return next(f for f in default_arms(t.horizon, init=t.init) if arm_label(f) == run["arm"])
    return family_of("uniform" if method == "uniform" else "psy-taliro", int(config[1:]), t)


def fault_or_background(t: Target, raw: dict, budgets) -> dict:
    """Each first counterexample of a loop-fault target replayed with and without the fault: a *fault*
    exit leaves only with it, a *background* exit leaves without it too (the control target's exits);
    per method/config the two counts, so that a success is credited to the fault only where it is."""
    clean = dataclasses.replace(t.variant, name="consistent", faults=None)
    sc = get_scenario(t.scenario)
    out = {}
    for m, cs in raw.items():
        for c, runs in cs.items():
            fault = background = 0
            for r in runs[str(max(budgets))]:
                if r.get("first") is None or r.get("x") is None:
                    continue
                fam = _run_family(t, m, c, r)
                x = np.asarray(r["x"], dtype=float)[None]
                with_fault = float(Objective(sc=sc, family=fam, variant=t.variant)(x).robustness[0])
                without = float(Objective(sc=sc, family=fam, variant=clean)(x).robustness[0])
                if with_fault >= 0:
                    raise RuntimeError(f"{t.name} {m}/{c}: a recorded counterexample does not replay ({with_fault})")
                fault, background = fault + (without >= 0), background + (without < 0)
            out[f"{m}/{c}"] = {"fault": fault, "background": background}
    return out


def merge(parts, targets, meta) -> tuple[dict, list]:
    budgets, seeds = meta["budgets"], meta["seeds"]
    res = {"description": "simulations to the first counterexample of forward invariance of P_a "
                          "(benchmarks/falsification.py; see benchmarks/README.md)",
           "seeds": seeds, "budgets": budgets, "control_points": meta["ks"], "pchip_grid_s": GRID,
           "hit_rate_points_per_arm": {"uniform": meta["hit_n"][0], "extremal": meta["hit_n"][1],
                                       "seed": HIT_SEED},
           "command": meta["command"],
           "machine": {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
                       "note": "2 cores shared with another developer's tests, run under nice -n 10, one process; "
                               "wall times are indicative"},
           "targets": []}
    rows = []
    for t in targets:
        e = {"name": t.name, "kind": t.kind, "description": t.description, "scenario": t.scenario,
             "horizon": t.horizon, "variant": t.variant.name, "control_every": t.variant.control_every,
             "init": t.init.describe(), "needs": t.needs, "methods": {}}
        raw_all = {}
        for p in parts:
            pe = p["targets"].get(t.name)
            if not pe:
                continue
            if "hit_rates" in pe:
                e["hit_rates"] = pe["hit_rates"]
            raw_all.update(pe["raw"])
        if not raw_all:
            continue
        for m in METHODS:
            if m not in raw_all:
                continue
            e["methods"][m] = {}
            for c, runs in raw_all[m].items():
                s = summarise(runs, budgets)
                s["runs"] = runs[str(max(budgets))]
                e["methods"][m][c] = s
                for seed, r in zip(seeds, runs[str(max(budgets))]):
                    # simulations: to the first counterexample (else all simulated); time: the whole run (s)
                    rows.append([t.name, PROPERTY, m, c, seed, r["first"] if r["first"] is not None else r["n"],
                                 r["seconds"],
                                 "" if r["robustness"] is None else f"{r['robustness']:.6g}",
                                 int(r["first"] is not None),
                                 "" if r["x"] is None else " ".join(f"{v:.6g}" for v in r["x"])])
        if "hit_rates" in e:  # the arm / resolution with the highest exit rate per kind of sample (None: no exit)
            hr = e["hit_rates"]
            e["hit_rate_points"] = {kind: max(h[kind]["n"] for h in hr.values() if kind in h)
                                    for kind in ("uniform", "extremal") if any(kind in h for h in hr.values())}
            e["winning_arm"] = {}
            for kind in ("uniform", "extremal"):
                if any(kind in h for h in hr.values()):
                    a = max(hr, key=lambda a: (hr[a].get(kind, {}).get("rate", -1), hr[a].get("uniform", {}).get("rate", -1)))
                    e["winning_arm"][kind] = a if hr[a][kind]["exits"] > 0 else None
        if t.variant.faults is not None:
            e["counterexamples"] = fault_or_background(t, raw_all, budgets)
        e["goals"] = goals(e, budgets) if t.kind != "control" else {}  # a control has no goal: it is the background
        res["targets"].append(e)
    met = [x["name"] for x in res["targets"] if x["goals"].get("all_met")]
    res["goals_met_on"] = met
    res["goals_not_met_on"] = [x["name"] for x in res["targets"] if x["goals"] and not x["goals"].get("all_met")]
    return res, rows


def part_from_results(res: dict) -> dict:
    """A part (what :func:`run_part` writes) from a results file, so that new targets can be merged into
    the committed results without rerunning the old ones: every method's runs at the largest budget as
    stored, and usv-verify's first-hit counts at the smaller budgets (its searches there are kept as
    ``{"first": ...}``: the summaries read nothing else of them)."""
    B = max(res["budgets"])
    targets = {}
    for e in res["targets"]:
        raw = {}
        for m, cfgs in e["methods"].items():
            raw[m] = {}
            for c, s in cfgs.items():
                runs = {str(B): s["runs"]}
                if m == "usv-verify":
                    for b in res["budgets"]:
                        if b != B:
                            runs[str(b)] = [{"first": f} for f in s["budgets"][str(b)]["firsts"]]
                raw[m][c] = runs
        targets[e["name"]] = {"raw": raw, **({"hit_rates": e["hit_rates"]} if "hit_rates" in e else {})}
    hr = res["hit_rate_points_per_arm"]
    meta = {"command": res["command"], "seeds": res["seeds"], "budgets": res["budgets"],
            "ks": res["control_points"], "hit_n": [hr["uniform"], hr["extremal"]]}
    return {"targets": targets, "meta": meta}


def _load_part(path: Path) -> dict:
    doc = json.loads(path.read_text())
    return part_from_results(doc) if isinstance(doc.get("targets"), list) else doc


def write(res, rows):
    RESULTS.write_text(json.dumps(res, indent=1) + "\n")
    with ARCH.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["system", "property", "method", "config", "seed", "simulations", "time", "robustness",
                    "falsified", "input"])
        w.writerows(rows)


def table(res) -> str:
    B = max(res["budgets"])
    lines = [f"{'target':28s} {'usv med':>8s} {'succ':>5s} | {'best psy-taliro':34s} {'med':>7s} {'succ':>5s} | "
             f"{'best uniform':12s} {'med':>7s} {'succ':>5s} | goals (3x psy, 10x unif, success)"]
    for e in res["targets"]:
        g = e.get("goals") or {}
        u = e["methods"].get("usv-verify", {}).get("default")
        bp, bu = g.get("best", {}).get("psy-taliro"), g.get("best", {}).get("uniform")
        fmt = lambda b: ("-", "-", "-") if b is None else (f"{b['method'].replace('psy-taliro-', '')}/{b['config']}",
                                                       f"{b['median_simulations']:g}", f"{b['success_rate']:.1f}")
        p, q = fmt(bp), fmt(bu)
        lines.append(f"{e['name']:28s} {u['median_simulations'] if u else float('nan'):8g} "
                     f"{u['success_rate'] if u else float('nan'):5.1f} | {p[0]:34s} {p[1]:>7s} {p[2]:>5s} | "
                     f"{q[0]:12s} {q[1]:>7s} {q[2]:>5s} | {g.get('median_3x_vs_psy-taliro')} "
                     f"{g.get('median_10x_vs_uniform')} {g.get('success_met')}")
    lines.append(f"(medians over seeds at budget {B}; a seed without a counterexample counts as {B})")
    return "\n".join(lines)


def _hit_cell(h: dict) -> str:
    return "/".join(str(h[k]["exits"]) if k in h else "-" for k in ("uniform", "extremal"))


def markdown(res) -> str:
    """The README's two tables from a results file: exit rates per arm, and the side by side."""
    B = max(res["budgets"])
    arms = []
    for e in res["targets"]:
        arms += [a for a in e.get("hit_rates", {}) if a not in arms]
    short = {a: a.replace("piecewise/", "pw").replace(" (piecewise-constant)", "").replace(" (pchip)", "")
             .replace("uniform/K", "pwc/K").replace("psy-taliro/K", "pchip/K") for a in arms}
    out = ["| target | n | " + " | ".join(short[a] for a in arms) + " |", "|---|---|" + "---|" * len(arms)]
    for e in res["targets"]:
        hr = e.get("hit_rates")
        if hr:
            n = "/".join(str(e["hit_rate_points"].get(k, 0)) for k in ("uniform", "extremal"))
            out.append(f"| {e['name']} | {n} | " + " | ".join(_hit_cell(hr[a]) if a in hr else "" for a in arms) + " |")
    out += ["", "| target | needs | usv-verify median | usv-verify success @" + "/".join(map(str, res["budgets"]))
            + " | best PSY-TaLiRo (median, success, seeds) | best uniform (median, success, seeds) | 3x PSY | 10x uniform | success |",
            "|---|---|---|---|---|---|---|---|---|"]

    def best(e, fam):
        # a control target has no goals: its best configurations are shown all the same
        b = best_configs(e["methods"], res["budgets"]).get(fam)
        if b is None:
            return "-"
        s = e["methods"][b["method"]][b["config"]]
        plus = "+" if b["median_simulations"] >= B else ""
        return (f"{b['method'].replace('psy-taliro-', 'psy-')}/{b['config']}: {b['median_simulations']:g}{plus}, "
                f"{b['success_rate']:.1f}, {s.get('seeds_run', len(s.get('runs', [])))}")

    for e in res["targets"]:
        u = e["methods"].get("usv-verify", {}).get("default")
        if u is None:
            continue
        g = e.get("goals") or {}
        succ = "/".join(f"{u['budgets'][str(b)]['success_rate']:.1f}" for b in res["budgets"])
        med = f"{u['median_simulations']:g}" + ("+" if u["median_simulations"] >= B else "")

        def ratio(fam, factor):
            if f"median_ratio_vs_{fam}" not in g:
                return "-"
            lb = ", lower bound" if g.get(f"median_vs_{fam}_is_lower_bound") else ""
            return f"{'yes' if g[f'median_{factor}x_vs_{fam}'] else 'no'} ({g[f'median_ratio_vs_{fam}']:.2g}x{lb})"
        if g:
            miss = [f"@{b}: {w['usv-verify']:.1f} < {w['best_baseline']:.1f}" for b, w in g["success_at_budgets"].items()
                    if not w["met"]]
            sc = "yes" if g["success_met"] else "no (" + ", ".join(miss) + ")"
        else:
            sc = "(control)"
        out.append(f"| {e['name']} | {e['needs'] or e['kind']} | {med} | {succ} | {best(e, 'psy-taliro')} | "
                   f"{best(e, 'uniform')} | {ratio('psy-taliro', 3)} | {ratio('uniform', 10)} | {sc} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke run: 2 targets, 2 seeds, K 5/20, budgets 30/100")
    ap.add_argument("--seeds", type=int, default=SEEDS)
    ap.add_argument("--budgets", type=int, nargs="+", default=list(BUDGETS))
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--targets", nargs="+", default=None, help="target names (default: all)")
    ap.add_argument("--part", type=Path, default=None,
                    help="write this process's raw part here instead of the results (resumes from it if present)")
    ap.add_argument("--markdown", type=Path, default=None, metavar="RESULTS",
                    help="print the README's tables from a results file (runs nothing)")
    ap.add_argument("--merge", type=Path, nargs="+", default=None,
                    help="merge parts (or a results file, e.g. the committed one) into the results")
    ap.add_argument("--ks", type=int, nargs="+", default=None, help=f"control points of the baselines (default {KS})")
    ap.add_argument("--anytime", action="store_true",
                    help="usv-verify runs once per seed at the largest budget, read at every budget (as the baselines)")
    ap.add_argument("--hit-n", type=int, nargs=2, default=None, metavar=("UNIFORM", "EXTREMAL"),
                    help=f"points per arm for the hit rates (default {HIT_N[0]} {HIT_N[1]})")
    args = ap.parse_args(argv)
    command = "python " + " ".join(["benchmarks/falsification.py"] + (sys.argv[1:] if argv is None else list(argv)))
    targets = _targets()

    def progress(msg):
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)

    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return 0
    if args.merge:
        parts = [_load_part(p) for p in args.merge]
        for p, path in zip(parts[1:], args.merge[1:]):
            # a part may run fewer seeds or other control points (each summary says how many seeds it has);
            # the budgets at which everything is read must be the same
            if p["meta"]["budgets"] != parts[0]["meta"]["budgets"] and not set(p["meta"]["budgets"]) <= {
                    max(parts[0]["meta"]["budgets"])}:
                ap.error(f"{path}: budgets {p['meta']['budgets']} differ from {args.merge[0]}'s "
                         f"{parts[0]['meta']['budgets']} (a part may only have the largest)")
        meta = dict(parts[0]["meta"])
        meta["command"] = {"parts": [p["meta"]["command"] for p in parts], "merge": command}
        res, rows = merge(parts, targets, meta)
        write(res, rows)
        print(table(res))
        return 0
    budgets, seeds, ks, hit_n = sorted(args.budgets), list(range(args.seeds)), KS, HIT_N
    if args.quick:
        by = {t.name: t for t in targets}
        targets = [by["pa1-thresholds-x0.35"], by["pa4-period-x24"]]
        seeds, budgets, ks, hit_n = [0, 1], [30, 100], (5, 20), (32, 0)
    if args.targets:
        unknown = sorted(set(args.targets) - {t.name for t in targets})
        if unknown:
            ap.error(f"unknown targets {unknown}; known: {[t.name for t in targets]}")
        targets = [t for t in targets if t.name in args.targets]
    if args.hit_n is not None:
        hit_n = tuple(args.hit_n)
    if args.ks is not None:
        ks = tuple(sorted(args.ks))
    meta = {"command": command, "seeds": seeds, "budgets": budgets, "ks": list(ks), "hit_n": list(hit_n),
            "methods": args.methods, "anytime": args.anytime}
    part = {"targets": {}, "meta": meta}
    if args.part is not None and args.part.exists():
        part = json.loads(args.part.read_text())
        progress(f"resuming from {args.part}")

    def save(p):
        if args.part is not None:
            args.part.write_text(json.dumps(p) + "\n")

    t0 = time.perf_counter()
    run_part(targets, args.methods, seeds, budgets, ks, hit_n, progress, part, save, anytime=args.anytime)
    progress(f"done in {time.perf_counter() - t0:.0f} s")
    if args.part is not None and not args.quick:
        return 0
    res, rows = merge([part], targets, meta)
    if not args.quick:
        write(res, rows)
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
