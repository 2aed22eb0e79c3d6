"""The paper's four simulation cases (section IV, Fig. 3-4) as named scenarios.

Each case is a scenario file, ``usv_verify/scenarios/files/<name>.toml``
(schema ``usv-verify.scenario/1``, read by :mod:`usv_verify.scenarios.config`);
:data:`PAPER_SCENARIOS` is loaded from those files on first use (not at
import), in the order pa1, pa2, pa3, pa4, and :func:`scenario_text` returns a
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

from collections.abc import Iterator, Mapping
from importlib import resources

from usv_verify.errors import UnknownName

from .scenario import INITIAL_OFFSET, PAPER_SWITCH, Scenario, stack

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

#: the shipped scenario files, in this order (package data ``usv_verify/scenarios/files``)
_PAPER_FILES = ("paper-fig3-pa1", "paper-fig3-pa2", "paper-fig4-pa3", "paper-fig4-pa4")


def scenario_names() -> list[str]:
    return list(_PAPER_FILES)


def scenario_text(name: str) -> str:
    """The text of the shipped scenario file ``name``; raises :class:`UnknownName`."""
    if name not in _PAPER_FILES:
        raise UnknownName("scenario", name, list(_PAPER_FILES))
    return resources.files(__package__).joinpath("files", f"{name}.toml").read_text(encoding="utf-8")


def get_scenario(name: str) -> Scenario:
    """The named paper scenario; raises :class:`UnknownName` listing the valid names."""
    try:
        return PAPER_SCENARIOS[name]
    except KeyError as err:
        raise UnknownName("scenario", name, scenario_names()) from err


def _load_paper_scenarios() -> dict[str, Scenario]:
    from .config import load_scenario

    out = {}
    for name in _PAPER_FILES:
        cfg = load_scenario(scenario_text(name), source=f"usv_verify/scenarios/files/{name}.toml")
        if cfg.scenario.name != name:
            raise AssertionError(f"scenario file {name}.toml names itself {cfg.scenario.name!r}")
        out[name] = cfg.scenario
    return out


class _ShippedScenarios(Mapping):
    """The paper's four scenarios by name, parsed from their files on first access (not at import)."""

    def __init__(self) -> None:
        self._loaded: dict[str, Scenario] | None = None

    def _data(self) -> dict[str, Scenario]:
        if self._loaded is None:
            self._loaded = _load_paper_scenarios()
        return self._loaded

    def __getitem__(self, name: str) -> Scenario:
        return self._data()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(_PAPER_FILES)

    def __len__(self) -> int:
        return len(_PAPER_FILES)

    def __contains__(self, name: object) -> bool:
        return name in _PAPER_FILES


PAPER_SCENARIOS: Mapping[str, Scenario] = _ShippedScenarios()
