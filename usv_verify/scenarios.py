"""The paper's four simulation cases (section IV, Fig. 3-4) as named scenarios.

Each case is a scenario file, ``usv_verify/scenario_files/<name>.toml``
(schema ``usv-verify.scenario/1``, read by :mod:`usv_verify.config`);
:data:`PAPER_SCENARIOS` is loaded from those files when this module is
imported, in the order pa1, pa2, pa3, pa4, and :func:`scenario_text` returns a
file's text (``usv-verify scenarios --show NAME``).

The paper gives the sets (eq. 49-52) and the gains, and nothing else: no
reference equations, speeds, initial states, thresholds ``b1``/``b2``, guard
width ``sigma``, joystick gain or human input. Every value in the files that is
not in the paper is our choice, recorded there and in ``docs/interpretations.md``:

* references inside each set, at 0.05 m/s (a straight line for Fig. 3, a
  sinusoidal curve for Fig. 4), heading within ``|phi| <= 1.57``;
* initial state: the reference at t = 0 offset by (0.01 m, -0.01 m, 0.01 rad)
  (:data:`INITIAL_OFFSET`), moving with the reference (``V0 = J^T eta_d_dot(0)``),
  so that Remark 6 holds at both levels (``|z_eta(0)|, |z_V(0)| < k``);
* ``b1``, ``b2`` per set, with ``b2`` below half the set's narrowest width so
  that the constraints within ``b2`` of the vessel always fit in one group
  (``lemma1.near-b2``): ``b1 = 0.3``, ``b2 = 0.45`` for P_a1 (1 m wide),
  ``0.3``/``0.5`` (:data:`PAPER_SWITCH`) for the quadrants P_a2 and P_a4,
  ``0.1``/``0.15`` for P_a3 (0.35 m wide); see the note on eq. 20 units in the
  ledger (I-26);
* a constant full-deflection joystick that drives the vessel out of the set
  (the red lines of Fig. 3-4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .constraints import Polytope
from .controller import PAPER_DESIGN, FtppcDesign
from .disturbance import NO_DISTURBANCE, Disturbance
from .errors import UnknownName
from .human import DEFAULT_GAIN, Joystick
from .plant import CYBERSHIP2, VesselParams
from .reference import Reference
from .shared import SwitchParams
from .simulator import Problem, SimOptions

__all__ = [
    "Scenario",
    "PAPER_SCENARIOS",
    "PAPER_SWITCH",
    "INITIAL_OFFSET",
    "get_scenario",
    "scenario_names",
    "scenario_text",
    "stack",
]

#: default switch thresholds of a scenario file without ``[switch]`` (P_a2 and P_a4 use them)
PAPER_SWITCH = SwitchParams(b1=0.3, b2=0.5)
#: default ``[initial] offset`` (m, m, rad) from ``eta_d(0)``; the paper files state it explicitly
INITIAL_OFFSET = np.array([0.01, -0.01, 0.01])
INITIAL_OFFSET.setflags(write=False)

#: the shipped scenario files, in this order (package data ``usv_verify/scenario_files``)
_PAPER_FILES = ("paper-fig3-pa1", "paper-fig3-pa2", "paper-fig4-pa3", "paper-fig4-pa4")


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


def scenario_names() -> list[str]:
    return list(PAPER_SCENARIOS)


def scenario_text(name: str) -> str:
    """The text of the shipped scenario file ``name``; raises :class:`UnknownName`."""
    if name not in _PAPER_FILES:
        raise UnknownName("scenario", name, list(_PAPER_FILES))
    return resources.files(__package__).joinpath("scenario_files", f"{name}.toml").read_text(encoding="utf-8")


def get_scenario(name: str) -> Scenario:
    """The named paper scenario; raises :class:`UnknownName` listing the valid names."""
    try:
        return PAPER_SCENARIOS[name]
    except KeyError as err:
        raise UnknownName("scenario", name, scenario_names()) from err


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


def _load_paper_scenarios() -> dict[str, Scenario]:
    from .config import load_scenario  # config imports Scenario from here: load after it is defined

    out = {}
    for name in _PAPER_FILES:
        cfg = load_scenario(scenario_text(name), source=f"usv_verify/scenario_files/{name}.toml")
        if cfg.scenario.name != name:
            raise AssertionError(f"scenario file {name}.toml names itself {cfg.scenario.name!r}")
        out[name] = cfg.scenario
    return out


PAPER_SCENARIOS: dict[str, Scenario] = _load_paper_scenarios()
