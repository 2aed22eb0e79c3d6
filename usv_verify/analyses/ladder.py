"""Controller-period ladders: does an exit vanish as the sampled loop approaches continuous time?

A falsifying run of the sampled-data loop (controller held for ``h``) is a finding about the
*implementation*. Whether it says something about the continuous-time design (the object of the
paper's theorems) is an empirical question: re-run the same case with the controller period cut by
the factors of a ladder (default 1, 2, 4, 10: down to a tenth of the default), plant step cut with
it, and look at the exit depth. The ledger's rule (docs/interpretations.md, I-41): a breach is
called a *sampling effect* only when the ladder shows it vanishing, and it is a *finding about the
design* when it persists at the finest period.

The ladder is only evidence at the periods it ran: "vanishes at h/10" does not prove that the
continuous loop is inside, and "persists at h/10" does not prove the continuous loop exits (a
certified enclosure does that, :mod:`usv_verify.analyses.certify`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from usv_verify.errors import InvalidParameter

__all__ = ["LADDER_FACTORS", "Rung", "PeriodLadder", "period_ladder"]

#: the default ladder: the controller period divided by these factors (down to a tenth)
LADDER_FACTORS = (1, 2, 4, 10)

#: a run of the case at a plant step and controller period: ``(min_margin, status, message)``
RunAt = Callable[[float, int], tuple[float, str, str]]


@dataclass(frozen=True)
class Rung:
    """One period of the ladder: ``period`` (s), plant step ``dt`` (s), what the run did."""

    factor: int
    period: float
    dt: float
    min_margin: float
    status: str
    message: str

    @property
    def exits(self) -> bool:
        """The run leaves P_a or its closed loop breaks (a status other than ``ok``)."""
        return self.status != "ok" or self.min_margin < 0

    @property
    def depth(self) -> float:
        """How far outside (m); a broken loop (status not ok) counts as depth ``inf``."""
        if self.status != "ok":
            return math.inf
        return max(0.0, -self.min_margin)

    def to_json(self) -> dict:
        return {"factor": self.factor, "period": self.period, "dt": self.dt, "min_margin": self.min_margin,
                "status": self.status, "exits": self.exits, "message": self.message}


@dataclass(frozen=True)
class PeriodLadder:
    """The rungs, coarsest first, and the finding they support."""

    rungs: tuple[Rung, ...]

    @property
    def finding(self) -> str:
        """``persists`` (the finest rung still exits), ``vanishes`` (the coarsest exits, the finest
        does not: a sampling effect at these periods), ``none`` (no rung exits) or ``appears``
        (only finer rungs exit)."""
        first, last = self.rungs[0], self.rungs[-1]
        if last.exits:
            return "persists"
        if first.exits:
            return "vanishes"
        return "appears" if any(r.exits for r in self.rungs) else "none"

    @property
    def vanishes_at(self) -> float | None:
        """The longest period from which on every finer rung stays inside (s), if the exit vanishes."""
        if self.finding != "vanishes":
            return None
        period = None
        for r in reversed(self.rungs):
            if r.exits:
                break
            period = r.period
        return period

    @property
    def depth_slope(self) -> float | None:
        """Least-squares slope of log(exit depth) against log(period) over the rungs that leave the
        set with a finite depth (at least two): about 1 when the depth shrinks in proportion to the
        period (the exit would vanish in the continuous-time limit if the trend held), about 0 when
        it does not shrink. None with fewer than two such rungs."""
        pts = [(math.log(r.period), math.log(r.depth)) for r in self.rungs
               if r.exits and math.isfinite(r.depth) and r.depth > 0]
        if len(pts) < 2:
            return None
        mx = sum(x for x, _ in pts) / len(pts)
        my = sum(y for _, y in pts) / len(pts)
        sxx = sum((x - mx) ** 2 for x, _ in pts)
        return sum((x - mx) * (y - my) for x, y in pts) / sxx if sxx > 0 else None

    def describe(self) -> str:
        depths = ", ".join(
            f"h = {r.period * 1e3:.3g} ms: " + (r.status if r.status != "ok" else
                                                 (f"out by {r.depth * 1e3:.3g} mm" if r.exits else
                                                  f"inside by {r.min_margin * 1e3:.3g} mm"))
            for r in self.rungs)
        head = {"persists": "persists down to a tenth of the controller period (a finding about the design "
                            "at these periods, not a sampling effect)",
                "vanishes": f"vanishes from h = {(self.vanishes_at or 0) * 1e3:.3g} ms on (a sampling effect "
                            f"at these periods)",
                "none": "no rung exits",
                "appears": "exits only at finer periods"}[self.finding]
        slope = self.depth_slope
        trend = "" if slope is None else (f"; exit depth ~ h^{slope:.2g} over the exiting rungs"
                                          + (" (shrinking with the period: the trend, not the ladder, points to"
                                             " a sampled-data effect)" if slope > 0.5 else ""))
        return f"{head}; {depths}{trend}"

    def to_json(self) -> dict:
        return {"finding": self.finding, "vanishes_at": self.vanishes_at, "depth_slope": self.depth_slope,
                "rungs": [r.to_json() for r in self.rungs], "description": self.describe()}


def period_ladder(run: RunAt, *, dt: float, control_every: int,
                  factors: tuple[int, ...] = LADDER_FACTORS) -> PeriodLadder:
    """Re-run a case with the controller period ``control_every * dt`` divided by each factor.

    ``run(dt, control_every)`` simulates the case (the controller period is their product); each
    rung divides the plant step by the factor and keeps ``control_every``, so period and step
    shrink together.
    """
    if not factors or any(not isinstance(f, int) or f < 1 for f in factors) or list(factors) != sorted(factors):
        raise InvalidParameter("factors", factors, "must be increasing integers >= 1")
    if not dt > 0:
        raise InvalidParameter("dt", dt, "must be > 0 (s)")
    rungs = []
    for f in factors:
        sub = dt / f
        margin, status, message = run(sub, control_every)
        rungs.append(Rung(factor=f, period=sub * control_every, dt=sub, min_margin=float(margin),
                          status=str(status), message=str(message)))
    return PeriodLadder(rungs=tuple(rungs))
