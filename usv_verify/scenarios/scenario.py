"""The scenario: one named, documented case with everything needed to simulate it in any mode.

A :class:`Scenario` bundles the model objects of the paper (set, reference, joystick, initial
state, switch, controller, plant) with the file's ``[simulation]`` values; :func:`stack` batches
scenarios that share set, switch, controller and plant into one :class:`Problem`. The scenario
files (:mod:`usv_verify.scenarios.config`) and the paper's four cases
(:mod:`usv_verify.scenarios.shipped`) build on this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usv_verify.model.constraints import Polytope
from usv_verify.model.controller import PAPER_DESIGN, FtppcDesign
from usv_verify.model.disturbance import NO_DISTURBANCE, Disturbance
from usv_verify.model.human import DEFAULT_GAIN, Joystick
from usv_verify.model.plant import CYBERSHIP2, VesselParams
from usv_verify.model.reference import Reference
from usv_verify.model.shared import SwitchParams
from usv_verify.sim.types import Problem, SimOptions

__all__ = ["Scenario", "PAPER_SWITCH", "INITIAL_OFFSET", "stack"]

#: default switch thresholds of a scenario file without ``[switch]`` (P_a2 and P_a4 use them)
PAPER_SWITCH = SwitchParams(b1=0.3, b2=0.5)
#: default ``[initial] offset`` (m, m, rad) from ``eta_d(0)``; the paper files state it explicitly
INITIAL_OFFSET = np.array([0.01, -0.01, 0.01])
INITIAL_OFFSET.setflags(write=False)



@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One named, documented case: everything needed to simulate it in any mode.

    ``t_final`` (s), ``dt`` (s) and ``control_every`` are the file's
    ``[simulation]`` values (:meth:`sim_options`).
    """

    name: str
    description: str
    polytope: Polytope
    reference: Reference
    joystick: Joystick
    eta0: np.ndarray
    V0: np.ndarray
    t_final: float = 30.0
    dt: float = 0.0025
    control_every: int = 1
    switch: SwitchParams = PAPER_SWITCH
    controller: FtppcDesign = PAPER_DESIGN
    plant: VesselParams = CYBERSHIP2
    joystick_gain: np.ndarray = field(default_factory=lambda: DEFAULT_GAIN.copy())
    disturbance: Disturbance = NO_DISTURBANCE
    actuator_limits: np.ndarray | None = None
    figure: str = ""

    def problem(self, **overrides) -> Problem:
        """A batch of one, with optional overrides of Problem fields."""
        fields = dict(
            controller=self.controller, polytope=self.polytope, switch=self.switch,
            reference=self.reference, joystick=self.joystick, eta0=self.eta0, V0=self.V0,
            plant=self.plant, joystick_gain=self.joystick_gain, disturbance=self.disturbance,
            actuator_limits=self.actuator_limits, names=(self.name,),
        )
        fields.update(overrides)
        return Problem(**fields)

    def sim_options(self, **overrides) -> SimOptions:
        """The scenario's :class:`SimOptions` (horizon, step, controller period), with overrides."""
        fields = dict(t_final=self.t_final, dt=self.dt, control_every=self.control_every)
        fields.update(overrides)
        return SimOptions(**fields)


def _same_polytope(a: Polytope, b: Polytope) -> bool:
    return a is b or (a.S.shape == b.S.shape and np.array_equal(a.S, b.S) and np.array_equal(a.T, b.T))


def stack(scenarios: list[Scenario]) -> Problem:
    """One batched Problem from scenarios that share set, switch, controller and plant."""
    first = scenarios[0]
    for s in scenarios[1:]:
        if (not _same_polytope(s.polytope, first.polytope) or s.switch != first.switch
                or s.controller != first.controller or s.plant != first.plant):
            raise ValueError("stack() needs scenarios sharing polytope, switch, controller and plant")
    refs = [s.reference for s in scenarios]
    ref = Reference(**{k: np.concatenate([getattr(r, k) for r in refs]) for k in ("c0", "c1", "A", "w", "phase")})
    kinds = {s.joystick.kind for s in scenarios}
    if len(kinds) != 1:
        raise ValueError("stack() needs scenarios with one joystick kind")
    js = [s.joystick for s in scenarios]
    joystick = Joystick(kind=js[0].kind, level=np.concatenate([j.level for j in js]),
                        level2=np.concatenate([j.level2 for j in js]),
                        t_start=js[0].t_start, t_switch=js[0].t_switch)
    return first.problem(
        reference=ref, joystick=joystick,
        eta0=np.stack([s.eta0 for s in scenarios]), V0=np.stack([s.V0 for s in scenarios]),
        names=tuple(s.name for s in scenarios),
    )
