"""The reading of a scenario under test: which shared law, which envelope clock, which sampling.

A :class:`Variant` names one reading of the paper's loop (human only or shared, the envelope clock
at handover, the blending law of eq. 46), the plant step and controller period it is simulated at,
and an optional robustness modification of the scenario (``patch``: saturation, disturbance, model
mismatch). Every search, replay and certification of an invariance claim takes one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from usv_verify.model.shared import BlendLaw
from usv_verify.sim.simulator import ClockMode, Mode, SimOptions

from .scenario import Scenario

__all__ = ["Variant"]


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which reading of the shared law is under test (ledger I-21, I-28), at plant step ``dt`` (s) and
    controller period ``dt * control_every`` (s), with an optional scenario modification ``patch``."""

    name: str = "consistent"
    mode: Mode = Mode.SHARED
    clock: ClockMode = ClockMode.RESTART
    blend: BlendLaw = BlendLaw.CONSISTENT
    dt: float = 0.0025
    control_every: int = 1
    patch: Callable[[Scenario], Scenario] | None = None

    def options(self, horizon: float, *, refine: int = 1) -> SimOptions:
        """Simulation options over ``horizon`` (s), the plant step divided by ``refine`` and the
        controller period kept."""
        return SimOptions(t_final=horizon, dt=self.dt / refine, control_every=self.control_every * refine,
                          clock=self.clock, blend=self.blend, keep_series=False)

    def scenario(self, sc: Scenario) -> Scenario:
        return sc if self.patch is None else self.patch(sc)
