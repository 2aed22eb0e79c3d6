"""What the hand-over studies may spend, and the helpers every stage uses.

:class:`HandoverBudget` (read from a profile's ``Budget`` by :func:`handover_budget`, defaults per profile in
:data:`PROFILE_DEFAULTS`), the scenario's actuator limits (:func:`actuator_limits`), a constraint row as text
(:func:`face_label`) and the R_s-and-P_a test of a batch of states (:func:`safe_set_test`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from usv_verify.errors import InvalidChoice, InvalidParameter
from usv_verify.model.constraints import constraint_groups
from usv_verify.model.handover_readings import DEFAULT_THRUST_LIMITS
from usv_verify.model.plant import body_to_earth
from usv_verify.model.shared import row_conditions
from usv_verify.profiles import ALIASES, DEFAULT_PROFILE
from usv_verify.scenarios.scenario import Scenario

__all__ = ["HandoverBudget", "PROFILE_DEFAULTS", "handover_budget", "actuator_limits", "face_label", "safe_set_test"]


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
