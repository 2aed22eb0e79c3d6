"""What the autonomy does once it has the vessel: hand-over states, autonomy-only holds, effort and dwell.

Theorem 3's argument is that the switch hands the vessel to the autonomy near a face and the autonomy
keeps it in P_a. This package measures that step on its own:

1. **Hand-over states** (:func:`collect_handovers`). The shared-mode trajectories of a scenario (its
   own case, and a sample of the invariance search's human inputs: the families it is given, decoded
   from seeded uniform points of their unit boxes, initial states repaired into P_a and R_s) run in
   the numpy engine with a subclass of its loop (:class:`.states._SnapshotLoop`) that snapshots, at every
   engagement of the autonomy, the full state: time, eta, V, the reference, the controller state
   before and after the engagement (filter ``alpha_c``, ``kappa_hat``, ``Mhat'``, the envelope's clock
   origin and restarted widths) and the switch state. It also records how long each engagement holds
   (until the switch hands back; censored at the horizon). The same loop with the same records runs
   compiled (:mod:`usv_verify.sim.compiled_snapshots`, the compiled engine's phases) wherever the compiled
   engine can run the trajectories and no engine is forced; the two agree to rounding.
2. **Holds** (:func:`hold_sampled`). From each hand-over state (and from perturbations of it,
   :func:`perturb`) the switch is held on the autonomy (k = 0, ``Mode.AUTO`` with the snapshot's
   controller state installed by the subclass :class:`.sampled._HoldLoop`) for ``hold`` seconds, or until the
   vessel is back in R_s and settled on its reference (``|e_eta| <= psi_inf`` and ``|J V - eta_d_dot| <=
   psi_inf_V`` per DOF, the design's steady-state widths: passing through the reference at speed is not
   settled; the metrics stop there). The margin to
   P_a is evaluated after every plant step. The rows of a batch start at different hand-over times: each
   row's reference (and a disturbance) is shifted to its own clock, the envelope clock origin with it.
   Compiled (:mod:`usv_verify.sim.compiled_sampled`) where it can (no disturbance, no path kept, no
   engine forced), else the numpy loop.
3. **Continuous time** (:func:`hold_continuous`). The same hold integrated by DOP853 (rtol 1e-8) with
   the controller evaluated inside the right-hand side (the continuous controller of the theorems; the
   21-state loop of :class:`usv_verify.sim.continuous.ClosedLoop`), the first exit located by an event:
   compiled (:mod:`usv_verify.sim.compiled_holds`: scipy's DOP853 step for step, events on its dense
   output) or, as the reference, ``solve_ivp`` (``integrator="solve_ivp"``).
4. **Readings** (:mod:`usv_verify.model.handover_readings`, none of them the paper's) are applied from the
   hand-over on: the controller state is re-engaged from the snapshot's pre-engagement state under the
   reading's design and reference.
5. **Dwell** (:func:`dwell_ladder`): the autonomy's hold durations from the switch series of the same
   trajectories at a ladder of controller periods (plant step cut with it).

Everything is taken from the :class:`~usv_verify.scenarios.scenario.Scenario`: set, switch, design,
plant, disturbance, actuator limits (CyberShip II's default when the file has none), plant step,
controller period and horizon.

One pipeline, hand-over states -> engagement -> holds -> effort and dwell, one stage per submodule, each
importing only the ones before it:

* :mod:`.budget` -- :class:`HandoverBudget` and :func:`handover_budget` (what the studies may spend, per
  profile), :func:`actuator_limits`, :func:`face_label`, :func:`safe_set_test` (the helpers every stage uses);
* :mod:`.states` -- step 1: :class:`HandoverState`, :class:`Trajectory`, :class:`HandoverCampaign`,
  :func:`collect_handovers` (the snapshot loop and its compiled counterpart), :func:`select_states`,
  :func:`perturb`, and the loop driver and controller-state rows the later stages share;
* :mod:`.engagement` -- step 4: :func:`engage_under` (a reading's design, engaged controller states and
  targets), :func:`restart_widths_for`;
* :mod:`.sampled` -- step 2: :func:`hold_sampled`, :class:`HoldOutcome` (the hold loop, the shifted
  reference and disturbance, the settled test);
* :mod:`.continuous` -- step 3: :func:`hold_continuous`, :func:`hold_continuous_many`,
  :class:`ContinuousOutcome`, and the check's limits ``GRID_DT``, ``MAX_NFEV``, ``AFTER_EXIT``;
* :mod:`.dwell` -- step 5: :func:`dwell_ladder`, :func:`case_holds`, :func:`hold_durations`, :func:`quantiles`.

The names are re-exported here (``from usv_verify.analyses.handover import hold_sampled``). Each is looked
up at call time in the submodule that defines it: patch a constant or function there (e.g.
``usv_verify.analyses.handover.continuous.MAX_NFEV``), not on this package, where a patch changes nothing.
"""

from __future__ import annotations

from .budget import PROFILE_DEFAULTS, HandoverBudget, actuator_limits, face_label, handover_budget, safe_set_test
from .continuous import AFTER_EXIT, GRID_DT, MAX_NFEV, ContinuousOutcome, hold_continuous, hold_continuous_many
from .dwell import case_holds, dwell_ladder, hold_durations, quantiles
from .engagement import engage_under, restart_widths_for
from .sampled import HoldOutcome, hold_sampled
from .states import (CSTATE_FIELDS, HandoverCampaign, HandoverState, Trajectory, collect_handovers, perturb,
                     select_states, stack_states)

__all__ = [
    "HandoverBudget", "handover_budget", "actuator_limits", "face_label", "CSTATE_FIELDS",
    "HandoverState", "Trajectory", "HandoverCampaign", "collect_handovers", "select_states", "perturb",
    "engage_under", "HoldOutcome", "hold_sampled", "ContinuousOutcome", "hold_continuous", "hold_continuous_many",
    "hold_durations", "dwell_ladder", "case_holds", "quantiles", "restart_widths_for", "stack_states", "safe_set_test",
]
