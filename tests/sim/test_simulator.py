"""Tests of usv_verify.sim.simulator: integrator order, accuracy against solve_ivp, statuses, options."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from usv_verify import scenarios as scenarios
from usv_verify.model.disturbance import NO_DISTURBANCE, Disturbance
from usv_verify.errors import InvalidParameter
from usv_verify.sim.ivp_reference import simulate_reference
from usv_verify.model.plant import CYBERSHIP2, derivatives
from usv_verify.sim.simulator import SimOptions, SimResult, Status, rk4_step, simulate

SCENARIO = scenarios.get_scenario("paper-fig3-pa1")
PROBLEM = SCENARIO.problem()
T_FINAL = 12.0  # includes the envelope's settling time T = 9.18 s and the human's exit at ~11 s
OPTIONS = SimOptions(t_final=T_FINAL)


@functools.cache
def paper_run(mode: str) -> SimResult:
    """One 12 s simulation of paper-fig3-pa1 per mode, shared by the tests of this module."""
    return simulate(PROBLEM, mode, OPTIONS)


# --- RK4 convergence order --------------------------------------------------------


@pytest.mark.parametrize(
    "disturbance",
    [NO_DISTURBANCE, Disturbance(constant=[0.1, 0.0, 0.0], amplitude=[0.3, 0.2, 0.1], omega=2.0, phase=0.3)],
    ids=["undisturbed", "sinusoidal-disturbance"],
)
def test_rk4_is_fourth_order_on_the_open_loop_plant(disturbance):
    eta0, V0 = np.array([[0.0, 0.0, 0.3]]), np.array([[0.3, -0.1, 0.4]])
    u = np.array([[1.0, 0.5, 0.2]])  # constant input (N, N, N m)
    t_final = 5.0

    def rhs(t, y):
        d = None if disturbance.is_zero else disturbance.evaluate(t)
        eta_dot, V_dot = derivatives(y[:3], y[3:], u[0], CYBERSHIP2, d)
        return np.concatenate([eta_dot, V_dot])

    exact = solve_ivp(rhs, (0.0, t_final), np.concatenate([eta0[0], V0[0]]), method="DOP853",
                      rtol=1e-13, atol=1e-14).y[:, -1]
    errors = []
    for dt in (0.1, 0.05, 0.025):
        eta, V = eta0, V0
        for n in range(int(round(t_final / dt))):
            eta, V = rk4_step(eta, V, u, dt, n * dt, CYBERSHIP2, disturbance)
        errors.append(np.max(np.abs(np.concatenate([eta[0], V[0]]) - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] > 1e-12  # still far above the reference's own error
    assert np.all((orders > 3.7) & (orders < 4.3)), (errors, orders)


# --- accuracy against an independent integrator ------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["auto", "human", "shared"])
def test_batch_simulator_agrees_with_solve_ivp_reference(mode):
    sim = paper_run(mode)
    ref = simulate_reference(PROBLEM, mode, OPTIONS)
    assert ref.status == sim.status[0] == Status.OK
    np.testing.assert_array_equal(ref.t, sim.series.t)
    pos_dev = np.max(np.abs(sim.series.eta[:, 0, :2] - ref.eta[:, :2]))
    assert pos_dev < 1e-6, pos_dev  # measured: ~1e-12 (auto), ~1e-14 (human), ~7e-12 (shared)
    np.testing.assert_allclose(sim.series.eta[:, 0, 2], ref.eta[:, 2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(sim.series.V[:, 0], ref.V, rtol=0, atol=1e-6)
    assert sim.series.t[-1] == pytest.approx(T_FINAL)


def test_reference_holds_the_input_over_several_plant_steps():
    # control_every = 3: the simulator takes three RK4 steps per held sample
    opts = SimOptions(t_final=1.0, control_every=3)
    sim = simulate(PROBLEM, "auto", opts)
    ref = simulate_reference(PROBLEM, "auto", opts)
    np.testing.assert_allclose(ref.t, sim.series.t)
    assert ref.t[1] == pytest.approx(3 * opts.dt)
    np.testing.assert_allclose(sim.series.eta[:, 0], ref.eta, rtol=0, atol=1e-9)


def test_reference_rejects_a_batch_and_an_unknown_mode():
    two = scenarios.stack([SCENARIO, SCENARIO])
    with pytest.raises(InvalidParameter) as info:
        simulate_reference(two, "auto", SimOptions(t_final=0.1))
    assert info.value.name == "problem"
    with pytest.raises(InvalidParameter) as info:
        simulate_reference(PROBLEM, "autopilot", SimOptions(t_final=0.1))
    assert info.value.name == "mode"


# --- statuses ---------------------------------------------------------------------


@pytest.mark.slow
def test_auto_mode_tracks_inside_the_funnel():
    res = paper_run("auto")
    assert res.status == (Status.OK,)
    assert res.messages == ("completed",)
    s = res.summary
    assert s.funnel_violations[0] == 0
    assert s.min_margin[0] > 0 and math.isnan(s.first_exit_time[0])
    assert 0 < s.max_abs_z_eta[0] < 0.3
    # after T the barrier guarantees |e| < psi_T (2/pi) arctan(k) = 0.0037 m
    assert s.max_abs_error_after_settling[0] < 0.02 * (2 / np.pi) * np.arctan(0.3)


@pytest.mark.slow
def test_human_mode_leaves_the_set():
    res = paper_run("human")
    assert res.status == (Status.OK,)
    s = res.summary
    assert s.min_margin[0] < 0
    assert math.isfinite(s.first_exit_time[0]) and 0 < s.first_exit_time[0] < T_FINAL
    assert s.autonomy_time[0] == 0.0 and s.handovers[0] == 0
    np.testing.assert_array_equal(s.peak_tau[0], 0.0)


@pytest.mark.slow
def test_shared_mode_with_global_clock_reports_failed_precondition():
    res = simulate(PROBLEM, "shared", SimOptions(t_final=T_FINAL, clock="global"))
    assert res.status == (Status.PRECONDITION_FAILED,)
    msg = res.messages[0]
    assert msg.startswith("precondition_failed at t = ") and "outside the funnel" in msg and "psi_eta" in msg
    t_stop = res.t_stop[0]
    assert SCENARIO.controller.settling_time < t_stop < T_FINAL  # after T the funnel is 0.02 m wide
    assert np.all(np.isnan(res.series.eta[res.series.t >= t_stop]))
    assert res.scenario_summary(0)["status"] == "precondition_failed"


@pytest.mark.parametrize("mode", ["human", "shared"])
def test_non_finite_plant_state_is_reported_as_diverged(mode):
    problem = SCENARIO.problem(joystick_gain=np.full(3, 1e300))
    res = simulate(problem, mode, SimOptions(t_final=0.05))
    assert res.status == (Status.DIVERGED,)
    assert "non-finite plant state" in res.messages[0]
    assert res.t_stop[0] == pytest.approx(OPTIONS.dt)
    # the last finite state is kept and the summary stays JSON-able
    assert np.all(np.isfinite(res.summary.final_eta)) and np.all(np.isfinite(res.summary.final_V))
    summary = res.scenario_summary(0)
    assert summary["status"] == "diverged"
    json.dumps(summary, allow_nan=False)


# --- options ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.001}, "dt"),
        ({"dt": np.nan}, "dt"),
        ({"t_final": 0.0}, "t_final"),
        ({"control_every": 0}, "control_every"),
        ({"control_every": 1.5}, "control_every"),
        ({"control_every": True}, "control_every"),
        ({"record_every": 0}, "record_every"),
        ({"t_final": 1e6}, "t_final"),
        ({"clock": "local"}, "clock"),
        ({"blend": "sum"}, "blend"),
        ({"settle_after": -1.0}, "settle_after"),
    ],
    ids=[
        "dt-zero", "dt-negative", "dt-nan", "t_final-zero", "control_every-zero",
        "control_every-float", "control_every-bool", "record_every-zero", "huge-horizon",
        "unknown-clock", "unknown-blend", "settle_after-negative",
    ],
)
def test_sim_options_validation(kwargs, name):
    with pytest.raises(InvalidParameter) as info:
        SimOptions(**{"t_final": 1.0, **kwargs})
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}=")


def test_huge_horizon_message_says_what_to_do():
    with pytest.raises(InvalidParameter, match="exceeds the limit") as info:
        SimOptions(t_final=60.0, dt=1e-6)  # 6e7 steps
    assert "raise dt or shorten the horizon" in str(info.value)


def test_unknown_mode_is_rejected():
    with pytest.raises(InvalidParameter) as info:
        simulate(PROBLEM, "autopilot", SimOptions(t_final=0.01))
    assert info.value.name == "mode"


def test_keep_series_false_gives_no_series_but_the_same_summary():
    opts = dict(t_final=0.5)
    with_series = simulate(PROBLEM, "auto", SimOptions(**opts))
    without = simulate(PROBLEM, "auto", SimOptions(**opts, keep_series=False))
    assert without.series is None
    assert with_series.series is not None and with_series.series.t.shape == (201,)
    np.testing.assert_array_equal(without.summary.final_eta, with_series.summary.final_eta)
    np.testing.assert_array_equal(without.summary.peak_tau, with_series.summary.peak_tau)


@pytest.mark.slow
def test_scenario_summary_has_the_documented_keys():
    summary = paper_run("auto").scenario_summary(0)
    required = {
        "scenario", "mode", "status", "t_final", "settling_time", "max_abs_error_after_settling",
        "funnel_violations", "min_constraint_margin", "handovers", "peak_tau",
    }
    assert required <= summary.keys()
    assert summary["scenario"] == "paper-fig3-pa1"
    assert summary["mode"] == "auto" and summary["status"] == "ok"
    assert summary["t_final"] == T_FINAL
    assert summary["settling_time"] == pytest.approx(9.1767, abs=1e-4)
    assert isinstance(summary["funnel_violations"], int) and isinstance(summary["handovers"], int)
    assert len(summary["peak_tau"]) == 3 and all(isinstance(x, float) for x in summary["peak_tau"])
    assert json.loads(json.dumps(summary, allow_nan=False)) == summary


@pytest.mark.slow
def test_reference_reproduces_a_sampled_data_barrier_breach():
    # h = 0.01 s is too slow a control period for this funnel near T: both integrators
    # see |z_eta| reach k at the same sample, so the breach is the sampling, not RK4.
    opts = SimOptions(t_final=9.5, control_every=4)
    sim = simulate(PROBLEM, "auto", opts)
    ref = simulate_reference(PROBLEM, "auto", opts)
    assert sim.status[0] == ref.status == Status.BARRIER_BREACHED
    n = ref.t.size
    assert sim.t_stop[0] == pytest.approx(ref.t[-1] + opts.control_period)
    assert np.all(np.isnan(sim.series.eta[n:]))
    np.testing.assert_allclose(sim.series.eta[:n, 0], ref.eta, rtol=0, atol=1e-6)
