"""The paper's four simulation cases (section IV, Fig. 3-4) as named scenarios.

The paper gives the sets (eq. 49-52) and the gains, and nothing else: no
reference equations, speeds, initial states, thresholds ``b1``/``b2``, guard
width ``sigma``, joystick gain or human input. Every value below that is not
in the paper is our choice, recorded here and in ``docs/interpretations.md``:

* references inside each set, at 0.05 m/s (a straight line for Fig. 3, a
  sinusoidal curve for Fig. 4), heading within ``|phi| <= 1.57``;
* initial state: the reference at t = 0 offset by (0.01 m, -0.01 m, 0.01 rad),
  moving with the reference (``V0 = J^T eta_d_dot(0)``), so that Remark 6
  holds at both levels (``|z_eta(0)|, |z_V(0)| < k``);
* ``b1``, ``b2`` per set, with ``b2`` below half the set's narrowest width so
  that the constraints within ``b2`` of the vessel always fit in one group
  (``lemma1.near-b2``): ``b1 = 0.3``, ``b2 = 0.45`` for P_a1 (1 m wide),
  ``0.3``/``0.5`` for the quadrants P_a2 and P_a4, ``0.1``/``0.15`` for P_a3
  (0.35 m wide); see the note on eq. 20 units in the ledger (I-26);
* a constant full-deflection joystick that drives the vessel out of the set
  (the red lines of Fig. 3-4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .constraints import PA1, PA2, PA3, PA4, Polytope
from .controller import PAPER_DESIGN, FtppcDesign
from .disturbance import NO_DISTURBANCE, Disturbance
from .errors import UnknownName
from .human import DEFAULT_GAIN, Joystick
from .plant import CYBERSHIP2, VesselParams, earth_to_body
from .reference import Reference
from .shared import SwitchParams
from .simulator import Problem

__all__ = ["Scenario", "PAPER_SCENARIOS", "get_scenario", "scenario_names", "stack"]

PAPER_SWITCH = SwitchParams(b1=0.3, b2=0.5)
INITIAL_OFFSET = np.array([0.01, -0.01, 0.01])


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One named, documented case: everything needed to simulate it in any mode."""

    name: str
    description: str
    polytope: Polytope
    reference: Reference
    joystick: Joystick
    eta0: np.ndarray
    V0: np.ndarray
    t_final: float = 30.0
    switch: SwitchParams = PAPER_SWITCH
    controller: FtppcDesign = PAPER_DESIGN
    plant: VesselParams = CYBERSHIP2
    joystick_gain: np.ndarray = field(default_factory=lambda: DEFAULT_GAIN.copy())
    disturbance: Disturbance = NO_DISTURBANCE
    figure: str = ""

    def problem(self, **overrides) -> Problem:
        """A batch of one, with optional overrides of Problem fields."""
        fields = dict(
            controller=self.controller, polytope=self.polytope, switch=self.switch,
            reference=self.reference, joystick=self.joystick, eta0=self.eta0, V0=self.V0,
            plant=self.plant, joystick_gain=self.joystick_gain, disturbance=self.disturbance,
            names=(self.name,),
        )
        fields.update(overrides)
        return Problem(**fields)


def _start_on(reference: Reference) -> tuple[np.ndarray, np.ndarray]:
    eta_d, eta_d_dot = reference.evaluate(0.0)
    eta0 = eta_d[0] + INITIAL_OFFSET
    V0 = earth_to_body(eta0[2], eta_d_dot[0])
    return eta0, V0


def _make(name, description, figure, polytope, reference, lever, switch=PAPER_SWITCH) -> Scenario:
    eta0, V0 = _start_on(reference)
    return Scenario(
        name=name, description=description, figure=figure, polytope=polytope, switch=switch,
        reference=reference, joystick=Joystick(kind="constant", level=lever), eta0=eta0, V0=V0,
    )


PAPER_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        _make(
            "paper-fig3-pa1",
            "Fig. 3, convex box P_a1 (eq. 49): straight line from (-1.75, -2.0) at heading 1.3 rad, "
            "0.05 m/s; the human pushes full ahead and leaves through y = 0.5 / x = -1.",
            "Fig. 3",
            PA1,
            Reference.line((-1.75, -2.0), 1.3, 0.05),
            (1.0, 0.0, 0.0),
            SwitchParams(b1=0.3, b2=0.45),
        ),
        _make(
            "paper-fig3-pa2",
            "Fig. 3, open quadrant P_a2 (eq. 50): straight line from (1.5, 0.5) at heading 0.4 rad, "
            "0.05 m/s; the human pushes full sway to starboard and leaves through y = 0.",
            "Fig. 3",
            PA2,
            Reference.line((1.5, 0.5), 0.4, 0.05),
            (0.0, -1.0, 0.0),
        ),
        _make(
            "paper-fig4-pa3",
            "Fig. 4, narrow box P_a3 (eq. 51): curve x = -1.925 + 0.05 sin(0.2 t), y = -1.2 + 0.05 t, "
            "phi = 1.2 + 0.2 sin(0.15 t); the human pushes full ahead and leaves through x = -1.75.",
            "Fig. 4",
            PA3,
            Reference(c0=[-1.925, -1.2, 1.2], c1=[0.0, 0.05, 0.0], A=[0.05, 0.0, 0.2], w=[0.2, 0.0, 0.15]),
            (1.0, 0.0, 0.0),
            SwitchParams(b1=0.1, b2=0.15),
        ),
        _make(
            "paper-fig4-pa4",
            "Fig. 4, open quadrant P_a4 (eq. 52): curve x = 1 + 0.04 t, y = 1 + 0.3 sin(0.2 t), "
            "phi = 0.3 sin(0.2 t); the human pushes full astern and leaves through x = 0.",
            "Fig. 4",
            PA4,
            Reference(c0=[1.0, 1.0, 0.0], c1=[0.04, 0.0, 0.0], A=[0.0, 0.3, 0.3], w=[0.0, 0.2, 0.2]),
            (-1.0, 0.0, 0.0),
        ),
    )
}


def scenario_names() -> list[str]:
    return list(PAPER_SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """The named paper scenario; raises :class:`UnknownName` listing the valid names."""
    try:
        return PAPER_SCENARIOS[name]
    except KeyError as err:
        raise UnknownName("scenario", name, scenario_names()) from err


def stack(scenarios: list[Scenario]) -> Problem:
    """One batched Problem from scenarios that share set, switch, controller and plant."""
    first = scenarios[0]
    for s in scenarios[1:]:
        if (s.polytope is not first.polytope or s.switch != first.switch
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
