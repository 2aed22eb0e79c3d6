"""The reading of a scenario under test: which shared law, which envelope clock, which sampling.

A :class:`Variant` names one reading of the paper's loop (human only or shared, the envelope clock
at handover, the blending law of eq. 46), the plant step and controller period it is simulated at,
and an optional robustness modification of the scenario (``patch``: saturation, disturbance, model
mismatch) or of the loop itself (``faults``: replaced steps of the numpy loop, a planted fault as a
value, :class:`usv_verify.sim.types.Faults`). Every search, replay and certification of an invariance
claim takes one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from usv_verify.errors import InvalidParameter
from usv_verify.model.shared import BlendLaw
from usv_verify.sim.simulator import ClockMode, Faults, Mode, SimOptions

from .scenario import Scenario

__all__ = ["Variant"]


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which reading of the shared law is under test (ledger I-21, I-28), at plant step ``dt`` (s) and
    controller period ``dt * control_every`` (s), with an optional scenario modification ``patch`` and
    optional replaced loop steps ``faults`` (passed on as :attr:`SimOptions.faults`: such a run goes to
    the numpy engine)."""

    name: str = "consistent"
    mode: Mode = Mode.SHARED
    clock: ClockMode = ClockMode.RESTART
    blend: BlendLaw = BlendLaw.CONSISTENT
    dt: float = 0.0025
    control_every: int = 1
    patch: Callable[[Scenario], Scenario] | None = None
    faults: Faults | None = None

    def __post_init__(self) -> None:
        if self.faults is not None and not isinstance(self.faults, Faults):
            raise InvalidParameter("faults", self.faults, "must be a Faults (or None)")

    def options(self, horizon: float, *, refine: int = 1) -> SimOptions:
        """Simulation options over ``horizon`` (s), the plant step divided by ``refine`` and the
        controller period kept."""
        return SimOptions(t_final=horizon, dt=self.dt / refine, control_every=self.control_every * refine,
                          clock=self.clock, blend=self.blend, keep_series=False, faults=self.faults)

    def scenario(self, sc: Scenario) -> Scenario:
        return sc if self.patch is None else self.patch(sc)
