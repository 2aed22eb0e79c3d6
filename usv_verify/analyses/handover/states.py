"""Hand-over states: the shared-mode trajectories of a scenario and every engagement of the autonomy in them.

:func:`collect_handovers` runs the scenario's own case and a sample of the invariance search's human inputs
in shared mode, on the compiled loop (:mod:`usv_verify.sim.compiled_snapshots`) or the numpy
:class:`_SnapshotLoop`, and records at each engagement the full state (:class:`HandoverState`) and how long
each engagement holds (:class:`Trajectory`, :class:`HandoverCampaign`); :func:`select_states` picks the
states the holds start from and :func:`perturb` perturbs them. Also the loop driver (:func:`_run`) and the
controller-state rows (:data:`CSTATE_FIELDS`, :func:`stack_states`) the later stages share.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from usv_verify.analyses.adversaries import repair
from usv_verify.errors import coerce_enum
from usv_verify.model.controller import ControllerState
from usv_verify.model.shared import BlendLaw
from usv_verify.scenarios.scenario import Scenario
from usv_verify.sim import compiled_snapshots as _CSN
from usv_verify.sim.compiled import requested_engine
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions, Status, _NumpyLoop

__all__ = ["CSTATE_FIELDS", "HandoverState", "stack_states", "Trajectory", "HandoverCampaign", "collect_handovers",
           "select_states", "perturb"]

#: the fields of :class:`ControllerState`, in the order a witness lists them
CSTATE_FIELDS = ("alpha_c", "kappa_hat", "Mhat", "t0", "psi0_eta", "psi0_V")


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
