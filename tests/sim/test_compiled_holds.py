"""The compiled continuous-time holds (sim/compiled_holds.py, sim/compiled_loop.py) against ``solve_ivp``.

The reference is :func:`usv_verify.analyses.handover.continuous.hold_continuous` with
``integrator="solve_ivp"`` (the right-hand side and both events called back in Python). The compiled path must
agree with it on holds that leave P_a and come back, holds that stay inside (the nearest-shrunken reading), a
hold that runs out of evaluations (the saturated reading) and holds that reach the barrier (a fast envelope);
the events must be located to the tolerance; the integrator must take scipy's DOP853 steps (same evaluation
count on short holds); and planted faults (a sign flipped in the compiled plant, the barrier event displaced)
must be caught by the same comparison. The scenario is P_a1 cut to 12 s (its own case hands over at 10.93 s
and 11.30 s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from usv_verify.analyses import handover as H
from usv_verify.analyses.handover import continuous as handover_continuous
from usv_verify.errors import InvalidParameter
from usv_verify.model.handover_readings import PAPER_HANDOVER, READINGS
from usv_verify.model.performance import FixedTimeEnvelope
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.sim import compiled_holds as CH
from usv_verify.sim import compiled_loop as CL
from usv_verify.sim.closed_loop import pack
from usv_verify.sim.continuous import ClosedLoop
from _marks import slow

#: agreement of the two integrators (rtol 1e-8, atol 1e-10 each; their right-hand sides differ in rounding,
#: which the stiff loop near the barrier amplifies into different step sequences): metres, seconds
MARGIN_TOL, TIME_TOL, SPEED_RTOL = 1e-5, 1e-6, 1e-6


@pytest.fixture(scope="module")
def pa1():
    return dataclasses.replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)


@pytest.fixture(scope="module")
def states(pa1):
    return H.collect_handovers(pa1, (), 0, 1).states


def _engaged(sc, reading, states):
    return H.engage_under(sc, reading, states, H.actuator_limits(sc)[0])


def _both(sc, reading, states, hold, i):
    design, cst, tg = _engaged(sc, reading, states)
    args = (sc, reading, states[i], cst[i], None if tg is None else tg[i], hold)
    ref = H.hold_continuous(*args, design=design, integrator="solve_ivp")
    new = H.hold_continuous(*args, design=design, integrator="compiled")
    return ref, new


def mismatches(a: H.ContinuousOutcome, b: H.ContinuousOutcome) -> list[str]:
    """What differs between two outcomes beyond the stated tolerances (empty: they agree)."""
    out = [k for k in ("status", "message", "face_min", "exit_face") if getattr(a, k) != getattr(b, k)]
    if (a.exit_time is None) != (b.exit_time is None) or (a.recovered_at is None) != (b.recovered_at is None):
        out.append("exit_time/recovered_at presence")
    elif a.exit_time is not None and abs(a.exit_time - b.exit_time) > TIME_TOL:
        out.append(f"exit_time {a.exit_time} {b.exit_time}")
    if abs(a.min_margin - b.min_margin) > MARGIN_TOL:
        out.append(f"min_margin {a.min_margin} {b.min_margin}")
    if abs(a.t_end - b.t_end) > TIME_TOL:
        out.append(f"t_end {a.t_end} {b.t_end}")
    if abs(a.peak_speed - b.peak_speed) > SPEED_RTOL * max(1.0, abs(a.peak_speed)):
        out.append(f"peak_speed {a.peak_speed} {b.peak_speed}")
    if a.exits != b.exits:
        out.append("exits")
    return out


@pytest.mark.parametrize("reading,i,hold,expect", [
    (PAPER_HANDOVER, 0, 5.0, "left P_a and came back"),
    ("capped-envelope", 1, 5.0, "left P_a and came back"),
    ("nearest-shrunken", 1, 1.5, "inside P_a for the 1.5 s hold"),
])
def test_compiled_holds_agree_with_solve_ivp(pa1, states, reading, i, hold, expect):
    reading = READINGS[reading] if isinstance(reading, str) else reading
    ref, new = _both(pa1, reading, states, hold, i)
    assert ref.message == expect, ref.message
    assert mismatches(ref, new) == []
    assert new.exits is ref.exits and new.nfev > 0


def test_a_hold_out_of_evaluations_fails_alike(pa1, states, monkeypatch):
    # read where hold_continuous looks it up (a patch of the package H would change nothing)
    monkeypatch.setattr(handover_continuous, "MAX_NFEV", 3000)  # the saturated reading is stiff from the start
    ref, new = _both(pa1, READINGS["saturated-antiwindup"], states, 5.0, 0)
    assert ref.status.value == "solver_failed" and mismatches(ref, new) == []
    assert new.nfev == ref.nfev == 3001 and new.message == ref.message


def test_integrator_takes_scipys_steps(pa1, states):
    """On short holds the rounding of the two right-hand sides has not yet changed a step: the same number of
    evaluations (scipy's initial step, error norm, step-size control and dense-output stages)."""
    for hold in (0.002, 0.02, 0.1):
        ref, new = _both(pa1, PAPER_HANDOVER, states, hold, 0)
        assert new.nfev == ref.nfev, hold
        assert abs(new.peak_speed - ref.peak_speed) < 1e-12 and abs(new.min_margin - ref.min_margin) < 1e-12


def _fast(sc):
    env = sc.controller.env_eta
    fast = FixedTimeEnvelope(psi0=env.psi0, psi_inf=1e-4, lam=20 * env.lam, p=env.p, d=env.d)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, env_eta=fast))


@slow
def test_barrier_event_is_located_to_the_tolerance(pa1, states):
    sc = _fast(pa1)
    ref, new = _both(sc, PAPER_HANDOVER, states, 5.0, 0)
    assert ref.status.value == new.status.value == "barrier_breached"
    assert mismatches(ref, new) == [] and abs(new.t_end - ref.t_end) < 1e-7
    # the barrier function of the reference solution changes sign at the compiled event time
    design, cst, _ = _engaged(sc, PAPER_HANDOVER, states)
    s = states[0]
    ode = ClosedLoop(sc.problem(controller=design, eta0=s.eta[None], V0=s.V[None]), state0=H.stack_states([cst[0]]))
    t_ev = s.t + new.t_end
    start = s.t + 0.5 * np.floor(new.t_end / 0.5)  # the chunk the event is in
    y = _ivp_state(ode, s, start, t_ev + 1e-3)
    assert _barrier(ode, t_ev - 1e-6, y(t_ev - 1e-6)) > 0 >= _barrier(ode, t_ev + 1e-6, y(t_ev + 1e-6))


def _barrier(ode, t, y):
    out = ode.output(t, y)
    if not out.valid[0]:
        return -1.0
    return min(ode.k_eta * (1 - 1e-4) - float(np.max(np.abs(out.z_eta[0]))),
               ode.k_V * (1 - 1e-4) - float(np.max(np.abs(out.z_V[0]))))


def _ivp_state(ode, s, start, stop):
    """The reference solution's dense output on ``[start, stop]`` (integrated from the hand-over)."""
    y0 = ode.y0
    if start > s.t:
        y0 = solve_ivp(ode.rhs, (s.t, start), y0, method="DOP853", rtol=1e-8, atol=1e-10).y[:, -1]
    return solve_ivp(ode.rhs, (start, stop), y0, method="DOP853", rtol=1e-8, atol=1e-10, dense_output=True).sol


def test_set_exit_is_located_to_the_tolerance(pa1, states):
    ref, new = _both(pa1, PAPER_HANDOVER, states, 5.0, 0)
    assert abs(new.exit_time - ref.exit_time) < TIME_TOL
    design, cst, _ = _engaged(pa1, PAPER_HANDOVER, states)
    s = states[0]
    ode = ClosedLoop(pa1.problem(controller=design, eta0=s.eta[None], V0=s.V[None]), state0=H.stack_states([cst[0]]))
    y = _ivp_state(ode, s, s.t, s.t + 0.5)
    margin = float(pa1.polytope.signed_margin(y(s.t + new.exit_time)[None, 0:3])[0])
    assert abs(margin) < 1e-5 * max(1.0, new.peak_speed)  # the exit is on the face (to its motion in 1e-6 s)


def _params(sc, reading, states, i):
    design, cst, tg = _engaged(sc, reading, states)
    prob = sc.problem(controller=design, eta0=states[i].eta[None], V0=states[i].V[None])
    clock = H.stack_states([cst[i]])
    y0 = pack(prob.eta0, prob.V0, clock.alpha_c, clock.kappa_hat, clock.Mhat)
    return prob, clock, y0, CL.loop_params(prob, clock)


def _compiled_outcome(sc, states, i, hold, params):
    prob, clock, y0, _ = _params(sc, PAPER_HANDOVER, states, i)
    r = CH.run_holds(prob, clock, y0, np.array([states[i].t]), hold, grid_dt=H.GRID_DT, after_exit=H.AFTER_EXIT,
                     max_nfev=H.MAX_NFEV, params=params)
    return handover_continuous._outcome_of(sc, r, 0, hold)


def test_packed_params_reproduce_the_hold(pa1, states):
    _, _, _, prm = _params(pa1, PAPER_HANDOVER, states, 0)
    ref, new = _both(pa1, PAPER_HANDOVER, states, 5.0, 0)
    assert mismatches(ref, _compiled_outcome(pa1, states, 0, 5.0, prm)) == []


def test_planted_sign_flip_in_the_compiled_plant_is_caught(pa1, states):
    _, _, _, prm = _params(pa1, PAPER_HANDOVER, states, 0)
    bad = prm._replace(PD=-prm.PD)  # the damping of eq. 2 with the wrong sign, in the compiled RHS only
    # a 1 s hold covers the own case's exit (0.40 s after the hand-over) at a fifth of the reference's cost
    ref = H.hold_continuous(pa1, PAPER_HANDOVER, states[0], _engaged(pa1, PAPER_HANDOVER, states)[1][0], None, 1.0,
                            integrator="solve_ivp")
    assert mismatches(ref, _compiled_outcome(pa1, states, 0, 1.0, prm)) == []
    assert mismatches(ref, _compiled_outcome(pa1, states, 0, 1.0, bad))


def test_planted_displaced_barrier_event_is_caught(pa1, states):
    sc = _fast(pa1)
    _, _, _, prm = _params(sc, PAPER_HANDOVER, states, 0)
    ref, _ = _both(sc, PAPER_HANDOVER, states, 5.0, 0)
    bad = prm._replace(barrier_tol=-0.5)  # the event fires at 1.5 k: only when the output turns invalid
    assert mismatches(ref, _compiled_outcome(sc, states, 0, 5.0, bad))


def test_integrator_choice(pa1, states):
    design, cst, _ = _engaged(pa1, PAPER_HANDOVER, states)
    prob = pa1.problem(controller=design)
    assert CH.choose_integrator(prob) == ("compiled", "supported")
    assert CH.choose_integrator(prob, "solve_ivp") == ("solve_ivp", "asked for")
    with CH.preferred_integrator("solve_ivp"):
        assert CH.choose_integrator(prob)[0] == "solve_ivp"
    with pytest.raises(InvalidParameter):
        CH.choose_integrator(prob, "euler")
    with pytest.raises(InvalidParameter):
        with CH.preferred_integrator("euler"):
            pass

    class Wrapped:  # a wrapped design (how a planted fault is passed in) runs on solve_ivp
        def __init__(self, d):
            self.d = d

        def __getattr__(self, k):
            return getattr(self.d, k)
    wrapped = pa1.problem(controller=Wrapped(design))
    assert CH.choose_integrator(wrapped)[0] == "solve_ivp"
    with pytest.raises(InvalidParameter):
        CH.choose_integrator(wrapped, "compiled")


def test_batched_holds_equal_single_ones(pa1, states):
    design, cst, _ = _engaged(pa1, PAPER_HANDOVER, states)
    many = H.hold_continuous_many(pa1, PAPER_HANDOVER, states, cst, None, 1.0, design=design)
    for i, s in enumerate(states):
        one = H.hold_continuous(pa1, PAPER_HANDOVER, s, cst[i], None, 1.0, design=design)
        assert one == many[i]
