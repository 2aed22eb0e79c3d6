"""Engagement under a reading: the controller state and reference target a hold starts from.

:func:`engage_under` re-engages the controller from each hand-over state's pre-engagement state under a
reading's design (:mod:`usv_verify.model.handover_readings`) and reference; :func:`restart_widths_for` gives
the restarted position widths under a reading.
"""

from __future__ import annotations

import numpy as np

from usv_verify.model.controller import FilterInit
from usv_verify.model.handover_readings import HandoverReading, shrunken_nearest_point
from usv_verify.scenarios.scenario import Scenario

from .states import HandoverState, _row_state, stack_states

__all__ = ["engage_under", "restart_widths_for"]


def engage_under(sc: Scenario, reading: HandoverReading, states: list[HandoverState], limits):
    """The reading's design and, per state, the engaged controller state and reference target.

    Returns ``(design, cstates (list of dicts), targets (B, 3) or None)``: the controller state after the
    engagement from ``state.before`` at ``(t, eta, V)`` (restart clock, bumpless filter), against the
    original reference or, for a target reading, the nearest point of the shrunken set.
    """
    design = reading.wrap(sc.controller, limits)
    targets = None
    if reading.target_shrink is not None:
        eta = np.stack([s.eta for s in states])
        targets, _ = shrunken_nearest_point(sc.polytope, eta, reading.target_shrink * sc.switch.b2)
    rows = np.array([True])
    out = []
    for i, s in enumerate(states):
        pre = stack_states([s.before])
        if targets is None:
            eta_d, eta_d_dot = sc.reference.evaluate(s.t)
        else:
            eta_d, eta_d_dot = targets[i:i + 1], np.zeros((1, 3))
        cs = design.engage(pre, rows, s.t, s.eta[None], s.V[None], eta_d, eta_d_dot, restart_clock=True,
                           init=FilterInit.VELOCITY)
        out.append(_row_state(cs, 0))
    return design, out, targets


def restart_widths_for(reading: HandoverReading, design, eta, eta_d) -> np.ndarray:
    """The restarted position widths ``psi_eta(t_h)`` (B, 3) under ``reading`` (the paper's unless it caps them)."""
    from usv_verify.model.handover_readings import restart_widths
    return restart_widths(design, eta, eta_d, reading.cap_factor, reading.z_max)
