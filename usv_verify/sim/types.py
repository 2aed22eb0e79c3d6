"""The simulation's vocabulary: who drives, which clock, how a run ends, what it is given and returns.

Shared by both engines (:mod:`usv_verify.sim.simulator`, :mod:`usv_verify.sim.compiled`) and by
every analysis that reads a :class:`SimResult`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.constraints import Polytope
from usv_verify.model.disturbance import NO_DISTURBANCE, Disturbance
from usv_verify.model.human import DEFAULT_GAIN, Joystick
from usv_verify.model.plant import CYBERSHIP2, VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import BlendLaw, SwitchParams

__all__ = ["ENGINES", "MAX_STEPS", "Mode", "ClockMode", "Status", "StopCode", "STOP_CODES", "stop_message", "Faults",
           "SimOptions", "Problem", "Summary", "Series", "SimResult", "Accumulators", "initial_accumulators",
           "make_result", "concatenate_results", "failure_reason"]

#: the simulation engines ``SimOptions.engine`` may name (``auto``: compiled wherever it applies)
ENGINES = ("auto", "numpy", "compiled")


class Mode(str, enum.Enum):
    """Who drives: the autonomy alone, the human alone, or the shared law (eq. 46)."""

    AUTO = "auto"
    HUMAN = "human"
    SHARED = "shared"


class ClockMode(str, enum.Enum):
    """Envelope clock when the autonomy takes over (see docs/interpretations.md)."""

    RESTART = "restart"  # envelope restarts at the handover (our consistent reading)
    GLOBAL = "global"  # paper-literal: psi(t) runs from t = 0 regardless of handovers


class Status(enum.StrEnum):
    """How a run ended: the one status vocabulary of every simulation path.

    Both engines (:data:`STOP_CODES`), the ``solve_ivp`` paths (:mod:`usv_verify.sim.ivp_reference`,
    :mod:`usv_verify.sim.continuous`, the continuous hand-over holds of
    :mod:`usv_verify.analyses.handover.continuous`) and the results that carry a status name their endings
    with these members. A ``StrEnum``: a member equals, hashes, formats and serialises (``.value``, JSON) as
    its string, so ``status == "ok"`` and ``f"{status}"`` read ``ok``, as the plain strings did.
    """

    OK = "ok"
    DIVERGED = "diverged"
    BARRIER_BREACHED = "barrier_breached"
    PRECONDITION_FAILED = "precondition_failed"
    SOLVER_FAILED = "solver_failed"  # solve_ivp gave up (too many evaluations, or failed): sim.continuous, handover


class StopCode(enum.IntEnum):
    """The integer a row's status is kept as inside the compiled kernel (numba has no str enums)."""

    OK = 0
    DIVERGED = 1  # the control output is not finite although inside the barrier
    BREACHED = 2  # |z| >= k while the autonomy is engaged
    PRECONDITION = 3  # |z| >= k at the moment the autonomy engages (Remark 6)
    PLANT_DIVERGED = 4  # the plant state is not finite after an RK4 step


#: every stop code: its :class:`Status` and its message (``None``: the controller's own reason at the
#: stop, :func:`failure_reason`), the table both engines word their messages from (as scipy's
#: ``integrate`` keeps one ``MESSAGES`` table for its solvers' integer statuses)
STOP_CODES = {
    StopCode.OK: (Status.OK, "completed"),
    StopCode.DIVERGED: (Status.DIVERGED, None),
    StopCode.BREACHED: (Status.BARRIER_BREACHED, None),
    StopCode.PRECONDITION: (Status.PRECONDITION_FAILED, None),
    StopCode.PLANT_DIVERGED: (Status.DIVERGED, "non-finite plant state"),
}
#: the message of a run that reached its horizon
COMPLETED = STOP_CODES[StopCode.OK][1]
#: the message of a row whose plant state stopped being finite
NON_FINITE_PLANT = STOP_CODES[StopCode.PLANT_DIVERGED][1]


def stop_message(status: Status, t: float, reason: str) -> str:
    """The message of a row stopped at ``t`` (s) with ``status`` for ``reason``."""
    return f"{status.value} at t = {t:.4f} s: {reason}"


MAX_STEPS = 20_000_000

#: the module-level steps of the numpy loop that :class:`Faults` may replace
FAULTABLE_STEPS = ("row_conditions", "switch_update_rows", "blend", "derivatives", "rk4_step", "body_to_earth",
                   "tracking_error", "joystick_force", "policy_levers")


@dataclass(frozen=True, kw_only=True)
class Faults:
    """A planted fault as a value: replacements for module-level steps of the loop.

    Each field, when given, is called by the numpy engine in place of the function of the same name
    (:data:`FAULTABLE_STEPS`, same signature; ``derivatives`` is the plant's eq. 2 used inside
    ``rk4_step``). The compiled engine cannot run Python callables, so a run with any field set goes
    to numpy under ``engine="auto"`` and is refused under ``engine="compiled"``. Faults in the
    methods of the design, envelopes, set, switch or plant are passed in as those objects instead
    (a subclass overriding the method): the compiled engine runs only the exact types it knows.
    """

    row_conditions: Any = None
    switch_update_rows: Any = None
    blend: Any = None
    derivatives: Any = None
    rk4_step: Any = None
    body_to_earth: Any = None
    tracking_error: Any = None
    joystick_force: Any = None
    policy_levers: Any = None

    def __post_init__(self) -> None:
        for name in FAULTABLE_STEPS:
            f = getattr(self, name)
            if f is not None and not callable(f):
                raise InvalidParameter(f"faults.{name}", f, "must be a function (or None: the unfaulted one)")

    def __bool__(self) -> bool:
        return any(getattr(self, name) is not None for name in FAULTABLE_STEPS)

    def replaced(self) -> list[str]:
        """The names of the steps this fault replaces."""
        return [name for name in FAULTABLE_STEPS if getattr(self, name) is not None]


@dataclass(frozen=True, kw_only=True)
class SimOptions:
    """How to simulate.

    ``t_final`` (s) horizon; ``dt`` (s) plant step; ``control_every`` plant
    steps per controller sample; ``clock`` and ``blend`` select readings;
    ``keep_series`` keeps full time series, decimated by ``record_every``
    control samples; ``settle_after`` (s) start of the window of
    ``max_abs_error_after_settling`` (default: the controller's settling time);
    ``engine`` one of :data:`ENGINES`; ``faults`` a planted fault (:class:`Faults`, numpy engine only).
    """

    t_final: float
    dt: float = 0.0025
    control_every: int = 1
    clock: ClockMode = ClockMode.RESTART
    blend: BlendLaw = BlendLaw.CONSISTENT
    keep_series: bool = True
    record_every: int = 1
    settle_after: float | None = None
    engine: str = "auto"
    faults: Faults | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_final", v.positive("t_final", self.t_final))
        object.__setattr__(self, "dt", v.positive("dt", self.dt))
        for key in ("control_every", "record_every"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                raise InvalidParameter(key, val, "must be an integer >= 1")
        steps = self.t_final / self.dt
        if steps > MAX_STEPS:
            raise InvalidParameter(
                "t_final", self.t_final,
                f"t_final/dt = {steps:.3g} steps exceeds the limit {MAX_STEPS:.0e}; raise dt or shorten the horizon",
            )
        object.__setattr__(self, "clock", coerce_enum(ClockMode, "clock", self.clock))
        object.__setattr__(self, "blend", coerce_enum(BlendLaw, "blend", self.blend))
        if self.settle_after is not None:
            object.__setattr__(self, "settle_after", v.nonnegative("settle_after", self.settle_after))
        if self.engine not in ENGINES:
            raise InvalidParameter("engine", self.engine, f"must be one of {list(ENGINES)}")
        if self.faults is not None and not isinstance(self.faults, Faults):
            raise InvalidParameter("faults", self.faults, "must be a Faults (or None)")

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.t_final / self.dt - 1e-9))

    @property
    def control_period(self) -> float:
        return self.control_every * self.dt


@dataclass(frozen=True, kw_only=True)
class Problem:
    """A batch of B scenarios that share plant, controller, set and switch.

    Per-scenario data (batched): ``reference`` (B), ``joystick`` (B), initial
    state ``eta0``, ``V0`` (B, 3) in (m, m, rad) and (m/s, m/s, rad/s).
    ``actuator_limits`` (N, N, N m): if given, the applied input ``u_s`` is
    clipped to ``[-limit, limit]`` per DOF (thruster saturation); the
    controller does not know about it.
    """

    controller: Any
    polytope: Polytope
    switch: SwitchParams
    reference: Reference
    joystick: Joystick
    eta0: np.ndarray
    V0: np.ndarray
    plant: VesselParams = CYBERSHIP2
    joystick_gain: np.ndarray = field(default_factory=lambda: DEFAULT_GAIN.copy())
    disturbance: Disturbance = NO_DISTURBANCE
    actuator_limits: np.ndarray | None = None
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        eta0 = v.finite_array("eta0", np.atleast_2d(self.eta0))
        V0 = v.finite_array("V0", np.atleast_2d(self.V0))
        if eta0.ndim != 2 or eta0.shape[1] != 3:
            raise InvalidParameter("eta0", eta0.shape, "must have shape (3,) or (B, 3)")
        B = eta0.shape[0]
        if V0.shape != (B, 3):
            raise InvalidParameter("V0", V0.shape, f"must have shape ({B}, 3) like eta0")
        for name, n in (("reference", self.reference.batch), ("joystick", self.joystick.batch)):
            if n not in (1, B):
                raise InvalidParameter(name, f"batch {n}", f"must have batch 1 or {B} (the batch of eta0)")
        object.__setattr__(self, "eta0", eta0)
        object.__setattr__(self, "V0", V0)
        object.__setattr__(self, "joystick_gain", v.finite_array("joystick_gain", self.joystick_gain, (3,)))
        if self.actuator_limits is not None:
            lim = v.finite_array("actuator_limits", self.actuator_limits, (3,))
            if not np.all(lim > 0):
                raise InvalidParameter("actuator_limits", lim.tolist(), "every limit must be > 0 (N, N, N m)")
            object.__setattr__(self, "actuator_limits", lim)
        names = tuple(self.names) or tuple(f"scenario-{i}" for i in range(B))
        if len(names) != B:
            raise InvalidParameter("names", names, f"must name each of the {B} scenarios")
        object.__setattr__(self, "names", names)

    @property
    def batch(self) -> int:
        return self.eta0.shape[0]


@dataclass(frozen=True)
class Summary:
    """Running per-scenario summaries, each array of length B (units of the quantity).

    ``min_margin`` signed margin to P_a (m or rad, positive inside) minimum
    over all plant steps; ``max_abs_error_after_settling`` max over DOF and
    control samples with ``t >= settle_after`` of ``|e_eta|``; ``funnel_violations``
    control samples with some ``|e_i| >= psi_i`` while the autonomy is engaged;
    ``handovers`` changes of ``k``; ``peak_tau``/``peak_u_s`` (B, 3) max
    ``|tau|``/``|u_s|`` per DOF (tau only while engaged); ``autonomy_time``
    seconds with ``k = 0``; ``first_exit_time`` first plant time outside P_a
    (NaN if never); ``max_abs_z_eta``/``max_abs_z_V`` while engaged;
    ``min_dwell`` shortest time between two consecutive switches of ``k``
    (NaN with fewer than two); ``last_switch_time``; ``max_speed`` max of
    ``||V||`` over the plant steps (bounds the motion between steps:
    ``dt * max_speed``).
    """

    min_margin: np.ndarray
    t_min_margin: np.ndarray
    max_abs_error_after_settling: np.ndarray
    funnel_violations: np.ndarray
    handovers: np.ndarray
    peak_tau: np.ndarray
    peak_u_s: np.ndarray
    autonomy_time: np.ndarray
    first_exit_time: np.ndarray
    max_abs_z_eta: np.ndarray
    max_abs_z_V: np.ndarray
    min_dwell: np.ndarray
    last_switch_time: np.ndarray
    max_speed: np.ndarray
    final_eta: np.ndarray
    final_V: np.ndarray


@dataclass(frozen=True)
class Series:
    """Time series at the recorded control samples: ``t`` (N,), others (N, B, ...)."""

    t: np.ndarray
    eta: np.ndarray
    V: np.ndarray
    eta_d: np.ndarray
    tau: np.ndarray
    u_h: np.ndarray
    u_s: np.ndarray
    k: np.ndarray
    psi_eta: np.ndarray
    psi_V: np.ndarray
    e_eta: np.ndarray
    e_V: np.ndarray
    z_eta: np.ndarray
    z_V: np.ndarray
    margin: np.ndarray
    engaged: np.ndarray


@dataclass(frozen=True)
class SimResult:
    """Everything a simulation produced. Analyses and reports only read it."""

    names: tuple[str, ...]
    modes: tuple[Mode, ...]
    clocks: tuple[ClockMode, ...]
    blends: tuple[BlendLaw, ...]
    options: SimOptions
    status: tuple[Status, ...]
    t_stop: np.ndarray
    messages: tuple[str, ...]
    settling_time: float
    summary: Summary
    series: Series | None
    engine: str = "numpy"

    @property
    def mode(self) -> Mode:
        """The batch's mode (all scenarios share it; see ``modes`` otherwise)."""
        if any(m is not self.modes[0] for m in self.modes):
            raise InvalidParameter("mode", [m.value for m in self.modes], "differs between scenarios; use modes")
        return self.modes[0]

    def scenario_summary(self, i: int) -> dict[str, Any]:
        """The JSON summary of scenario ``i`` (keys documented in docs/guide.md, All commands)."""
        s = self.summary

        def f(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "scenario": self.names[i],
            "mode": self.modes[i].value,
            "status": self.status[i].value,
            "message": self.messages[i],
            "t_final": self.options.t_final,
            "t_stop": f(self.t_stop[i]),
            "dt": self.options.dt,
            "control_period": self.options.control_period,
            "clock": self.clocks[i].value,
            "blend": self.blends[i].value,
            "settling_time": f(self.settling_time),
            "max_abs_error_after_settling": f(s.max_abs_error_after_settling[i]),
            "funnel_violations": int(s.funnel_violations[i]),
            "min_constraint_margin": f(s.min_margin[i]),
            "t_min_constraint_margin": f(s.t_min_margin[i]),
            "first_exit_time": f(s.first_exit_time[i]),
            "handovers": int(s.handovers[i]),
            "autonomy_time": f(s.autonomy_time[i]),
            "peak_tau": [f(x) for x in s.peak_tau[i]],
            "peak_u_s": [f(x) for x in s.peak_u_s[i]],
            "max_abs_z_eta": f(s.max_abs_z_eta[i]),
            "max_abs_z_V": f(s.max_abs_z_V[i]),
            "min_dwell": f(s.min_dwell[i]),
        }


class Accumulators(NamedTuple):
    """The running summaries (each (B,) or (B, 3)) while a simulation runs; both engines start
    from :func:`initial_accumulators` and end in :func:`make_result`. See :class:`Summary`."""

    min_margin: np.ndarray
    t_min_margin: np.ndarray
    first_exit: np.ndarray
    max_err: np.ndarray
    funnel_viol: np.ndarray
    handovers: np.ndarray
    peak_tau: np.ndarray
    peak_u: np.ndarray
    autonomy_time: np.ndarray
    max_z_eta: np.ndarray
    max_z_V: np.ndarray
    last_switch: np.ndarray
    max_speed: np.ndarray
    min_dwell: np.ndarray


def initial_accumulators(polytope: Polytope, eta0: np.ndarray, V0: np.ndarray) -> Accumulators:
    """The summaries before the first step: the initial margin and speed, NaN where nothing happened yet."""
    B = eta0.shape[0]
    margin0 = polytope.signed_margin(eta0)
    return Accumulators(
        min_margin=margin0.copy(), t_min_margin=np.zeros(B), first_exit=np.where(margin0 < 0, 0.0, np.nan),
        max_err=np.full(B, np.nan), funnel_viol=np.zeros(B, dtype=np.int64), handovers=np.zeros(B, dtype=np.int64),
        peak_tau=np.zeros((B, 3)), peak_u=np.zeros((B, 3)), autonomy_time=np.zeros(B), max_z_eta=np.zeros(B),
        max_z_V=np.zeros(B), last_switch=np.full(B, np.nan), max_speed=np.linalg.norm(V0, axis=1),
        min_dwell=np.full(B, np.nan),
    )


def make_result(problem, rows, options, *, status, t_stop, messages, settle_after, acc: Accumulators, eta, V,
                series, engine: str) -> SimResult:
    """The :class:`SimResult` of a run (both engines build theirs here); ``rows`` is
    ``(modes, clocks, blends)``, one per scenario."""
    modes, clocks, blends = rows
    summary = Summary(
        min_margin=acc.min_margin, t_min_margin=acc.t_min_margin, max_abs_error_after_settling=acc.max_err,
        funnel_violations=acc.funnel_viol, handovers=acc.handovers, peak_tau=acc.peak_tau,
        peak_u_s=acc.peak_u, autonomy_time=acc.autonomy_time, first_exit_time=acc.first_exit,
        max_abs_z_eta=acc.max_z_eta, max_abs_z_V=acc.max_z_V, min_dwell=acc.min_dwell,
        last_switch_time=acc.last_switch, max_speed=acc.max_speed, final_eta=eta, final_V=V,
    )
    return SimResult(
        names=problem.names, modes=tuple(modes), clocks=tuple(clocks), blends=tuple(blends), options=options,
        status=tuple(status), t_stop=t_stop, messages=tuple(messages), settling_time=float(settle_after),
        summary=summary, series=series, engine=engine,
    )


def concatenate_results(parts) -> SimResult:
    """One :class:`SimResult` from the results of consecutive row chunks of one batch, in order.

    Summaries only (no series); ``options`` and ``settling_time`` are taken from the first part
    (every part ran with the same options). ``engine`` is the parts' engine, or the distinct
    engines joined by ``+`` in order of first use when the parts ran on different engines.
    """
    parts = list(parts)
    if not parts:
        raise InvalidParameter("parts", parts, "needs at least one simulation result")
    if len(parts) == 1:
        return parts[0]
    summary = Summary(*(np.concatenate([getattr(p.summary, f.name) for p in parts]) for f in fields(Summary)))
    engines = list(dict.fromkeys(p.engine for p in parts))
    return SimResult(
        names=sum((p.names for p in parts), ()), modes=sum((p.modes for p in parts), ()),
        clocks=sum((p.clocks for p in parts), ()), blends=sum((p.blends for p in parts), ()),
        options=parts[0].options, status=sum((p.status for p in parts), ()),
        t_stop=np.concatenate([p.t_stop for p in parts]), messages=sum((p.messages for p in parts), ()),
        settling_time=parts[0].settling_time, summary=summary, series=None, engine="+".join(engines))


def failure_reason(out, g, i: int) -> str:
    dof = {"eta": "x y phi".split(), "V": "u v r".split()}
    for level, e, psi in (("eta", out.e_eta[i], out.psi_eta[i]), ("V", out.e_V[i], out.psi_V[i])):
        outside = np.flatnonzero(~(np.abs(e) < psi))
        if outside.size:
            j = int(outside[0])
            return (f"outside the funnel: |e_{level}[{dof[level][j]}]| = {abs(e[j]):.4g} "
                    f">= psi_{level} = {psi[j]:.4g}")
    for level, z, k, e, psi in (("eta", out.z_eta[i], g.k_eta, out.e_eta[i], out.psi_eta[i]),
                                ("V", out.z_V[i], g.k_V, out.e_V[i], out.psi_V[i])):
        over = np.flatnonzero(np.abs(z) >= k)
        if over.size:
            j = int(over[np.argmax(np.abs(z[over]))])
            return (f"|z_{level}[{dof[level][j]}]| = {abs(z[j]):.4g} >= k_{level} = {k:g} "
                    f"(|e| = {abs(e[j]):.4g}, psi = {psi[j]:.4g})")
    return "non-finite control output"
