"""What the autonomy does once it has the vessel: hand-over states, autonomy-only holds, effort and dwell.

Theorem 3's argument is that the switch hands the vessel to the autonomy near a face and the autonomy
keeps it in P_a. This module measures that step on its own:

1. **Hand-over states** (:func:`collect_handovers`). The shared-mode trajectories of a scenario (its
   own case, and a sample of the invariance search's human inputs: the families it is given, decoded
   from seeded uniform points of their unit boxes, initial states repaired into P_a and R_s) run in
   the numpy engine with a subclass of its loop (:class:`_SnapshotLoop`) that snapshots, at every
   engagement of the autonomy, the full state: time, eta, V, the reference, the controller state
   before and after the engagement (filter ``alpha_c``, ``kappa_hat``, ``Mhat'``, the envelope's clock
   origin and restarted widths) and the switch state. It also records how long each engagement holds
   (until the switch hands back; censored at the horizon). The same loop with the same records runs
   compiled (:mod:`usv_verify.sim.compiled_snapshots`, the compiled engine's phases) wherever the compiled
   engine can run the trajectories and no engine is forced; the two agree to rounding.
2. **Holds** (:func:`hold_sampled`). From each hand-over state (and from perturbations of it,
   :func:`perturb`) the switch is held on the autonomy (k = 0, ``Mode.AUTO`` with the snapshot's
   controller state installed by the subclass :class:`_HoldLoop`) for ``hold`` seconds, or until the
   vessel is back in R_s and settled on its reference (``|e_eta| <= psi_inf`` and ``|J V - eta_d_dot| <=
   psi_inf_V`` per DOF, the design's steady-state widths: passing through the reference at speed is not
   settled; the metrics stop there). The margin to
   P_a is evaluated after every plant step. The rows of a batch start at different hand-over times: each
   row's reference (and a disturbance) is shifted to its own clock, the envelope clock origin with it.
   Compiled (:mod:`usv_verify.sim.compiled_sampled`) where it can (no disturbance, no path kept, no
   engine forced), else the numpy loop.
3. **Continuous time** (:func:`hold_continuous`). The same hold integrated by DOP853 (rtol 1e-8) with
   the controller evaluated inside the right-hand side (the continuous controller of the theorems; the
   21-state loop of :class:`usv_verify.sim.continuous.ClosedLoop`), the first exit located by an event:
   compiled (:mod:`usv_verify.sim.compiled_holds`: scipy's DOP853 step for step, events on its dense
   output) or, as the reference, ``solve_ivp`` (``integrator="solve_ivp"``).
4. **Readings** (:mod:`usv_verify.model.handover_readings`, none of them the paper's) are applied from the
   hand-over on: the controller state is re-engaged from the snapshot's pre-engagement state under the
   reading's design and reference.
5. **Dwell** (:func:`dwell_ladder`): the autonomy's hold durations from the switch series of the same
   trajectories at a ladder of controller periods (plant step cut with it).

Everything is taken from the :class:`~usv_verify.scenarios.scenario.Scenario`: set, switch, design,
plant, disturbance, actuator limits (CyberShip II's default when the file has none), plant step,
controller period and horizon.

Size (about 940 lines): one pipeline, hand-over states -> engagement -> holds -> effort and dwell, whose
stages share the private loop subclasses and outcome types. Its seams are visible (states
:func:`collect_handovers`, holds :func:`hold_sampled`/:func:`hold_continuous`, dwell
:func:`dwell_ladder`); splitting it into a package along them is open work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from usv_verify.analyses.adversaries import repair
from usv_verify.model.constraints import constraint_groups
from usv_verify.model.plant import body_to_earth
from usv_verify.model.shared import row_conditions
from usv_verify.errors import InvalidChoice, InvalidParameter, coerce_enum
from usv_verify.model.controller import ControllerState, FilterInit, tracking_error
from usv_verify.model.handover_readings import (DEFAULT_THRUST_LIMITS, PAPER_HANDOVER, HandoverReading,
                                                NearestShrunkenTarget, shrunken_nearest_point)
from usv_verify.model.reference import Reference
from usv_verify.profiles import ALIASES, DEFAULT_PROFILE
from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim import compiled_holds as _CH
from usv_verify.sim import compiled_sampled as _CS
from usv_verify.sim import compiled_snapshots as _CSN
from usv_verify.sim.compiled import requested_engine
from usv_verify.sim.closed_loop import pack
from usv_verify.sim.compiled_holds import choose_integrator, run_holds
from usv_verify.sim.continuous import ClosedLoop
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions, Status, _NumpyLoop, simulate
from usv_verify.model.shared import BlendLaw

__all__ = [
    "HandoverBudget", "handover_budget", "actuator_limits", "face_label", "CSTATE_FIELDS",
    "HandoverState", "Trajectory", "HandoverCampaign", "collect_handovers", "select_states", "perturb",
    "engage_under", "HoldOutcome", "hold_sampled", "ContinuousOutcome", "hold_continuous", "hold_continuous_many",
    "hold_durations", "dwell_ladder", "case_holds", "quantiles", "restart_widths_for", "stack_states", "safe_set_test",
]

#: the fields of :class:`ControllerState`, in the order a witness lists them
CSTATE_FIELDS = ("alpha_c", "kappa_hat", "Mhat", "t0", "psi0_eta", "psi0_V")


# -- budget ------------------------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class HandoverBudget:
    """What the hand-over claims may spend (read from a :class:`usv_verify.profiles.Budget` by
    :func:`handover_budget`: its ``handover_*`` fields where it has them, else the defaults below).

    ``samples`` trajectories per adversary family; ``states`` unperturbed hand-over states held at most
    (the scenario's own case first); ``perturbations`` per state; ``hold`` (s, >= 5); ``continuous``
    unperturbed states integrated in continuous time per reading; ``ladder`` controller-period factors
    of the dwell ladder; ``seed``.
    """

    name: str = "standard"
    samples: int = 8
    states: int = 32
    perturbations: int = 3
    hold: float = 5.0
    continuous: int = 2
    ladder: tuple[int, ...] = (1, 2, 4, 10)
    seed: int = 20261213

    def __post_init__(self) -> None:
        for key in ("samples", "states", "perturbations", "continuous"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 0:
                raise InvalidParameter(f"handover_{key}", val, "must be an integer >= 0")
        if self.states < 1:
            raise InvalidParameter("handover_states", self.states, "must be an integer >= 1")
        if not (isinstance(self.hold, (int, float)) and math.isfinite(self.hold) and self.hold >= 5.0):
            raise InvalidParameter("handover_hold", self.hold, "must be a number of seconds >= 5")
        lad = tuple(self.ladder)
        if len(lad) < 2 or lad[0] != 1 or any(not isinstance(f, int) or f < 1 for f in lad) or list(lad) != sorted(set(lad)):
            raise InvalidParameter("handover_ladder", lad, "must be increasing integers starting at 1, at least two")
        object.__setattr__(self, "ladder", lad)


#: defaults per profile, one entry for each of :data:`usv_verify.profiles.PROFILES` (an alias, ``ci``, reads
#: its profile's; a ``handover_*`` field of a :class:`usv_verify.profiles.Budget` overrides its entry)
PROFILE_DEFAULTS: dict[str, dict[str, Any]] = {
    "quick": dict(samples=2, states=12, perturbations=1, continuous=1, ladder=(1, 2)),
    "standard": dict(samples=8, states=32, perturbations=3, continuous=2, ladder=(1, 2, 4, 10)),
    "dev": dict(samples=16, states=96, perturbations=8, continuous=12, ladder=(1, 2, 4, 10)),
    "thorough": dict(samples=64, states=400, perturbations=16, continuous=48, ladder=(1, 2, 4, 10)),
}


def handover_budget(budget) -> HandoverBudget:
    """The :class:`HandoverBudget` of a profile ``Budget`` (its ``handover`` when set), or ``budget`` itself
    if it is one. The defaults are :data:`PROFILE_DEFAULTS`' entry of the budget's profile (an alias reads
    its profile's); a name that is neither raises :class:`~usv_verify.errors.InvalidChoice` naming the known
    ones."""
    if isinstance(budget, HandoverBudget):
        return budget
    if isinstance(getattr(budget, "handover", None), HandoverBudget):
        return budget.handover
    name = getattr(budget, "name", DEFAULT_PROFILE)
    try:
        base = dict(PROFILE_DEFAULTS[ALIASES.get(name, name)])
    except (KeyError, TypeError):
        raise InvalidChoice("profile", name, list(PROFILE_DEFAULTS) + list(ALIASES)) from None
    for key in ("samples", "states", "perturbations", "hold", "continuous", "ladder"):
        if hasattr(budget, f"handover_{key}"):
            base[key] = getattr(budget, f"handover_{key}")
    return HandoverBudget(name=name, seed=int(getattr(budget, "seed", 20261213)), **base)


def actuator_limits(sc: Scenario) -> tuple[np.ndarray, str]:
    """The scenario's actuator limits (N, N, N m) and where they come from."""
    if sc.actuator_limits is not None:
        return np.asarray(sc.actuator_limits, dtype=float), "the scenario file's [actuators] limits"
    return np.asarray(DEFAULT_THRUST_LIMITS), "CyberShip II's thrusters (default; the scenario file has none, I-31)"


def face_label(sc: Scenario, j: int) -> str:
    """Constraint row ``j`` as text (``y <= 0.5`` for an axis row)."""
    s, t = sc.polytope.S[j], float(sc.polytope.T[j])
    names = ("x", "y", "phi")
    nz = np.flatnonzero(s)
    if len(nz) == 1:
        i = int(nz[0])
        bound = -t / s[i]
        return f"{names[i]} {'<=' if s[i] > 0 else '>='} {bound:g}"
    terms = " + ".join(f"{s[i]:g} {names[i]}" for i in nz)
    return f"{terms} <= {-t:g}"


def safe_set_test(sc: Scenario):
    """``(eta, V) -> in R_s and in P_a`` (B,) for ``sc`` (as :func:`usv_verify.scenarios.safe_set.in_safe_set`,
    with the constraint groups computed once)."""
    P = sc.polytope
    rows = constraint_groups(P).rows

    def test(eta, V):
        rs, rd = row_conditions(P.values(eta), body_to_earth(eta[:, 2], V) @ P.S.T, sc.switch)
        safe = rs[:, rows].all(axis=-1).all(axis=-1) & ~rd[:, rows].any(axis=-1).any(axis=-1)
        return safe & (P.signed_margin(eta) > 0)
    return test


# -- hand-over states -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HandoverState:
    """One engagement of the autonomy in a shared-mode trajectory (or a perturbation of one).

    ``before``/``after``: the controller state (:data:`CSTATE_FIELDS` -> arrays of one row) just before and
    just after the engagement (the paper's engagement; a reading re-engages from ``before``);
    ``switch``: ``k_groups``, ``k`` and the time of the last switch; ``source`` the trajectory's label,
    ``index`` the engagement's number in it, ``perturbation`` 0 for the state itself.
    """

    t: float
    eta: np.ndarray
    V: np.ndarray
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    before: dict
    after: dict
    switch: dict
    source: str
    index: int
    perturbation: int = 0

    def to_json(self) -> dict:
        def arr(d):
            return {k: np.asarray(v).tolist() for k, v in d.items()}
        return {"t": self.t, "eta": self.eta.tolist(), "V": self.V.tolist(), "eta_d": self.eta_d.tolist(),
                "eta_d_dot": self.eta_d_dot.tolist(), "controller_before": arr(self.before),
                "controller_after": arr(self.after), "switch": arr(self.switch), "source": self.source,
                "index": self.index, "perturbation": self.perturbation}


def _row_state(cs: ControllerState, i: int) -> dict:
    return {f: np.array(getattr(cs, f)[i], dtype=float) for f in CSTATE_FIELDS}


def stack_states(rows: list[dict]) -> ControllerState:
    """A batched :class:`ControllerState` from per-row dicts of :data:`CSTATE_FIELDS`."""
    return ControllerState(**{f: np.stack([np.asarray(r[f], dtype=float) for r in rows]) for f in CSTATE_FIELDS})


class _SnapshotLoop(_NumpyLoop):
    """The numpy loop, snapshotting each engagement and timing each autonomy hold."""

    max_per_row = 2000

    def __init__(self, problem, modes, options, row_clocks, row_blends):
        super().__init__(problem, modes, options, row_clocks, row_blends)
        self.snaps: list[tuple[int, HandoverState]] = []
        self.count = np.zeros(self.B, dtype=int)
        self.t_on = np.full(self.B, np.nan)
        self.was_engaged = np.zeros(self.B, dtype=bool)
        self.holds: list[tuple[int, float, float, bool]] = []  # (row, t_on, duration, censored)

    def engage_phase(self, just_engaged, t, eta_d, eta_d_dot):
        released = self.was_engaged & ~self.engaged
        for i in np.flatnonzero(released):
            self.holds.append((int(i), float(self.t_on[i]), float(t - self.t_on[i]), False))
        pre = self.cstate
        super().engage_phase(just_engaged, t, eta_d, eta_d_dot)
        for i in np.flatnonzero(just_engaged):
            self.t_on[i] = t
            if self.count[i] < self.max_per_row:
                self.snaps.append((int(i), HandoverState(
                    t=float(t), eta=self.eta[i].copy(), V=self.V[i].copy(), eta_d=np.array(eta_d[i], dtype=float),
                    eta_d_dot=np.array(eta_d_dot[i], dtype=float), before=_row_state(pre, i),
                    after=_row_state(self.cstate, i),
                    switch={"k_groups": np.array(self.k_groups[i]), "k": np.array(float(self.k_agg[i])),
                            "last_switch": np.array(float(self.last_switch[i]))},
                    source="", index=int(self.count[i]))))
            self.count[i] += 1

    def control_law_phase(self, just_engaged, t, eta_d, eta_d_dot):
        res = super().control_law_phase(just_engaged, t, eta_d, eta_d_dot)
        self.was_engaged = self.engaged & self.alive
        return res

    def finish(self, t_end: float) -> None:
        for i in np.flatnonzero(self.was_engaged):
            self.holds.append((int(i), float(self.t_on[i]), float(t_end - self.t_on[i]), True))


def _per_row(value, B):
    return np.array([value] * B, dtype=object)


def _run(loop: _NumpyLoop, options: SimOptions) -> float:
    """Drive ``loop`` as :func:`usv_verify.sim.simulator.simulate` does; returns the last time reached."""
    t = 0.0
    for n in range(options.n_steps + 1):
        t = n * options.dt
        if n % options.control_every == 0:
            loop.control_sample(n, t)
        if n == options.n_steps or not loop.alive.any():
            break
        loop.plant_step(t)
    return t


@dataclass(frozen=True)
class Trajectory:
    """One shared-mode trajectory the hand-over states come from."""

    label: str
    family: str
    x: list | None
    horizon: float
    handovers: int
    status: Status
    min_margin: float
    holds: list  # (t_on, duration, censored)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    def to_json(self) -> dict:
        return {"label": self.label, "family": self.family, "horizon": self.horizon, "engagements": self.handovers,
                "status": self.status.value, "min_margin": self.min_margin, "x": self.x}


@dataclass
class HandoverCampaign:
    """The hand-over states of one scenario's shared-mode trajectories."""

    scenario: str
    states: list[HandoverState]
    trajectories: list[Trajectory]
    distribution: str
    seconds: float = 0.0
    inputs: list = field(default_factory=list)  # (label, problem, options) of each batch, for the dwell ladder

    @property
    def n_handovers(self) -> int:
        return sum(t.handovers for t in self.trajectories)


def _shared_run(sc: Scenario, problem, horizon: float, labels, family: str, xs) -> tuple[list, list]:
    """The shared-mode run of ``problem``: its hand-over states and trajectories, on the compiled loop
    (:mod:`usv_verify.sim.compiled_snapshots`) where it runs and no engine is forced, else the numpy
    :class:`_SnapshotLoop`."""
    opts = sc.sim_options(t_final=horizon, keep_series=False, engine="numpy")
    B = problem.batch
    modes, clocks, blends = _per_row(Mode.SHARED, B), _per_row(ClockMode.RESTART, B), _per_row(BlendLaw.CONSISTENT, B)
    got = None
    if requested_engine("auto") != "numpy" and _CSN.unsupported_reason(problem, opts) is None:
        got = _CSN.run_with_snapshots(problem, modes, opts, clocks, blends, _SnapshotLoop.max_per_row)
    if got is not None:
        res, snaps = got
        states, holds = _snapshot_states(snaps, labels), [
            [(float(a), float(d), bool(c)) for a, d, c in snaps.holds[i, :snaps.n_holds[i]]] for i in range(B)]
        counts = snaps.count
    else:
        loop = _SnapshotLoop(problem, modes, opts, clocks, blends)
        t_end = _run(loop, opts)
        loop.finish(t_end)
        res = loop.result()
        states = [replace(s, source=labels[i]) for i, s in loop.snaps]
        holds = [[(a, d, c) for (r, a, d, c) in loop.holds if r == i] for i in range(B)]
        counts = loop.count
    trajs = []
    for i in range(B):
        trajs.append(Trajectory(label=labels[i], family=family, x=None if xs is None else [float(v) for v in xs[i]],
                                horizon=horizon, handovers=int(counts[i]), status=res.status[i],
                                min_margin=float(res.summary.min_margin[i]), holds=holds[i]))
    return states, trajs


def _snapshot_states(snaps, labels) -> list[HandoverState]:
    """The :class:`HandoverState` records of :func:`usv_verify.sim.compiled_snapshots.run_with_snapshots`, in the
    numpy loop's order (by time, then row)."""
    O = _CSN.OFFSETS
    keyed = []
    for i in range(len(labels)):
        for c in range(min(int(snaps.count[i]), snaps.rec.shape[1])):
            r = snaps.rec[i, c]
            keyed.append((float(r[O["t"]]), i, c, HandoverState(
                t=float(r[O["t"]]), eta=r[O["eta"]:O["eta"] + 3].copy(), V=r[O["V"]:O["V"] + 3].copy(),
                eta_d=r[O["eta_d"]:O["eta_d"] + 3].copy(), eta_d_dot=r[O["eta_d_dot"]:O["eta_d_dot"] + 3].copy(),
                before=_CSN.cstate_of(r, O["before"]), after=_CSN.cstate_of(r, O["after"]),
                switch={"k_groups": r[O["k_groups"]:].copy(), "k": np.array(float(r[O["k"]])),
                        "last_switch": np.array(float(r[O["last_switch"]]))},
                source=labels[i], index=c)))
    keyed.sort(key=lambda e: (e[0], e[1]))
    return [e[3] for e in keyed]


def collect_handovers(sc: Scenario, families=(), n_samples: int = 8, seed: int = 0) -> HandoverCampaign:
    """The scenario's own case (its horizon) and ``n_samples`` cases of each family (the family's horizon,
    at most the scenario's), in shared mode, consistent reading (envelope restarted, I-21)."""
    t0 = time.perf_counter()
    states, trajs, inputs = [], [], []
    p0 = sc.problem(names=("own-case",))
    s, tr = _shared_run(sc, p0, sc.t_final, ["own-case"], "own-case", None)
    states += s
    trajs += tr
    inputs.append(("own-case", p0, sc.t_final))
    rng = np.random.default_rng(seed)
    for fam in families:
        if n_samples <= 0:
            break
        x, ok = repair(fam, sc, rng.uniform(-1.0, 1.0, (n_samples, fam.dimension)))
        x = x[ok]
        if not len(x):
            continue
        cases = fam.decode(sc, x)
        labels = [f"{fam.name}#{i}" for i in range(len(x))]
        prob = sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick, names=tuple(labels))
        horizon = min(float(fam.horizon), float(sc.t_final))
        s, tr = _shared_run(sc, prob, horizon, labels, fam.name, x)
        states += s
        trajs += tr
        inputs.append((fam.name, prob, horizon))
    fams = "; ".join(f.describe() for f in families) or "none"
    dist = (f"the scenario's own case ({sc.t_final:g} s) and {n_samples} uniform points per family of the "
            f"invariance search's unit boxes (seed {seed}; initial states repaired into P_a and R_s): {fams}")
    return HandoverCampaign(scenario=sc.name, states=states, trajectories=trajs, distribution=dist,
                            seconds=time.perf_counter() - t0, inputs=inputs)


def select_states(camp: HandoverCampaign, n: int) -> list[HandoverState]:
    """At most ``n`` hand-over states: the scenario's own case's first, then the others round-robin over
    their trajectories in order of engagement."""
    own = [s for s in camp.states if s.source == "own-case"]
    rest: dict[str, list] = {}
    for s in camp.states:
        if s.source != "own-case":
            rest.setdefault(s.source, []).append(s)
    out = own[:n]
    queues = list(rest.values())
    k = 0
    while len(out) < n and any(k < len(q) for q in queues):
        out += [q[k] for q in queues if k < len(q)][: n - len(out)]
        k += 1
    return out


def perturb(sc: Scenario, states: list[HandoverState], k: int, seed: int) -> tuple[list[HandoverState], str]:
    """``k`` perturbations of each state: ``eta + d_eta``, ``V + d_V`` with ``d_eta`` uniform in
    ``+-0.1 b1`` (m, m, rad) and ``d_V`` uniform in ``+-0.1 max(|V|, 0.05)`` per component, kept only with
    ``eta`` inside P_a (up to 20 draws each). The controller state is re-engaged at the perturbed state."""
    rng = np.random.default_rng(seed + 7)
    r_eta = 0.1 * sc.switch.b1
    out = []
    for s in states:
        r_V = 0.1 * max(float(np.linalg.norm(s.V)), 0.05)
        got = 0
        for _ in range(20 * k):
            if got >= k:
                break
            eta = s.eta + rng.uniform(-r_eta, r_eta, 3)
            V = s.V + rng.uniform(-r_V, r_V, 3)
            if sc.polytope.signed_margin(eta[None])[0] <= 0:
                continue
            got += 1
            out.append(replace(s, eta=eta, V=V, perturbation=got))
    dist = (f"{k} per hand-over state: eta + d_eta, d_eta uniform in +-{r_eta:g} (0.1 b1; m, m, rad), V + d_V, "
            f"d_V uniform in +-0.1 max(|V|, 0.05 m/s) per component, eta kept inside P_a; the controller "
            f"state re-engaged at the perturbed state from the one before the hand-over")
    return out, dist


# -- engagement under a reading ---------------------------------------------------------------------------

def engage_under(sc: Scenario, reading: HandoverReading, states: list[HandoverState], limits):
    """The reading's design and, per state, the engaged controller state and reference target.

    Returns ``(design, cstates (list of dicts), targets (B, 3) or None)``: the controller state after the
    engagement from ``state.before`` at ``(t, eta, V)`` (restart clock, bumpless filter), against the
    original reference or, for a target reading, the nearest point of the shrunken set.
    """
    design = reading.wrap(sc.controller, limits)
    targets = None
    if reading.target_shrink is not None:
        eta = np.stack([s.eta for s in states])
        targets, _ = shrunken_nearest_point(sc.polytope, eta, reading.target_shrink * sc.switch.b2)
    rows = np.array([True])
    out = []
    for i, s in enumerate(states):
        pre = stack_states([s.before])
        if targets is None:
            eta_d, eta_d_dot = sc.reference.evaluate(s.t)
        else:
            eta_d, eta_d_dot = targets[i:i + 1], np.zeros((1, 3))
        cs = design.engage(pre, rows, s.t, s.eta[None], s.V[None], eta_d, eta_d_dot, restart_clock=True,
                           init=FilterInit.VELOCITY)
        out.append(_row_state(cs, 0))
    return design, out, targets


# -- sampled holds ----------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _ShiftedDisturbance:
    """A disturbance on each row's own clock: ``d(t + shift_row)``, shape (B, 3)."""

    base: Any
    shift: np.ndarray

    @property
    def is_zero(self) -> bool:
        return self.base.is_zero

    def evaluate(self, t: float) -> np.ndarray:
        b = self.base
        return b.constant + b.amplitude * np.sin(b.omega * (t + self.shift[:, None]) + b.phase)


def _shifted_reference(ref: Reference, t_h: np.ndarray) -> Reference:
    """``eta_d(t_h + s)`` as a function of ``s``, one row per hand-over time."""
    B = len(t_h)
    c0, c1, A, w, ph = (np.broadcast_to(getattr(ref, k)[:1], (B, 3)) for k in ("c0", "c1", "A", "w", "phase"))
    return Reference(c0=c0 + c1 * t_h[:, None], c1=c1, A=A, w=w, phase=ph + w * t_h[:, None])


def _settled(e_eta, e_rate, psi_inf: float, psi_inf_V: float) -> np.ndarray:
    """Inside the steady-state tube of the reference: ``|e_eta| <= psi_inf`` and ``|J V - eta_d_dot| <=
    psi_inf_V`` per DOF (passing through the reference at speed is not settled)."""
    return np.all(np.abs(e_eta) <= psi_inf, axis=-1) & np.all(np.abs(e_rate) <= psi_inf_V, axis=-1)


class _HoldLoop(_NumpyLoop):
    """The numpy loop in autonomy mode from given controller states, with the hold's own metrics."""

    def __init__(self, sc: Scenario, problem, options, cstate: ControllerState):
        B = problem.batch
        super().__init__(problem, _per_row(Mode.AUTO, B), options, _per_row(ClockMode.RESTART, B),
                         _per_row(BlendLaw.CONSISTENT, B))
        self.sc, self._cs = sc, cstate
        self.in_rs = safe_set_test(sc)
        self.psi_inf = float(problem.controller.env_eta.psi_inf)
        self.psi_inf_V = float(problem.controller.env_V.psi_inf)
        rm = sc.polytope.row_margins(self.eta)
        self.active = np.ones(B, dtype=bool)
        self.min_m = rm.min(axis=1)
        self.t_min = np.zeros(B)
        self.face_min = rm.argmin(axis=1)
        self.exit_t = np.full(B, np.nan)
        self.exit_face = np.full(B, -1)
        self.speed = np.linalg.norm(self.V, axis=1)
        self.slack = np.zeros(B)
        self.tau_peak = np.zeros((B, 3))
        self.tau0 = np.full((B, 3), np.nan)
        self.recovered = np.full(B, np.nan)
        self.path: list | None = None
        self._first = True

    def engage_phase(self, just_engaged, t, eta_d, eta_d_dot):
        if just_engaged.any():  # Mode.AUTO engages every row at n = 0: install the hand-over states instead
            self.cstate = self._cs

    def control_law_phase(self, just_engaged, t, eta_d, eta_d_dot):
        tau, out = super().control_law_phase(just_engaged, t, eta_d, eta_d_dot)
        act = self.active & self.alive
        if self._first:  # the commanded tau at the hand-over itself
            self.tau0 = np.where(act[:, None], np.abs(tau), np.nan)
            self._first = False
        self.tau_peak = np.where(act[:, None], np.fmax(self.tau_peak, np.abs(tau)), self.tau_peak)
        if out is not None and act.any():
            with np.errstate(invalid="ignore"):
                tight = _settled(out.e_eta, body_to_earth(self.eta[:, 2], self.V) - eta_d_dot, self.psi_inf,
                                 self.psi_inf_V)
            back = act & tight & self.in_rs(self.eta, self.V)
            self.recovered = np.where(back, t, self.recovered)
            self.active &= ~back
        if self.path is not None:
            self.path.append(np.where(self.alive[:, None], self.eta, np.nan))
        return tau, out

    def plant_step(self, t):
        V_prev = self.V
        super().plant_step(t)
        act = self.active & self.alive
        rm = self.sc.polytope.row_margins(self.eta)
        m = rm.min(axis=1)
        new = act & (m < self.min_m)
        self.min_m = np.where(new, m, self.min_m)
        self.t_min = np.where(new, t + self.options.dt, self.t_min)
        self.face_min = np.where(new, rm.argmin(axis=1), self.face_min)
        step = self.options.dt * np.maximum(np.linalg.norm(V_prev, axis=1), np.linalg.norm(self.V, axis=1))
        self.slack = np.where(new, step, self.slack)
        ex = act & (m < 0) & np.isnan(self.exit_t)
        self.exit_t = np.where(ex, t + self.options.dt, self.exit_t)
        self.exit_face = np.where(ex, rm.argmin(axis=1), self.exit_face)
        self.speed = np.where(act, np.fmax(self.speed, np.linalg.norm(self.V, axis=1)), self.speed)


@dataclass(frozen=True)
class HoldOutcome:
    """One autonomy-only hold in the sampled loop (times relative to the hand-over, s; m or rad; N, N m)."""

    min_margin: float
    t_min: float
    face_min: str
    exit_time: float | None
    exit_face: str | None
    peak_speed: float
    peak_tau: list
    tau_at_handover: list
    recovered_at: float | None
    status: Status
    message: str
    slack_at_min: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    @property
    def exits(self) -> bool:
        """Left P_a, or the autonomy's closed loop broke (barrier breached, diverged, precondition failed)."""
        return self.min_margin < 0 or self.status is not Status.OK

    @property
    def depth(self) -> float:
        return max(0.0, -self.min_margin)

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in ("min_margin", "t_min", "face_min", "exit_time", "exit_face", "peak_speed",
                                           "peak_tau", "tau_at_handover", "recovered_at", "status", "message",
                                           "slack_at_min")}
        d["status"], d["depth"] = self.status.value, self.depth
        return d


def hold_sampled(sc: Scenario, reading: HandoverReading, states: list[HandoverState], cstates: list[dict],
                 targets, hold: float, *, refine: int = 1, design=None, keep_path: bool = False,
                 engine: str | None = None):
    """Hold k = 0 from each state (batched): ``(outcomes, paths)`` with ``paths`` (N, B, 3) of eta at every
    control sample if ``keep_path``. ``cstates`` are the engaged controller states (absolute clock).

    ``engine`` (None: the enclosing :func:`usv_verify.sim.compiled.preferred_engine`, else ``auto``): the
    compiled loop (:mod:`usv_verify.sim.compiled_sampled`) where it can run the hold and no path is kept,
    else (or with ``numpy``) the numpy loop :class:`_HoldLoop`."""
    limits, _ = actuator_limits(sc)
    design = reading.wrap(sc.controller, limits) if design is None else design
    t_h = np.array([s.t for s in states])
    cs = stack_states(cstates)
    cs = replace(cs, t0=cs.t0 - t_h)
    ref = _shifted_reference(sc.reference, t_h) if targets is None else NearestShrunkenTarget(np.asarray(targets))
    dist = sc.disturbance if sc.disturbance.is_zero else _ShiftedDisturbance(sc.disturbance, t_h)
    problem = sc.problem(controller=design, eta0=np.stack([s.eta for s in states]), V0=np.stack([s.V for s in states]),
                         reference=ref, disturbance=dist, names=tuple(f"{s.source}@{s.t:.4f}" for s in states))
    opts = sc.sim_options(t_final=hold, dt=sc.dt / refine, control_every=sc.control_every * refine,
                          keep_series=False, engine="numpy")
    if not keep_path and requested_engine(engine or "auto") != "numpy" and _CS.unsupported_reason(problem, opts) is None:
        return _sampled_outcomes(sc, _CS.run_sampled_holds(problem, opts, cs)), None
    loop = _HoldLoop(sc, problem, opts, cs)
    if keep_path:
        loop.path = []
    _run(loop, opts)
    out = []
    for i in range(problem.batch):
        ex = loop.exit_t[i]
        out.append(HoldOutcome(
            min_margin=float(loop.min_m[i]), t_min=float(loop.t_min[i]), face_min=face_label(sc, int(loop.face_min[i])),
            exit_time=None if np.isnan(ex) else float(ex),
            exit_face=None if loop.exit_face[i] < 0 else face_label(sc, int(loop.exit_face[i])),
            peak_speed=float(loop.speed[i]), peak_tau=loop.tau_peak[i].tolist(),
            tau_at_handover=np.nan_to_num(loop.tau0[i]).tolist(),
            recovered_at=None if np.isnan(loop.recovered[i]) else float(loop.recovered[i]),
            status=loop.status[i], message=loop.messages[i] or "completed",
            slack_at_min=float(loop.slack[i])))
    paths = np.asarray(loop.path) if keep_path else None
    return out, paths


def _sampled_outcomes(sc: Scenario, r) -> list[HoldOutcome]:
    """The :class:`HoldOutcome` of each row of :func:`usv_verify.sim.compiled_sampled.run_sampled_holds`."""
    out = []
    for i in range(len(r.status)):
        ex, face = r.exit_time[i], int(r.exit_face[i])
        out.append(HoldOutcome(
            min_margin=float(r.min_margin[i]), t_min=float(r.t_min[i]), face_min=face_label(sc, int(r.face_min[i])),
            exit_time=None if np.isnan(ex) else float(ex), exit_face=None if face < 0 else face_label(sc, face),
            peak_speed=float(r.peak_speed[i]), peak_tau=r.peak_tau[i].tolist(),
            tau_at_handover=np.nan_to_num(r.tau0[i]).tolist(),
            recovered_at=None if np.isnan(r.recovered[i]) else float(r.recovered[i]),
            status=r.status[i], message=r.messages[i] or "completed", slack_at_min=float(r.slack[i])))
    return out


# -- continuous-time holds --------------------------------------------------------------------------------

@dataclass(frozen=True)
class ContinuousOutcome:
    """One hold integrated in continuous time (DOP853, rtol 1e-8: compiled or ``solve_ivp``); times relative (s).

    ``status``: ``OK``, ``BARRIER_BREACHED``, ``PRECONDITION_FAILED`` or ``SOLVER_FAILED``."""

    status: Status
    message: str
    min_margin: float
    t_min: float
    face_min: str
    exit_time: float | None
    exit_face: str | None
    peak_speed: float
    recovered_at: float | None
    t_end: float
    nfev: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", coerce_enum(Status, "status", self.status))

    @property
    def exits(self) -> bool:
        return self.min_margin < 0 or self.status is Status.BARRIER_BREACHED

    @property
    def depth(self) -> float:
        return max(0.0, -self.min_margin)

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in ("status", "message", "min_margin", "t_min", "face_min", "exit_time",
                                           "exit_face", "peak_speed", "recovered_at", "t_end", "nfev")}
        d["status"], d["depth"] = self.status.value, self.depth
        return d


class _TooManyEvaluations(RuntimeError):
    pass


#: spacing (s) of the grid on which the continuous solution is checked (beside the solver's own steps)
GRID_DT = 0.0005
#: the continuous check stops after this many right-hand-side evaluations (status ``solver_failed``)
MAX_NFEV = 20_000
#: after its first exit a continuous hold runs on at most this long (s) for the depth of the excursion
AFTER_EXIT = 1.0


def hold_continuous(sc: Scenario, reading: HandoverReading, state: HandoverState, cstate: dict, target,
                    hold: float, *, design=None, integrator: str | None = None) -> ContinuousOutcome:
    """The hold of one state in continuous time, in chunks of 0.5 s; it stops at the horizon, when the
    vessel has recovered, once it has left P_a and is back inside at the end of a chunk, or
    :data:`AFTER_EXIT` s after its first exit (the depth is that of the excursion up to there), or after
    :data:`MAX_NFEV` right-hand-side evaluations (``solver_failed``).

    ``integrator`` (:data:`usv_verify.sim.compiled_holds.INTEGRATORS`; None: the enclosing
    :func:`~usv_verify.sim.compiled_holds.preferred_integrator`, else ``auto``): ``compiled`` runs the
    same algorithm in machine code (:func:`hold_continuous_many`), ``solve_ivp`` is the reference."""
    tg = None if target is None else np.asarray(target)[None]
    return hold_continuous_many(sc, reading, [state], [cstate], tg, hold, design=design, integrator=integrator)[0]


def hold_continuous_many(sc: Scenario, reading: HandoverReading, states: list[HandoverState], cstates: list[dict],
                         targets, hold: float, *, design=None, integrator: str | None = None) -> list[ContinuousOutcome]:
    """:func:`hold_continuous` of each state (``targets`` (B, 3) or None), the compiled ones in one batch."""
    limits, _ = actuator_limits(sc)
    design = reading.wrap(sc.controller, limits) if design is None else design
    ref = sc.reference if targets is None else NearestShrunkenTarget(np.asarray(targets))
    problem = sc.problem(controller=design, eta0=np.stack([s.eta for s in states]),
                         V0=np.stack([s.V for s in states]), reference=ref,
                         names=tuple(f"{s.source}@{s.t:.4f}" for s in states))
    which, _ = choose_integrator(problem, integrator)
    if which == "solve_ivp":
        return [_hold_continuous_ivp(sc, design, s, c, None if targets is None else targets[i], hold)
                for i, (s, c) in enumerate(zip(states, cstates))]
    clock = stack_states(cstates)
    y0 = pack(problem.eta0, problem.V0, clock.alpha_c, clock.kappa_hat, clock.Mhat)
    r = run_holds(problem, clock, y0, np.array([s.t for s in states]), hold, grid_dt=GRID_DT,
                  after_exit=AFTER_EXIT, max_nfev=MAX_NFEV)
    return [_outcome_of(sc, r, i, hold) for i in range(len(states))]


def _outcome_of(sc: Scenario, r, i: int, hold: float) -> ContinuousOutcome:
    """The :class:`ContinuousOutcome` of hold ``i`` of :func:`usv_verify.sim.compiled_holds.run_holds`, with
    the messages of the ``solve_ivp`` path."""
    code, t_end, nfev = int(r.status[i]), float(r.t_end[i]), int(r.nfev[i])
    face = face_label(sc, int(r.face_min[i]))
    ex = None if np.isnan(r.exit_time[i]) else float(r.exit_time[i])
    ex_face = None if ex is None else face_label(sc, int(r.exit_face[i]))
    rec = None if np.isnan(r.recovered_at[i]) else float(r.recovered_at[i])
    mm, speed = float(r.min_margin[i]), float(r.peak_speed[i])
    if code == _CH.PRECONDITION:
        return ContinuousOutcome(Status.PRECONDITION_FAILED, "|z| >= k at the hand-over (Remark 6)", mm, 0.0, face,
                                 None, None, speed, None, 0.0, 0)
    if code == _CH.FAILED_NFEV:
        status, msg = (Status.SOLVER_FAILED, f"solve_ivp stopped after t = {t_end:.4f} s: more than {MAX_NFEV} "
                       f"right-hand-side evaluations")
    elif code == _CH.FAILED_STEP:
        status, msg = (Status.SOLVER_FAILED, f"solve_ivp stopped at t = {float(r.t_fail[i]):.4f} s (Required step "
                       f"size is less than spacing between numbers., {nfev} evaluations)")
    elif code == _CH.BREACHED:
        status, msg = Status.BARRIER_BREACHED, f"the barrier |z| = k is reached {t_end:.4f} s after the hand-over"
    else:
        status = Status.OK
        msg = {_CH.MSG_INSIDE: f"inside P_a for the {hold:g} s hold",
               _CH.MSG_RECOVERED: "recovered (in R_s, settled on the reference)",
               _CH.MSG_BACK: "left P_a and came back",
               _CH.MSG_STILL_OUT: f"left P_a and still outside {AFTER_EXIT:g} s later (integration stopped there)",
               _CH.MSG_OUT_AT_END: f"left P_a and still outside at the end of the {hold:g} s hold",
               _CH.MSG_OUTSIDE: f"outside P_a during the {hold:g} s hold (smallest margin {mm:.3g})"}[int(r.message[i])]
    return ContinuousOutcome(status, msg, mm, float(r.t_min[i]), face, ex, ex_face, speed, rec, t_end, nfev)


def _hold_continuous_ivp(sc: Scenario, design, state: HandoverState, cstate: dict, target,
                         hold: float) -> ContinuousOutcome:
    """:func:`hold_continuous` by ``solve_ivp`` (DOP853), the right-hand side and the events in Python."""
    ref = sc.reference if target is None else NearestShrunkenTarget(np.asarray(target)[None])
    problem = sc.problem(controller=design, eta0=state.eta[None], V0=state.V[None], reference=ref)
    ode = ClosedLoop(problem, state0=stack_states([cstate]))
    P = sc.polytope
    tol = 1e-4

    def barrier(t, y):
        out = ode.output(t, y)
        if not out.valid[0]:
            return -1.0
        with np.errstate(invalid="ignore"):
            m = min(ode.k_eta * (1 - tol) - float(np.max(np.abs(out.z_eta[0]))),
                    ode.k_V * (1 - tol) - float(np.max(np.abs(out.z_V[0]))))
        return m if np.isfinite(m) else -1.0

    def leave(t, y):
        return float(P.signed_margin(y[None, 0:3])[0])

    def rhs(t, y):
        ode.nfev += 1
        if ode.nfev > MAX_NFEV:
            raise _TooManyEvaluations(f"more than {MAX_NFEV} right-hand-side evaluations")
        return ode.rhs(t, y)

    barrier.terminal, barrier.direction = True, -1.0
    leave.terminal, leave.direction = False, -1.0
    t0, y = state.t, ode.y0
    m0 = P.row_margins(state.eta[None])[0]
    best = (float(m0.min()), 0.0, int(m0.argmin()))
    exit_t, exit_face, speed, rec = None, None, float(np.linalg.norm(state.V)), None
    status, msg, t = Status.OK, f"inside P_a for the {hold:g} s hold", t0
    if barrier(t0, y) <= 0:
        return ContinuousOutcome(Status.PRECONDITION_FAILED, "|z| >= k at the hand-over (Remark 6)", best[0], 0.0,
                                 face_label(sc, best[2]), None, None, speed, None, 0.0, 0)
    while t < t0 + hold - 1e-12:
        t1 = min(t + 0.5, t0 + hold)
        try:
            sol = solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=1e-8, atol=1e-10, events=(barrier, leave),
                            dense_output=True)
        except _TooManyEvaluations as err:
            status, msg = Status.SOLVER_FAILED, f"solve_ivp stopped after t = {t - t0:.4f} s: {err}"
            break
        t_stop = float(sol.t[-1])
        ts = np.unique(np.concatenate([np.arange(t, t_stop, GRID_DT), sol.t, [t_stop]]))
        ys = sol.sol(ts)
        rm = P.row_margins(ys[0:3].T)
        m = rm.min(axis=1)
        j = int(np.argmin(m))
        if m[j] < best[0]:
            best = (float(m[j]), float(ts[j] - t0), int(rm[j].argmin()))
        speed = max(speed, float(np.linalg.norm(ys[3:6], axis=0).max()))
        if exit_t is None and len(sol.t_events[1]):
            te = float(sol.t_events[1][0])
            exit_t = te - t0
            exit_face = face_label(sc, int(P.row_margins(sol.sol(te)[0:3][None])[0].argmin()))
        if rec is None:
            rec = _recovered_on(sc, design, ref, ts, ys)
            rec = None if rec is None else rec - t0
        t, y = t_stop, sol.y[:, -1]
        if sol.status < 0:
            status = Status.SOLVER_FAILED
            msg = f"solve_ivp stopped at t = {t:.4f} s ({sol.message}, {ode.nfev} evaluations)"
            break
        if sol.status == 1 and len(sol.t_events[0]):
            status, msg = Status.BARRIER_BREACHED, f"the barrier |z| = k is reached {t - t0:.4f} s after the hand-over"
            break
        if rec is not None or (exit_t is not None and m[-1] > 0):
            msg = "recovered (in R_s, settled on the reference)" if rec is not None else "left P_a and came back"
            break
        if exit_t is not None and t - t0 >= exit_t + AFTER_EXIT:
            msg = f"left P_a and still outside {AFTER_EXIT:g} s later (integration stopped there)"
            break
    else:  # reached the end of the hold: "inside P_a" only if it never was outside
        if exit_t is not None:  # within AFTER_EXIT of its exit, and outside at the end of the last chunk
            msg = f"left P_a and still outside at the end of the {hold:g} s hold"
        elif best[0] < 0:
            msg = f"outside P_a during the {hold:g} s hold (smallest margin {best[0]:.3g})"
    return ContinuousOutcome(status, msg, best[0], best[1], face_label(sc, best[2]), exit_t, exit_face, speed, rec,
                             t - t0, int(ode.nfev))


def _recovered_on(sc, design, ref, ts, ys) -> float | None:
    """The first time on the grid at which the state is in R_s and settled on its reference."""
    eta, V = ys[0:3].T, ys[3:6].T
    for j in np.flatnonzero(safe_set_test(sc)(eta, V)):
        eta_d, eta_d_dot = ref.evaluate(float(ts[j]))
        rate = body_to_earth(eta[j:j + 1, 2], V[j:j + 1]) - eta_d_dot[:1]
        if _settled(tracking_error(eta[j:j + 1], eta_d[:1]), rate, design.env_eta.psi_inf, design.env_V.psi_inf)[0]:
            return float(ts[j])
    return None


# -- dwell -----------------------------------------------------------------------------------------------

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


def restart_widths_for(reading: HandoverReading, design, eta, eta_d) -> np.ndarray:
    """The restarted position widths ``psi_eta(t_h)`` (B, 3) under ``reading`` (the paper's unless it caps them)."""
    from usv_verify.model.handover_readings import restart_widths
    return restart_widths(design, eta, eta_d, reading.cap_factor, reading.z_max)
