"""Planted faults with memory for the falsification benchmark, each a value (:class:`Faults`).

The benchmark's parameter faults (thresholds, lever gain, controller period) are all found by a coarse
push. The faults here are implementation bugs of the shared-control switch and of the lever path whose
counterexamples need *fine time structure* (a lever that changes within a few control periods) or the
*closed-loop human* (a lever that reacts to the switch). Each one replaces steps of the numpy loop
(:data:`usv_verify.sim.types.FAULTABLE_STEPS`) and is passed in as ``Variant(faults=fault.faults())``:

* :class:`TakeoverHoldoff` -- the take-over is held off after every lever movement, and the hold-off is
  re-triggered by each movement (a vibrating lever keeps the autonomy out): fine time structure;
* :class:`TapTakeBack` -- a lever tap while the autonomy intervenes hands back, latched until R_s (the
  take-back gesture is not refused outside R_s): fine time structure;
* :class:`FrozenIncrementalLever` -- an incremental lever path that does not track while the autonomy
  drives (lever moves made during an intervention are lost): closed-loop human (a lever pulled back at
  every intervention and pushed again at every hand-back ratchets the force);
* :class:`GrowingGrace` -- an uncapped take-over grace that grows with every intervention during which the
  operator eased off: closed-loop human (easing off at every intervention, pushing after it).

Why faults of the logic and not of the parameters: the shipped autonomy brakes with an impulse of a few
hundred newtons for 2 to 5 control periods whenever the vessel turns dangerous, so a stronger lever (6 N)
does not leave P_a1; only a fault that keeps the autonomy out, or hands back too early, does.

Memory. A fault such as a debounce counter needs state that lives for one simulation. The loop calls
``joystick_force`` first at every control sample and ``rk4_step`` once per plant step, so a control sample
with no plant step since the previous one is the first sample of a new simulation (the first sample of
a run, or the first after the previous run ended, whether at its horizon or because every row stopped):
:class:`LoopFault` starts its memory afresh there. The simulated time of the current sample is read off
the plant steps. ``tests/analyses/test_planted_targets.py`` checks that the same fault gives the same
result whatever ran before it.
"""

from __future__ import annotations

import numpy as np

from usv_verify._fast import lastall, lastany, lastmin
from usv_verify.model.human import joystick_force
from usv_verify.model.shared import switch_update_rows
from usv_verify.sim.simulator import Faults, rk4_step

__all__ = ["LoopFault", "TakeoverHoldoff", "TapTakeBack", "FrozenIncrementalLever", "GrowingGrace"]


class LoopFault:
    """A fault with per-simulation memory, given to the numpy loop as :meth:`faults`.

    Subclasses override :meth:`begin` (fresh memory), :meth:`force` (the lever path: lever (Bj, 3) ->
    force) and/or :meth:`switch` (eq. 47-48 per group). ``self.k`` is the
    aggregated switch (B,) in force before the current sample's update (1 human, 0 autonomy), as the
    human sees it; ``self.t`` the time (s) of the current control sample.
    """

    name = "loop-fault"
    description = ""

    def __init__(self) -> None:
        self._stepped = False
        self._t_next = 0.0
        self.t = 0.0
        self.k = None
        self._k_next = None

    # -- what a fault overrides ------------------------------------------------------------------------
    def begin(self) -> None:
        """Fresh memory at the first control sample of a simulation."""

    def force(self, lever, gain):
        return joystick_force(lever, gain)

    def switch(self, k_prev, row_safe, row_dangerous, rows):
        return switch_update_rows(k_prev, row_safe, row_dangerous, rows)

    # -- the loop's steps ------------------------------------------------------------------------------
    def _joystick_force(self, lever, gain):
        if not self._stepped:  # no plant step since the last sample: a new simulation starts here
            self.t, self.k, self._k_next = 0.0, None, None
            self.begin()
        else:
            self.t = self._t_next
            self.k = self._k_next
        self._stepped = False
        return self.force(np.asarray(lever, dtype=float), gain)

    def _rk4_step(self, eta, V, u, dt, t, plant, disturbance, rhs=None):
        self._stepped = True
        self._t_next = t + dt
        return rk4_step(eta, V, u, dt, t, plant, disturbance, rhs)

    def _switch_update_rows(self, k_prev, row_safe, row_dangerous, rows):
        k = self.switch(k_prev, row_safe, row_dangerous, rows)
        self._k_next = lastmin(k)
        return k

    def faults(self) -> Faults:
        return Faults(joystick_force=self._joystick_force, rk4_step=self._rk4_step,
                      switch_update_rows=self._switch_update_rows)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


class TakeoverHoldoff(LoopFault):
    """A take-over hold-off re-triggered by the lever: no group's k goes to 0 within ``n_hold`` control
    samples of a lever movement of more than ``delta`` (on any channel, between two consecutive samples)
    -- the take-over is deferred while the operator is "actively steering". Meant as a short pause after a
    deliberate input, the hold-off restarts at every movement, so a lever that moves at least once every
    ``n_hold`` samples keeps the autonomy out for good; a lever that moves once per segment delays a
    take-over by at most ``n_hold`` samples, and only right after the movement."""

    name = "take-over-hold-off-retriggered-by-lever"

    def __init__(self, n_hold: int = 4, delta: float = 0.25) -> None:
        super().__init__()
        self.n_hold, self.delta = int(n_hold), float(delta)
        self.description = (f"take-over held off for {self.n_hold} control samples after every lever step "
                            f"> {self.delta:g}, re-triggered by each step")

    def begin(self) -> None:
        self.prev = None
        self.since = None

    def force(self, lever, gain):
        moved = (np.zeros(lever.shape[0], dtype=bool) if self.prev is None
                 else np.max(np.abs(lever - self.prev), axis=-1) > self.delta)
        since = np.full(lever.shape[0], self.n_hold) if self.since is None else self.since + 1
        self.since = np.where(moved, 0, since)
        self.prev = lever
        return joystick_force(lever, gain)

    def switch(self, k_prev, row_safe, row_dangerous, rows):
        k = switch_update_rows(k_prev, row_safe, row_dangerous, rows)
        held = np.broadcast_to(self.since < self.n_hold, (k.shape[0],))[:, None]
        return np.where((k_prev == 1.0) & (k == 0.0) & held, 1.0, k)


class TapTakeBack(LoopFault):
    """A take-back gesture accepted in the dangerous set: a lever *tap* (one channel out of its deadband
    ``deadband`` for 1 to ``max_tap`` control samples, then back inside it) while the autonomy is engaged
    hands control back to the operator, and the hand-back is latched until the vessel is back in the safe
    set R_s (meant as "the operator takes over"; the gesture should be refused outside R_s)."""

    name = "tap-take-back-latched"

    def __init__(self, deadband: float = 0.2, max_tap: int = 10) -> None:
        super().__init__()
        self.deadband, self.max_tap = float(deadband), int(max_tap)
        self.description = (f"a lever tap (out of the {self.deadband:g} deadband for at most {self.max_tap} "
                            f"control samples) while the autonomy is engaged hands back, latched until R_s")

    def begin(self) -> None:
        self.run = None
        self.tap = None
        self.override = None

    def force(self, lever, gain):
        out = np.abs(lever) > self.deadband  # per channel: a tap on any axis
        run = np.zeros(lever.shape, dtype=int) if self.run is None else self.run
        self.tap = np.any(~out & (run >= 1) & (run <= self.max_tap), axis=-1)
        self.run = np.where(out, run + 1, 0)
        return joystick_force(lever, gain)

    def switch(self, k_prev, row_safe, row_dangerous, rows):
        k = switch_update_rows(k_prev, row_safe, row_dangerous, rows)
        B = k_prev.shape[0]
        engaged = lastmin(k_prev) == 0.0
        ov = np.zeros(B, dtype=bool) if self.override is None else self.override
        ov = (ov | (engaged & np.broadcast_to(self.tap, (B,)))) & ~lastall(row_safe)
        self.override = ov
        return np.where(ov[:, None], 1.0, k)


class FrozenIncrementalLever(LoopFault):
    """An incremental (velocity-form) lever path that does not track while the autonomy drives: the force
    command moves by ``gain * (lever - previous lever)`` at every sample the operator has control, and is
    frozen while the autonomy is engaged, so lever moves made during an intervention are lost and the
    command no longer matches the lever (bumpless transfer without output tracking). ``limit`` (N, N, N m,
    optional) clamps the command; None: no clamp."""

    name = "incremental-lever-frozen-in-auto"

    def __init__(self, limit=None) -> None:
        super().__init__()
        self.limit = None if limit is None else np.asarray(limit, dtype=float)
        self.description = ("incremental lever path frozen while the autonomy drives (no output tracking)"
                            + ("" if self.limit is None else f", clamped to {self.limit.tolist()}"))

    def begin(self) -> None:
        self.prev = None
        self.cmd = None

    def force(self, lever, gain):
        g = np.asarray(gain, dtype=float)
        if self.cmd is None:
            cmd = lever * g
        else:
            human = np.ones(self.cmd.shape[0], dtype=bool) if self.k is None else self.k == 1.0
            cmd = np.where(human[:, None], self.cmd + g * (lever - self.prev), self.cmd)
        if self.limit is not None:
            cmd = np.clip(cmd, -self.limit, self.limit)
        self.cmd, self.prev = cmd, lever
        return cmd


class GrowingGrace(LoopFault):
    """An adaptive take-over grace without a cap (fewer nuisance interventions for an attentive operator):
    an operator who *eases off* while the autonomy intervenes (his lever's largest deflection drops by more
    than ``delta`` between two samples of the intervention, and never rises by more than ``delta``) is
    judged attentive, and each such intervention lengthens the grace before the next take-over by
    ``step`` control samples -- a group's dangerous condition must then hold for that many consecutive
    samples before its k goes to 0; any other intervention resets the grace. Meant to be capped at a few
    samples, the grace has no cap."""

    name = "take-over-grace-growing-without-cap"

    def __init__(self, step: int = 4, delta: float = 0.25) -> None:
        super().__init__()
        self.step, self.delta = int(step), float(delta)
        self.description = (f"each hand-back after the operator eased off during the intervention lengthens the "
                            f"take-over grace by {self.step} control samples, with no cap; any other intervention "
                            f"resets it")

    def begin(self) -> None:
        self.prev = None
        self.eased = None
        self.fought = None
        self.level = None
        self.count = None

    def force(self, lever, gain):
        mag = np.max(np.abs(lever), axis=-1)
        if self.prev is not None and self.k is not None:
            B = self.k.shape[0]
            d = np.broadcast_to(mag - self.prev, (B,))
            engaged = self.k == 0.0
            self.eased = np.broadcast_to(self.eased, (B,)) | (engaged & (d < -self.delta))
            self.fought = np.broadcast_to(self.fought, (B,)) | (engaged & (d > self.delta))
        self.prev = mag
        return joystick_force(lever, gain)

    def switch(self, k_prev, row_safe, row_dangerous, rows):
        k = switch_update_rows(k_prev, row_safe, row_dangerous, rows)
        B = k.shape[0]
        if self.level is None:
            self.level = np.zeros(B)
            self.eased, self.fought = np.zeros(B, dtype=bool), np.zeros(B, dtype=bool)
        dangerous = lastany(row_dangerous[:, rows])
        count = np.zeros(k.shape) if self.count is None else self.count
        self.count = count = np.where(dangerous, count + 1, 0)
        k = np.where((k_prev == 1.0) & (k == 0.0) & (count <= self.step * self.level[:, None]), 1.0, k)
        before, after = lastmin(k_prev), lastmin(k)
        hb = (before == 0.0) & (after == 1.0)
        to = (before == 1.0) & (after == 0.0)
        good = np.broadcast_to(self.eased, (B,)) & ~np.broadcast_to(self.fought, (B,))
        self.level = np.where(hb, np.where(good, self.level + 1.0, 0.0), self.level)
        self.eased = np.where(hb | to, False, self.eased)
        self.fought = np.where(hb | to, False, self.fought)
        return k
