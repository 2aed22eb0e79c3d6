"""A certified run of one scenario and what it established: :func:`certify_case`, :func:`certify_witness`.

:func:`certify_case` runs :class:`~usv_verify.analyses.certify.enclosure._Loop`
and reports a :class:`CertifyResult` (the margin interval over continuous
time, the barrier question of Theorem 1, the width of the enclosure) with its
:class:`CertStatus`; :func:`certify_witness` certifies an invariance witness
(Theorem 3); :func:`float_containment` checks that the floating-point
simulator stays inside the enclosure.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from flint import arb, ctx

from usv_verify.analyses.intervals import Undecided
from usv_verify.errors import InvalidParameter, coerce_enum
from usv_verify.model.controller import FtppcDesign
from usv_verify.model.human import Joystick
from usv_verify.model.shared import BlendLaw
from usv_verify.sim.types import ClockMode, Mode, Status

from .enclosure import _hi, _lo, _Loop, _Stop

__all__ = ["CertifyResult", "certify_case", "certify_witness", "float_containment"]


@dataclass
class CertifyResult:
    """What one certified run established (units: m for margins and widths, s for times).

    ``min_margin_lower``/``min_margin_upper``: a rigorous interval for the smallest signed margin
    to P_a over continuous time on ``[0, t_reached]``; ``certified``: the enclosure decides the
    question (exit: upper < 0; no exit: lower > 0 over the whole horizon; a barrier breach of the
    engaged autonomy: the loop certainly stops) with every decision along the way decided.
    ``barrier_max_upper`` bounds ``max_i |z_i|/k_i`` over the control samples with the autonomy
    engaged; ``barrier_holds`` (Theorem 1's question, autonomy mode): True when that bound is
    below 1 over the whole horizon, False when the loop certainly breaks the barrier, None when
    undecided or never engaged.
    """

    scenario: str
    mode: str
    clock: str
    blend: str
    dt: float
    control_every: int
    horizon: float
    t_reached: float
    status: CertStatus
    certified: bool
    min_margin_lower: float
    min_margin_upper: float
    t_min_margin_upper: float
    barrier_max_upper: float | None
    barrier_holds: bool | None
    enclosure_width_max: float
    enclosure_width_final: float
    undecided_switch_decisions: dict[str, Any]
    handovers: list[float]
    width_at_handovers: list[list[float]]
    method: str
    prec: int
    order: int
    seconds: float
    message: str = ""
    width_trace: list[list[float]] = field(default_factory=list)
    samples: list = field(default_factory=list, repr=False)  # (t, [6 arb]) per control sample

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "samples"}



class CertStatus(enum.StrEnum):
    """What a certification established (the ``status`` of :class:`CertifyResult`): not a run's
    :class:`usv_verify.sim.types.Status`, which says how a run ended, but what the enclosure proves."""

    EXIT = "exit certified"  # the whole margin interval went below 0: the exit is proved
    BARRIER = "barrier"  # the enclosure certifies |z| >= k (barrier breached or Remark 6 failed)
    INSIDE = "inside certified"  # the margin interval stayed above 0 over the horizon
    UNDECIDED = "undecided"  # a switch decision or the sign of the margin could not be decided



# -- entry points --------------------------------------------------------------------------------

METHOD = ("per plant step: Picard-Lindelof a-priori box, Taylor series of order {p} by automatic "
          "differentiation in arb with the Lagrange remainder over the box; per control period: "
          "mean-value form with the derivative enclosed by forward-mode duals over the enclosure, "
          "state kept as c + B s (Lohner's QR method); continuous-time margin per step: "
          "the larger of the chord bound (end points - dt^2/8 max(sup g'', 0)) and the second-order "
          "Taylor bound (inf g'' over the a-priori box); prec {prec} bits")


def certify_case(scenario, *, mode="shared", clock="restart", blend="consistent", dt=None, control_every=None,
                 horizon=None, eta0=None, V0=None, joystick: Joystick | None = None, prec: int = 53,
                 order: int = 6, trace_every: int = 40, name: str | None = None,
                 naive: bool = False, until_exit: bool = False) -> CertifyResult:
    """Certify one closed-loop run of ``scenario`` (defaults: its own step, period, horizon, initial
    state and joystick). ``prec`` arb precision (bits); ``order`` of the Taylor series; the width of
    the position enclosure is recorded every ``trace_every`` control samples (``width_trace``).
    ``naive`` propagates the interval hull instead of ``c + B s`` (a measurement of the wrapping
    effect, not a method to use). ``until_exit`` stops at the first control sample where the exit is
    proved (status ``exit certified``; the margin interval is then that of the smallest margin up to
    ``t_reached``, and the barrier question is left open: ``barrier_holds`` None)."""
    mode = coerce_enum(Mode, "mode", mode)
    clock, blend = coerce_enum(ClockMode, "clock", clock), coerce_enum(BlendLaw, "blend", blend)
    dt = float(scenario.dt if dt is None else dt)
    ce = int(scenario.control_every if control_every is None else control_every)
    horizon = float(scenario.t_final if horizon is None else horizon)
    eta0 = np.asarray(scenario.eta0 if eta0 is None else eta0, dtype=float).reshape(3)
    V0 = np.asarray(scenario.V0 if V0 is None else V0, dtype=float).reshape(3)
    js = scenario.joystick if joystick is None else joystick
    if mode is not Mode.HUMAN and not isinstance(scenario.controller, FtppcDesign):
        raise InvalidParameter("controller", getattr(scenario.controller, "name", "?"),
                               "certify supports the FTPPC design (usv_verify.model.controller.FtppcDesign)")
    saved = ctx.prec
    ctx.prec = prec
    t0 = time.perf_counter()
    loop = _Loop(scenario, mode, clock, blend, dt, ce, horizon, eta0, V0, js, order, naive)
    stop_status, message, undecided = None, "", {"count": 0, "first_time": None, "what": None}
    early = False
    try:
        early = loop.run(trace_every, until_exit)
    except Undecided as u:
        stop_status, message = CertStatus.UNDECIDED, f"undecided decision: {u.what}"
        undecided = {"count": 1, "first_time": loop.samples[-1][0] if loop.samples else 0.0, "what": u.what}
    except _Stop as s:
        stop_status, message = s.status, f"{s.status} at t = {loop.samples[-1][0]:.4f} s: {s.why}"
    finally:
        ctx.prec = saved
    seconds = time.perf_counter() - t0
    t_reached = loop.samples[-1][0] if loop.samples else 0.0
    lo, hi = loop.min_lo, loop.min_hi
    if hi < 0:
        status, certified = CertStatus.EXIT, True
    elif stop_status in (Status.BARRIER_BREACHED, Status.PRECONDITION_FAILED):
        status, certified = CertStatus.BARRIER, True
    elif stop_status == CertStatus.UNDECIDED:
        status, certified = CertStatus.UNDECIDED, False
    elif lo > 0:
        status, certified = CertStatus.INSIDE, True
    else:
        status, certified = CertStatus.UNDECIDED, False
        message = message or f"the margin interval [{lo:.3g}, {hi:.3g}] contains 0"
    return CertifyResult(
        scenario=name or scenario.name, mode=mode.value, clock=clock.value, blend=blend.value, dt=dt,
        control_every=ce, horizon=horizon, t_reached=t_reached, status=status, certified=certified,
        min_margin_lower=lo, min_margin_upper=hi, t_min_margin_upper=loop.t_min_hi,
        barrier_max_upper=loop.barrier_max,
        barrier_holds=(None if loop.barrier_max is None or stop_status == CertStatus.UNDECIDED or early
                       else stop_status is None and loop.barrier_max < 1),
        enclosure_width_max=loop.width_max,
        enclosure_width_final=loop.width_now, undecided_switch_decisions=undecided,
        handovers=loop.handovers, width_at_handovers=loop.width_at_handovers,
        method=("NAIVE interval hull propagation; " if naive else "") + METHOD.format(p=order, prec=prec), prec=prec, order=order, seconds=round(seconds, 3),
        message=message or ("stopped: " + stop_status if stop_status else
                            f"stopped at the first proved exit, t = {t_reached:.4f} s" if early else "completed"),
        width_trace=loop.trace, samples=loop.samples)


def certify_witness(witness: dict, *, scenario=None, **kwargs) -> CertifyResult:
    """Certify an invariance witness (layout of :mod:`usv_verify.claims.invariance_claims`): its
    variant (mode, clock, blend, dt, control_every, with ``refine``), domain and case."""
    from usv_verify.analyses.adversaries import family_from_json
    from usv_verify.scenarios import PAPER_SCENARIOS

    sc = scenario if scenario is not None else PAPER_SCENARIOS[witness["scenario"]]
    var = witness.get("variant", {})
    refine = int(witness.get("refine", 1))
    case = witness["case"]
    family = family_from_json(case["family"])  # an adversary family and a unit point of its box
    cases = family.decode(sc, np.asarray(case["x"], dtype=float)[None])
    js, eta0, V0, horizon = cases.joystick, cases.eta0[0], cases.V0[0], family.horizon
    return certify_case(
        sc, mode=var.get("mode", "shared"), clock=var.get("clock", "restart"), blend=var.get("blend", "consistent"),
        dt=float(var.get("dt", 0.0025)) / refine, control_every=int(var.get("control_every", 1)) * refine,
        horizon=horizon, eta0=eta0, V0=V0, joystick=js,
        name=f"{sc.name} / {witness.get('claim_id', 'witness')}", **kwargs)


def float_containment(result: CertifyResult, scenario, *, joystick: Joystick | None = None, eta0=None, V0=None,
                      refine: int = 1, samples=None, slack: float = 0.0) -> dict[str, Any]:
    """Run the floating-point simulator (numpy engine) on the same case and check that its state at
    every control sample lies in the enclosure. ``refine`` divides the plant step (the controller
    period kept), so that RK4's own truncation error (the float run integrates with RK4, the
    enclosure holds the exact flow) shrinks by ``refine^4``. Returns the number of samples checked,
    the violations (time, component, distance outside the ball) and the largest distance of a float
    state from the ball's centre in units of its radius, and bounds on the float run's own error
    (``float_error_lower <= max |x_float - x_exact| <= float_error_upper`` over the samples and
    the six plant states, mixed units m, rad, m/s, rad/s). ``slack`` (absolute) widens every ball
    for the check: the float run carries its own rounding errors (about 1e-16 relative per
    operation), which at the start, where the enclosure is a point, exceed its radius."""
    from usv_verify.sim.simulator import SimOptions, simulate

    prob = scenario.problem(
        eta0=np.asarray(scenario.eta0 if eta0 is None else eta0, dtype=float),
        V0=np.asarray(scenario.V0 if V0 is None else V0, dtype=float),
        joystick=scenario.joystick if joystick is None else joystick)
    opts = SimOptions(t_final=result.horizon, dt=result.dt / refine, control_every=result.control_every * refine,
                      clock=result.clock, blend=result.blend, engine="numpy")
    res = simulate(prob, result.mode, opts)
    se = res.series
    samples = result.samples if samples is None else samples
    tmap = {round(float(t), 9): i for i, t in enumerate(se.t)}
    bad, checked, worst, err_hi, err_lo = [], 0, 0.0, 0.0, 0.0
    for t, X in samples:
        i = tmap.get(round(t, 9))
        if i is None:
            continue
        fl = list(se.eta[i, 0]) + list(se.V[i, 0])
        checked += 1
        for j in range(6):
            b = X[j]
            y = arb(float(fl[j]))
            r = float(b.rad())
            dist = abs(y - b.mid())
            if r > 0:
                worst = max(worst, float(dist.upper()) / r)
            err_hi = max(err_hi, _hi(dist + b.rad()))
            err_lo = max(err_lo, _lo(dist - b.rad()))
            if not arb(b.mid(), b.rad() + slack).contains(y):
                bad.append((t, j, float(dist.upper()) - r))
    return {"checked": checked, "violations": bad, "worst_in_radii": worst,
            "float_error_upper": err_hi, "float_error_lower": max(err_lo, 0.0)}
