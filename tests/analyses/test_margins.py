"""Tests of usv_verify.analyses.margins: analytic loops, the paper loop, the eigenvalue cross-check, and faults caught.

The analytic cases validate the margin code against closed forms and against
python-control's own ``stability_margins`` (polynomial method, exact for
these low orders). The paper-loop tests reuse the cached studies of
:mod:`usv_verify.claims.margin_claims`, which the property suite runs too.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from usv_verify.analyses.margins.crosscheck import siso_crosscheck
from usv_verify.analyses.margins.delays import pade_delay
from usv_verify.analyses.margins.frequency_margins import default_omega, json_margin, loop_margins, siso_margins
from usv_verify.analyses.margins.linearization import _scales
from usv_verify.analyses.margins.loops import ChannelLoop, LoopModel, is_stable, sampled_loop
from usv_verify.analyses.margins.operating_point import N_STATE, PointKind, equilibrium_point, trajectory_points
from usv_verify import scenarios as scenarios
from usv_verify.claims import margin_claims as mc
from usv_verify.model.controller import PAPER_DESIGN
from usv_verify.errors import InvalidParameter
from usv_verify.model.plant import CYBERSHIP2
from usv_verify.sim.simulator import Mode, SimOptions, Status, rk4_step, simulate
from usv_verify.model.disturbance import NO_DISTURBANCE
from usv_verify.verdicts import Verdict
from _marks import slow

SCENARIO = scenarios.get_scenario("paper-fig3-pa1")


def siso(num, den, dt: float = 0.0) -> ChannelLoop:
    """A ChannelLoop (state space) of the transfer function ``num/den``."""
    sys = ct.ss(ct.tf(num, den, dt) if dt else ct.tf(num, den))
    A, B, C, D = (np.asarray(m, dtype=float) for m in ct.ssdata(sys))
    assert np.all(D == 0)
    return ChannelLoop(channel=0, A=A, b=B[:, 0], c=C[0], dt=dt)


def rel_err(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


# -- analytic loops -----------------------------------------------------------------------


def test_first_order_loop_has_infinite_gain_margin_and_the_analytic_phase_and_delay_margins():
    # L = 2/(s + 1): |L| = 1 at w = sqrt(3), arg L = -60 deg, so PM = 120 deg and the delay margin is
    # (2 pi / 3) / sqrt(3) s; L never crosses the negative real axis.
    ch = siso([2.0], [1.0, 1.0])
    m = siso_margins(ch)
    assert m.gain_margin == math.inf and m.w_phase_cross is None
    assert m.gain_margin_low == 0.0  # L(0) = 2 > 0: only negative gains would destabilize
    assert rel_err(m.w_gain_cross, math.sqrt(3.0)) < 1e-12
    assert rel_err(m.phase_margin_deg, 120.0) < 1e-12
    assert rel_err(m.delay_margin_s, (2.0 * math.pi / 3.0) / math.sqrt(3.0)) < 1e-12
    gm, pm, _, _, wgc, _ = ct.stability_margins(ct.tf([2.0], [1.0, 1.0]))
    assert gm == math.inf and rel_err(m.phase_margin_deg, pm) < 1e-9 and rel_err(m.w_gain_cross, wgc) < 1e-9


def test_third_order_loop_with_integrator_has_gain_margin_6():
    # L = 1/(s (s + 1)(s + 2)): arg L = -180 deg at w = sqrt(2), where |L| = 1/6
    ch = siso([1.0], [1.0, 3.0, 2.0, 0.0])
    m = siso_margins(ch)
    assert rel_err(m.gain_margin, 6.0) < 1e-10 and rel_err(m.w_phase_cross, math.sqrt(2.0)) < 1e-10
    assert m.gain_margin_low == 0.0 and (0.0, 0.0) in m.critical_gains  # the integrator: k -> 0 is the boundary
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.tf([1.0], [1.0, 3.0, 2.0, 0.0]))
    assert rel_err(m.gain_margin, gm) < 1e-9 and rel_err(m.phase_margin_deg, pm) < 1e-9
    assert rel_err(m.w_gain_cross, wgc) < 1e-9
    assert rel_err(m.gain_margin_db, 20 * math.log10(6.0)) < 1e-10


@pytest.mark.slow
def test_open_loop_unstable_loop_has_the_analytic_lower_gain_margin():
    # L = 2/(s - 1): closed-loop pole s = -1; it reaches s = 0 when the gain drops to 1/2
    ch = siso([2.0], [1.0, -1.0])
    m = siso_margins(ch)
    assert m.gain_margin == math.inf
    assert rel_err(m.gain_margin_low, 0.5) < 1e-12 and m.w_phase_cross_low == 0.0
    assert m.open_loop_unstable_poles == 1
    checks, _ = siso_crosscheck(ch, m)
    assert all(c.agrees for c in checks), [c.detail for c in checks]


def test_known_delay_margin_is_confirmed_by_the_pade_crosscheck():
    ch = siso([2.0], [1.0, 1.0])
    m = siso_margins(ch)
    checks, pade_err = siso_crosscheck(ch, m)
    delay = next(c for c in checks if c.quantity == "delay_margin")
    assert delay.agrees and delay.measure_inside < 0 < delay.measure_outside
    assert rel_err(delay.eigen_value, (2.0 * math.pi / 3.0) / math.sqrt(3.0)) < 1e-6
    assert pade_err < 1e-8  # Pade(8) phase error at w tau = 2 pi / 3


def test_integrator_loop_has_disk_margin_2():
    # L = k/s: S - 1/2 = (s - k)/(2 (s + k)) has modulus 1/2 at every frequency, so alpha = 2:
    # every gain in (0, inf) and +-90 deg at once
    ch = siso([3.0], [1.0, 0.0])
    m = siso_margins(ch, np.logspace(-2, 3, 400))
    assert rel_err(m.disk_margin_alpha, 2.0) < 1e-9
    assert m.disk_gain_range[0] < 1e-8 and m.disk_gain_range[1] > 1e8
    assert rel_err(m.disk_phase_deg, 90.0) < 1e-6


def test_disk_margin_agrees_with_its_definition_on_a_resonant_loop():
    ch = siso([4.0], [1.0, 0.4, 1.0, 0.0])  # lightly damped: the worst disk sits near the resonance
    omega = default_omega(ch)
    m = siso_margins(ch, omega)
    fine = np.linspace(0.5 * m.w_disk, 1.5 * m.w_disk, 200001)
    S = 1.0 / (1.0 + ch.response(fine))
    alpha = 1.0 / np.max(np.abs(S - 0.5))
    assert rel_err(m.disk_margin_alpha, alpha) < 1e-6
    assert rel_err(m.disk_margin_alpha, m.python_control["disk_margin_alpha"]) < 1e-12


def test_discrete_first_order_loop_has_the_analytic_nyquist_gain_margin():
    # ZOH of 1/(s + 1) at h: P(z) = (1 - a)/(z - a), a = exp(-h); L = k P reaches -1/GM at z = -1
    h, k = 0.1, 2.0
    a = math.exp(-h)
    ch = siso([k * (1 - a)], [1.0, -a], dt=h)
    m = siso_margins(ch)
    gm = (1 + a) / (k * (1 - a))
    assert rel_err(m.gain_margin, gm) < 1e-10 and rel_err(m.w_phase_cross, math.pi / h) < 1e-12
    _, pm_pc, *_ = ct.stability_margins(ct.tf([k * (1 - a)], [1.0, -a], h), method="poly")
    assert rel_err(m.phase_margin_deg, pm_pc) < 1e-8
    assert any("Nyquist" in n for n in m.notes)  # python-control's miss is recorded (see the xfail below)
    checks, _ = siso_crosscheck(ch, m)
    assert all(c.agrees for c in checks), [c.detail for c in checks]
    delay = next(c for c in checks if c.quantity == "delay_margin")
    assert delay.probe_outside == math.ceil(m.delay_margin_samples)  # exact integer-sample delay


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="python-control 0.10.2 stability_margins leaves out the real-axis "
                          "crossing at z = -1 (the Nyquist frequency) in every method")
@pytest.mark.parametrize("method", ["poly", "frd"])
def test_python_control_finds_the_nyquist_gain_margin(method):
    h, k = 0.1, 2.0
    a = math.exp(-h)
    gm, *_ = ct.stability_margins(ct.tf([k * (1 - a)], [1.0, -a], h), method=method)
    assert rel_err(gm, (1 + a) / (k * (1 - a))) < 1e-6


def test_crosscheck_flags_a_wrong_margin():
    ch = siso([1.0], [1.0, 3.0, 2.0, 0.0])
    m = siso_margins(ch)
    wrong = replace(m, gain_margin=5.0)  # the true margin is 6
    checks, _ = siso_crosscheck(ch, wrong)
    gm = next(c for c in checks if c.quantity == "gain_margin")
    assert not gm.agrees and rel_err(gm.eigen_value, 6.0) < 1e-8


def test_multiloop_disk_margin_of_a_decoupled_loop_is_its_worst_channel():
    k, a = np.array([2.0, 5.0, 1.5]), np.array([1.0, 0.5, 2.0])
    model = LoopModel(label="diagonal", A=np.diag(-a), B=np.eye(3), C=np.diag(k), dt=0.0)
    lm = loop_margins(model)
    worst = min(c.disk_margin_alpha for c in lm.channels)
    assert rel_err(lm.multiloop_disk.alpha_lower, worst) < 1e-6
    assert lm.multiloop_disk.alpha_lower <= lm.multiloop_disk.alpha_upper * (1 + 1e-9)


# -- invalid inputs -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def settled():
    return mc.settled_study(PAPER_DESIGN)


@pytest.mark.parametrize("call", [
    pytest.param(lambda st: sampled_loop(st.linearization, 0.0), id="period-zero"),
    pytest.param(lambda st: sampled_loop(st.linearization, math.nan), id="period-nan"),
    pytest.param(lambda st: st.continuous.channel(3), id="channel-3"),
    pytest.param(lambda st: pade_delay(0.0), id="pade-zero-delay"),
    pytest.param(lambda st: equilibrium_point(scenarios.get_scenario("paper-fig4-pa3"), 30.0),
                 id="curved-reference"),
    pytest.param(lambda st: trajectory_points(SCENARIO, [-1.0]), id="negative-time"),
])
def test_invalid_inputs_raise_invalid_parameter(settled, call):
    with pytest.raises(InvalidParameter):
        call(settled)


# -- the paper loop -----------------------------------------------------------------------


def test_settled_point_is_a_relative_equilibrium_close_to_the_simulated_trajectory(settled):
    p = settled.point
    assert p.kind is PointKind.EQUILIBRIUM and p.residual < 1e-10
    assert np.allclose(p.psi_eta, PAPER_DESIGN.env_eta.psi_inf) and np.all(p.psi_eta_dot == 0)
    assert np.all(np.abs(p.e_eta) < 1e-3 * p.psi_eta)  # the residual error that makes tau = D V
    doc = mc._cached(None, "trajectory", PAPER_DESIGN, lambda: mc._trajectory_distance(PAPER_DESIGN, p))
    assert doc["status"] == "ok" and doc["max_abs_difference_over_psi"] < 1e-3, doc


def test_trajectory_points_rebuild_the_simulators_controller_state():
    # trajectory_points raises unless the rebuilt state reproduces the simulator's tau bit for bit
    p0, p1 = trajectory_points(SCENARIO, [0.0, 1.0])
    assert p0.kind is PointKind.TRAJECTORY and p1.t == pytest.approx(1.0)
    assert np.allclose(p1.psi_eta, PAPER_DESIGN.env_eta.value(1.0))
    assert p1.residual > 1e-3  # the transient is far from any equilibrium
    assert np.all(p1.kappa_hat > 0)  # eq. 22 has adapted


def test_continuous_loop_closes_to_the_linearized_closed_loop(settled):
    assert np.array_equal(settled.continuous.closed_loop(), settled.linearization.closed_loop)


def test_loop_transfer_uses_the_negative_feedback_convention_of_python_control(settled):
    L = settled.continuous.system()
    assert isinstance(L, ct.StateSpace) and L.ninputs == 3 and L.noutputs == 3 and L.isctime()
    closed = ct.feedback(L, np.eye(3))  # python-control: negative feedback by default
    p_ct = np.sort_complex(closed.poles())
    p_ours = np.sort_complex(np.linalg.eigvals(settled.continuous.closed_loop()))
    assert np.max(np.abs(p_ct - p_ours)) < 1e-8 * np.max(np.abs(p_ours))
    Ld = settled.sampled[0].system()
    assert Ld.dt == mc.PERIODS[0]


def test_sampled_loop_is_one_step_of_the_loop_the_simulator_runs(settled):
    p, h = settled.point, mc.PERIODS[0]
    design, plant = p.design, p.plant
    rng = np.random.default_rng(7)
    dx = rng.standard_normal(N_STATE) * _scales(p) * 1e-6

    def step(x):
        st = p.controller_state(x[None])
        out = design.output(p.t, x[None, :3], x[None, 3:6], p.eta_d[None], p.eta_d_dot[None], st)
        st = design.advance(st, out, h, np.array([True]))
        eta, V = rk4_step(x[None, :3], x[None, 3:6], out.tau, h, p.t, plant, NO_DISTURBANCE)
        return np.concatenate([eta[0], V[0], st.alpha_c[0], st.kappa_hat[0], st.Mhat[0].ravel()])

    x0 = p.state
    nonlinear = (step(x0 + dx) - step(x0 - dx)) / 2.0
    linear = settled.sampled[0].A @ dx + settled.sampled[0].B @ (-settled.sampled[0].C @ dx)
    assert np.max(np.abs(nonlinear - linear)) < 1e-6 * np.max(np.abs(linear))


def test_kappa_kink_does_not_change_the_settled_spectrum(settled):
    A = settled.linearization.closed_loop
    kappa = slice(9, 12)
    others = np.r_[0:9, 12:21]
    assert np.max(np.abs(A[np.ix_(others, np.r_[9:12])])) < 1e-8  # kappa_hat does not feed back at kappa = 0
    rng = np.random.default_rng(3)
    for _ in range(3):  # any slope of |omega| in [-b, b] in the kappa rows
        B = A.copy()
        B[kappa, :9] = rng.uniform(-1, 1, (3, 9)) * PAPER_DESIGN.filt.b
        ev_a, ev_b = np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.linalg.eigvals(B))
        assert np.max(np.abs(ev_a - ev_b)) < 1e-9 * np.max(np.abs(ev_a))


@pytest.mark.slow
def test_paper_settled_margins(settled):
    cm = settled.continuous_margins
    assert cm.stable and cm.stability_measure == pytest.approx(-0.3509, abs=1e-3)
    for c in cm.channels:
        assert c.gain_margin == math.inf  # no phase crossover below |L| = 1 ...
        assert 0.70 < c.gain_margin_low < 0.76  # ... but a 26-28 % gain drop destabilizes
        assert c.w_phase_cross_low == pytest.approx(8.8, abs=0.2)  # the lightly damped DSC mode
        assert 85.0 < c.phase_margin_deg < 87.5 and 0.045 < c.delay_margin_s < 0.048
        assert 0.27 < c.disk_margin_alpha < 0.30
        # python-control's FRD margins find the same lower crossing
        assert min(abs(g - c.gain_margin_low) for g in c.python_control["gain_margins"]
                   if isinstance(g, float)) < 1e-3
    ml = cm.multiloop_disk
    assert 0.25 < ml.alpha_lower <= ml.alpha_upper < 0.28
    assert settled.certificate.certified


@pytest.mark.slow
def test_paper_margins_agree_with_eigenvalues(settled):
    for check in (settled.continuous_check, *settled.sampled_checks):
        assert check is not None and check.agrees, [k.detail for k in check.checks if not k.agrees]


@slow
def test_sampling_costs_margin_and_the_critical_period_is_between_10_and_20_ms(settled):
    pm = [settled.continuous_margins.channels[0].phase_margin_deg] + [
        m.channels[0].phase_margin_deg for m in settled.sampled_margins]
    low = [settled.continuous_margins.channels[0].gain_margin_low] + [
        m.channels[0].gain_margin_low for m in settled.sampled_margins]
    assert all(a > b for a, b in zip(pm, pm[1:])) and all(a < b for a, b in zip(low, low[1:]))
    for h, m in zip(mc.PERIODS, settled.sampled_margins):  # the Nyquist-frequency margin of the Euler/ZOH loop
        assert m.stable and m.channels[0].gain_margin == pytest.approx(0.0573 / h, rel=0.01)
    h_crit = mc._critical_period(settled.linearization, 0.01, 0.1)
    assert 0.017 < h_crit < 0.018
    assert not is_stable(sampled_loop(settled.linearization, 0.02).closed_loop(), 0.02)


def test_infinite_margins_are_explicit_and_json_safe(settled):
    c = settled.continuous_margins.channels[0]
    assert c.gain_margin == math.inf and not math.isnan(c.gain_margin) and c.w_phase_cross is None
    doc = settled.continuous_margins.to_json()
    assert doc["channels"][0]["gain_margin"] == "inf"
    json.dumps(doc, allow_nan=False)
    with pytest.raises(ValueError):
        json_margin(math.nan)


@pytest.mark.slow
@pytest.mark.parametrize("check", [
    pytest.param(lambda: mc.check_settled_stable(None, trajectory=False), id="settled-stable"),
    pytest.param(lambda: mc.check_settled_targets(None), id="settled"),
    pytest.param(lambda: mc.check_crosscheck(None, frozen=False), id="crosscheck"),
    pytest.param(lambda: mc.check_sampled(None, simulations=False), id="sampled"),
])
def test_claim_evidence_is_plain_json(check):
    r = check()
    json.dumps(r.to_json(), allow_nan=False)


# -- faults are caught --------------------------------------------------------------------


def test_a_channel_gain_beyond_the_lower_margin_destabilizes_the_loop(settled):
    cm = settled.continuous_margins.channels[0]
    ch = settled.continuous.channel(0)
    assert is_stable(ch.closed_loop(0.9), 0.0)
    assert not is_stable(ch.closed_loop(0.95 * cm.gain_margin_low), 0.0)
    r = mc.check_settled_targets(None)
    assert r.verdict is Verdict.FALSIFIED and r.witness["input"]["gain_factor"] == 0.5
    replayed = mc._replay_gain(r.witness)
    assert replayed.verdict is Verdict.FALSIFIED


MISMATCHED = replace(PAPER_DESIGN, model=CYBERSHIP2.scaled(mass=0.7, damping=1.0), name="FTPPC, M_nom = 0.7 M")


@pytest.mark.slow
def test_underestimated_inertia_is_flagged_by_the_stability_claim():
    # M_nom = 0.7 M scales the loop gain of every channel by 0.7, below the lower margins (0.73-0.74)
    r = mc.check_settled_stable(None, design=MISMATCHED, trajectory=False)
    assert r.verdict is Verdict.FALSIFIED, r.summary
    assert r.witness["input"]["eigenvalue"][0] > 0
    targets = mc.check_settled_targets(None, design=MISMATCHED)
    assert targets.verdict is Verdict.FALSIFIED
    assert mc.check_sampled(None, design=MISMATCHED, simulations=False).verdict is Verdict.FALSIFIED
    # nothing stable to cross-check: that must not read as "holds"
    assert mc.check_crosscheck(None, design=MISMATCHED, frozen=False).verdict is Verdict.INCONCLUSIVE


def test_underestimated_inertia_breaches_the_barrier_in_the_nonlinear_loop():
    res = simulate(SCENARIO.problem(controller=MISMATCHED), Mode.AUTO, SimOptions(t_final=12.0, keep_series=False))
    assert res.status[0] is Status.BARRIER_BREACHED, res.messages[0]


@pytest.mark.slow
def test_frozen_time_instability_comes_from_the_kappa_adaptation():
    fs = mc.frozen_study(PAPER_DESIGN)
    assert any(not r.stable_continuous for r in fs.rows)
    assert all(r.stable_kappa_frozen for r in fs.rows)
    t0 = fs.rows[0]
    assert t0.t == 0.0 and t0.stable_continuous  # at engagement omega = 0, kappa = 0
