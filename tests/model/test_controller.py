"""Tests of usv_verify.model.controller (eq. 21-37, Remark 7) and the baselines of Fig. 5-6."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from usv_verify.model.baselines import BacksteppingDesign
from usv_verify.model.controller import (
    FilterInit,
    FtppcDesign,
    FtppcGains,
    TermForm,
    _ev2_over_2vz,
    barrier_terms,
    tracking_error,
)
from usv_verify.errors import InvalidParameter
from usv_verify.model.plant import CYBERSHIP2, body_to_earth, coriolis_times

K = 0.3  # paper's k_eta = k_V
L = 2.0
SIGMA = 1e-3
DESIGNS = {form: FtppcDesign(gains=FtppcGains(form=form)) for form in TermForm}
FORMS = list(TermForm)
FORM_IDS = [f.value for f in TermForm]
TINY = np.finfo(float).tiny


def _engaged(design, eta, eta_d, eta_d_dot, V=None, *, t=0.0, restart=False, init=FilterInit.ALPHA):
    """A state engaged at ``t`` on every row."""
    B = eta.shape[0]
    V = np.zeros((B, 3)) if V is None else V
    rows = np.ones(B, dtype=bool)
    return design.engage(design.initial_state(B), rows, t, eta, V, eta_d, eta_d_dot,
                         restart_clock=restart, init=init)


def _reference(B):
    eta_d = np.tile([-1.75, -2.0, 1.3], (B, 1))
    eta_d_dot = body_to_earth(eta_d[:, 2], np.tile([0.05, 0.0, 0.0], (B, 1)))
    return eta_d, eta_d_dot


# --- finiteness at z = 0 and subnormal z (Remark 7) ---------------------------------


@pytest.mark.parametrize("form", FORMS, ids=FORM_IDS)
def test_barrier_terms_finite_over_the_whole_barrier(form):
    z = np.array([0.0, 5e-324, -5e-324, 1e-310, 1e-160, 1e-8, 1e-3, 0.1, -0.2, 0.2999])
    psi, psi_dot = 0.7, -0.3
    bt = barrier_terms(z, psi, psi_dot, K, L, form, SIGMA)
    for name in ("xi", "v", "T1", "T2", "T3a", "T3b"):
        assert np.all(np.isfinite(getattr(bt, name))), name
    assert np.all(bt.v > 0)  # k^2 < pi
    assert np.all(np.isfinite(_ev2_over_2vz(z, psi, bt.v, form, SIGMA)))
    # at z = 0 every z-factored term vanishes
    assert bt.T1[0] == bt.T2[0] == bt.T3a[0] == bt.T3b[0] == 0.0


@pytest.mark.parametrize("form", FORMS, ids=FORM_IDS)
def test_output_finite_at_z_exactly_zero(form):
    design = DESIGNS[form]
    eta_d, eta_d_dot = _reference(2)
    state = _engaged(design, eta_d.copy(), eta_d, eta_d_dot)
    V = state.alpha_c.copy()  # e_V = 0
    out = design.output(0.0, eta_d.copy(), V, eta_d, eta_d_dot, state)
    np.testing.assert_array_equal(out.z_eta, 0.0)
    np.testing.assert_array_equal(out.z_V, 0.0)
    assert out.valid.all()
    assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.Mhat_dot))


@pytest.mark.parametrize("form", FORMS, ids=FORM_IDS)
def test_output_finite_at_subnormal_z(form):
    design = DESIGNS[form]
    B = 2
    eta_d, eta_d_dot = np.zeros((B, 3)), np.zeros((B, 3))
    eta = np.array([[1.5e-323, -1.5e-323, 0.0], [5e-324, 0.0, 0.0]])
    state = _engaged(design, eta, eta_d, eta_d_dot)
    V = state.alpha_c + np.array([1.5e-323, -1.5e-323, 1.5e-323])
    out = design.output(0.0, eta, V, eta_d, eta_d_dot, state)
    ze, zv = np.abs(out.z_eta[0, :2]), np.abs(out.z_V[0])
    assert np.all((ze > 0) & (ze < TINY)), out.z_eta  # the test really reaches subnormal z
    assert np.all((zv > 0) & (zv < TINY)), out.z_V
    assert out.valid.all()
    assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.alpha))


# --- the two evaluations of the guarded terms ---------------------------------------


def test_limit_stable_and_sigma_guard_agree_outside_the_guard():
    z = np.concatenate([np.geomspace(SIGMA, 0.2999, 60), -np.geomspace(SIGMA, 0.2999, 60)])
    psi = np.linspace(0.05, 5.0, z.size)
    psi_dot = -np.linspace(0.0, 1.0, z.size)
    ls = barrier_terms(z, psi, psi_dot, K, L, TermForm.LIMIT_STABLE, SIGMA)
    sg = barrier_terms(z, psi, psi_dot, K, L, TermForm.SIGMA_GUARD, SIGMA)
    for name in ("T1", "T2", "T3a"):
        np.testing.assert_allclose(getattr(ls, name), getattr(sg, name), rtol=1e-12, atol=0, err_msg=name)
    for name in ("xi", "v", "T3b"):
        np.testing.assert_array_equal(getattr(ls, name), getattr(sg, name), err_msg=name)
    np.testing.assert_allclose(
        _ev2_over_2vz(z, psi, ls.v, TermForm.LIMIT_STABLE, SIGMA),
        _ev2_over_2vz(z, psi, sg.v, TermForm.SIGMA_GUARD, SIGMA),
        rtol=1e-12, atol=0,
    )


def test_guarded_terms_are_exactly_zero_inside_the_guard():
    z = np.array([0.0, 5e-324, -1e-300, 1e-6, -5e-4, 0.999e-3, -0.999e-3])
    bt = barrier_terms(z, 0.5, -0.2, K, L, TermForm.SIGMA_GUARD, SIGMA)
    for name in ("T1", "T2", "T3a"):
        np.testing.assert_array_equal(getattr(bt, name), 0.0, err_msg=name)
    np.testing.assert_array_equal(_ev2_over_2vz(z, 0.5, bt.v, TermForm.SIGMA_GUARD, SIGMA), 0.0)
    # while the limit-stable form keeps the proportional feedback there
    ls = barrier_terms(z[3:], 0.5, -0.2, K, L, TermForm.LIMIT_STABLE, SIGMA)
    assert np.all(ls.T1 != 0.0)


@pytest.mark.parametrize("psi", [0.02, 0.5, 5.02], ids=["after-T", "mid", "initial"])
def test_T1_is_proportional_feedback_near_zero(psi):
    # T1 = pi l z / (2 k^2 xi) + O(z^4) = l psi z / (k^2 (1 + z^2)) + O(z^4)
    z = np.array([1e-4, -1e-5, 1e-7])
    bt = barrier_terms(z, psi, 0.0, K, L, TermForm.LIMIT_STABLE, SIGMA)
    np.testing.assert_allclose(bt.T1, L * psi * z / K**2, rtol=1e-7)


# --- engagement and validity --------------------------------------------------


def test_engage_with_restart_clock_starts_inside_half_the_barrier():
    design = DESIGNS[TermForm.LIMIT_STABLE]
    eta_d, eta_d_dot = _reference(3)
    e = np.array([[0.8, -2.0, 0.5], [1e-3, 1e-3, -1e-3], [3.0, 0.0, 0.0]])
    t = 20.0  # long after T: the global-clock funnel is 0.02 wide
    eta, V = eta_d + e, np.array([[0.1, 0.0, 0.0]] * 3)
    state = _engaged(design, eta, eta_d, eta_d_dot, V, t=t, restart=True, init=FilterInit.VELOCITY)
    np.testing.assert_array_equal(state.t0, t)
    out = design.output(t, eta, V, eta_d, eta_d_dot, state)
    assert np.all(np.abs(out.z_eta) <= K / 2 * (1 + 1e-12))
    assert out.valid.all()
    np.testing.assert_array_equal(out.e_V, 0.0)  # bumpless: alpha_c = V
    # the initial width is never below the design's
    np.testing.assert_array_equal(state.psi0_eta[1], design.env_eta.psi0)
    assert np.all(state.psi0_eta >= design.env_eta.psi0)
    # on the global clock the large errors are outside the 0.02 funnel; 1e-3 is inside
    glob = _engaged(design, eta, eta_d, eta_d_dot, V, t=t, restart=False, init=FilterInit.VELOCITY)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        valid = design.output(t, eta, V, eta_d, eta_d_dot, glob).valid
    np.testing.assert_array_equal(valid, [False, True, False])


@pytest.mark.parametrize("form", FORMS, ids=FORM_IDS)
def test_outside_the_funnel_is_invalid_with_zero_tau_and_no_warning(form):
    design = DESIGNS[form]
    eta_d, eta_d_dot = _reference(2)
    e = np.array([[0.5, 0.0, 0.0], [0.0, 0.03, 0.0]])
    state = _engaged(design, eta_d + e, eta_d, eta_d_dot)  # clock from t = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = design.output(20.0, eta_d + e, np.zeros((2, 3)), eta_d, eta_d_dot, state)
    assert not out.valid.any()
    assert not out.barrier_ok.any()
    np.testing.assert_array_equal(out.tau, 0.0)
    assert np.isnan(out.z_eta[0, 0]) and np.isnan(out.z_eta[1, 1])


def test_inside_funnel_but_beyond_the_barrier_is_invalid():
    design = DESIGNS[TermForm.LIMIT_STABLE]
    eta_d, eta_d_dot = _reference(1)
    psi = design.env_eta.initial_value
    e = np.array([[psi * (2 / np.pi) * np.arctan(0.5), 0.0, 0.0]])  # z = 0.5 > k, |e| < psi
    state = _engaged(design, eta_d + e, eta_d, eta_d_dot)
    out = design.output(0.0, eta_d + e, np.zeros((1, 3)), eta_d, eta_d_dot, state)
    assert out.z_eta[0, 0] == pytest.approx(0.5)
    assert not out.barrier_ok[0] and not out.valid[0]
    np.testing.assert_array_equal(out.tau, 0.0)


def test_engage_touches_only_the_given_rows():
    design = DESIGNS[TermForm.LIMIT_STABLE]
    eta_d, eta_d_dot = _reference(2)
    s0 = design.initial_state(2)
    rows = np.array([True, False])
    V = np.array([[0.3, 0.1, 0.0], [0.2, 0.0, 0.0]])
    s1 = design.engage(s0, rows, 5.0, eta_d, V, eta_d, eta_d_dot, restart_clock=True, init=FilterInit.VELOCITY)
    np.testing.assert_array_equal(s1.alpha_c, [[0.3, 0.1, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(s1.t0, [5.0, 0.0])


# --- adaptation law eq. 37 and the Euler update -------------------------------------


def test_Mhat_dot_is_leakage_plus_outer_product():
    design = DESIGNS[TermForm.LIMIT_STABLE]
    g = design.gains
    B = 4
    rng = np.random.default_rng(7)
    eta_d, eta_d_dot = _reference(B)
    eta = eta_d + rng.uniform(-0.05, 0.05, (B, 3))
    state = _engaged(design, eta, eta_d, eta_d_dot)
    V = state.alpha_c + rng.uniform(-0.2, 0.2, (B, 3))
    out = design.output(0.0, eta, V, eta_d, eta_d_dot, state)
    assert out.valid.all()
    assert out.Mhat_dot.shape == (B, 3, 3)
    _, _, pv, pv_dot = design.envelopes(0.0, state)
    bt = barrier_terms(out.z_V, pv, pv_dot, g.k_V, g.l_V, g.form, g.sigma)
    w = coriolis_times(V, design.model) + V @ design.model.D.T
    expected = -g.rho * state.Mhat - g.delta * (bt.v * out.z_V)[:, :, None] * w[:, None, :]
    np.testing.assert_allclose(out.Mhat_dot, expected, rtol=1e-13, atol=1e-15)
    # the adaptive part is rank one per scenario
    assert np.all(np.linalg.matrix_rank(out.Mhat_dot + g.rho * state.Mhat) == 1)


def test_advance_is_explicit_euler_on_valid_engaged_rows():
    design = DESIGNS[TermForm.LIMIT_STABLE]
    eta_d, eta_d_dot = _reference(2)
    eta = eta_d + [[0.01, 0.0, 0.0], [0.0, -0.01, 0.0]]
    state = _engaged(design, eta, eta_d, eta_d_dot)
    out = design.output(0.0, eta, np.zeros((2, 3)), eta_d, eta_d_dot, state)
    h = 0.01
    new = design.advance(state, out, h, np.array([True, False]))
    np.testing.assert_allclose(new.alpha_c[0], state.alpha_c[0] + h * out.alpha_c_dot[0])
    np.testing.assert_allclose(new.kappa_hat[0], state.kappa_hat[0] + h * out.kappa_dot[0])
    np.testing.assert_allclose(new.Mhat[0], state.Mhat[0] + h * out.Mhat_dot[0])
    np.testing.assert_array_equal(new.alpha_c[1], state.alpha_c[1])
    np.testing.assert_array_equal(new.Mhat[1], state.Mhat[1])


def test_tracking_error_wraps_heading():
    e = tracking_error([[0.0, 0.0, 3.0]], [[0.0, 0.0, -3.0]])
    assert e[0, 2] == pytest.approx(6.0 - 2 * np.pi)


# --- gains --------------------------------------------------------------------


def test_gains_validation_and_barrier_condition():
    with pytest.raises(InvalidParameter) as info:
        FtppcGains(form="no-such-form")
    assert info.value.name == "form"
    with pytest.raises(InvalidParameter) as info:
        FtppcGains(sigma=0.0)
    assert info.value.name == "sigma"
    assert FtppcGains().v_positive_guaranteed
    assert not FtppcGains(k_eta=2.0).v_positive_guaranteed  # k^2 = 4 > pi
    assert FtppcGains(form="sigma-guard").form is TermForm.SIGMA_GUARD


# --- the "no PPC" baseline ----------------------------------------------------


def test_backstepping_output_shapes_and_equilibrium_feedforward():
    design = BacksteppingDesign()
    B = 3
    eta_d, eta_d_dot = _reference(B)
    V = np.tile([0.05, 0.0, 0.0], (B, 1))  # moving with the reference: alpha = V
    state = design.engage(design.initial_state(B), np.ones(B, dtype=bool), 0.0, eta_d, V, eta_d, eta_d_dot,
                          restart_clock=False, init=FilterInit.ALPHA)
    out = design.output(0.0, eta_d, V, eta_d, eta_d_dot, state)
    for name in ("tau", "alpha", "alpha_c_dot", "kappa_dot", "z_eta", "z_V", "e_eta", "e_V", "psi_eta", "psi_V"):
        assert getattr(out, name).shape == (B, 3), name
    assert out.Mhat_dot.shape == (B, 3, 3)
    assert out.valid.shape == out.barrier_ok.shape == (B,)
    assert out.valid.all()
    np.testing.assert_allclose(out.alpha, V, atol=1e-15)
    # on the reference with alpha_c = alpha, tau is the model feedforward C(V) V + D V
    np.testing.assert_allclose(out.tau, coriolis_times(V, CYBERSHIP2) + V @ CYBERSHIP2.D.T, atol=1e-14)
    assert np.all(np.isinf(out.psi_eta))
