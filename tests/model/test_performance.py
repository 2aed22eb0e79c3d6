"""Tests of usv_verify.model.performance: the envelope of eq. 7 and the ETF of eq. 9-10, 15-16."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_verify.errors import InvalidParameter
from usv_verify.model.performance import (
    PAPER_ENVELOPE,
    ExponentialEnvelope,
    FixedTimeEnvelope,
    Psi,
    dPsi,
    e_from_eps,
    eps_from_e,
    eps_from_e_masked,
    phi_of,
    xi_of,
)

ENV = PAPER_ENVELOPE
T = ENV.settling_time


# --- FixedTimeEnvelope, eq. 7 -------------------------------------------------


def test_initial_value_is_psi0_plus_psi_inf():
    assert ENV.value(0.0) == pytest.approx(5.0 + 0.02, rel=1e-15)
    assert ENV.initial_value == 5.02


def test_paper_settling_time():
    a = 5 / 6
    assert ENV.a == a
    assert T == pytest.approx(5.0**a / (a * 0.5), rel=1e-15)
    assert round(T, 4) == 9.1767


def test_psi_equals_psi_inf_from_settling_time_on():
    t = np.array([T, T + 1e-9, T + 1.0, 100.0, 1e6])
    np.testing.assert_array_equal(ENV.value(t), 0.02)
    np.testing.assert_array_equal(ENV.rate(t), 0.0)


def test_psi_is_decreasing_and_above_psi_inf_before_T():
    t = np.linspace(0.0, T, 2001)[:-1]
    psi = ENV.value(t)
    assert np.all(np.diff(psi) < 0)
    assert np.all(psi > 0.02)


def test_rate_matches_central_finite_differences():
    t = np.linspace(0.05, T - 0.05, 50)
    h = 1e-5
    fd = (ENV.value(t + h) - ENV.value(t - h)) / (2 * h)
    np.testing.assert_allclose(ENV.rate(t), fd, rtol=1e-7)


def test_rate_tends_to_zero_at_T_for_a_below_one():
    # psi_dot = -lam (psi - psi_inf)^(1-a), 1 - a = 1/6: C^1 but not C^2 at T
    gaps = np.array([1e-2, 1e-4, 1e-6, 1e-8])
    rates = np.abs(ENV.rate(T - gaps))
    assert np.all(np.diff(rates) < 0)
    assert rates[-1] < 0.05
    # exact: lam (a lam dt)^((1-a)/a)
    np.testing.assert_allclose(rates, 0.5 * (ENV.a * 0.5 * gaps) ** ((1 - ENV.a) / ENV.a), rtol=1e-5)


def test_rate_jumps_at_T_for_a_equal_one():
    env = FixedTimeEnvelope(psi0=1.0, psi_inf=0.1, lam=2.0, p=3, d=3)
    assert env.settling_time == pytest.approx(0.5)
    assert env.rate(0.5 - 1e-9) == pytest.approx(-2.0)
    assert env.rate(0.5) == 0.0


def test_psi_solves_its_ode():
    t = np.linspace(0.0, T - 1e-3, 200)
    psi, rate = ENV.value(t), ENV.rate(t)
    np.testing.assert_allclose(rate, -ENV.lam * (psi - ENV.psi_inf) ** (1 - ENV.a), rtol=1e-10)


def test_psi0_override_broadcasts_and_moves_the_settling_time():
    psi0 = np.array([[1.0, 5.0, 10.0]])
    t = np.array([[0.0], [2.0]])
    val = ENV.value(t, psi0)
    assert val.shape == (2, 3)
    np.testing.assert_allclose(val[0], psi0[0] + 0.02)
    np.testing.assert_allclose(val[1, 1], ENV.value(2.0))
    Ts = ENV.settling_time_for(psi0[0])
    assert Ts[1] == pytest.approx(T)
    np.testing.assert_allclose(ENV.value(Ts, psi0[0]), 0.02, atol=1e-12)
    assert ENV.initial_psi0_for(5.02) == pytest.approx(5.0)


PAPER = dict(psi0=5.0, psi_inf=0.02, lam=0.5, p=5, d=6)


@pytest.mark.parametrize(
    ("override", "name"),
    [
        ({"psi0": 0.0}, "psi0"),
        ({"psi0": -1.0}, "psi0"),
        ({"psi_inf": 0.0}, "psi_inf"),
        ({"psi_inf": -0.02}, "psi_inf"),
        ({"lam": 0.0}, "lam"),
        ({"lam": -0.5}, "lam"),
        ({"p": 4, "d": 6}, "p"),
        ({"p": 0}, "p"),
        ({"p": -3}, "p"),
        ({"p": 5, "d": 3}, "d"),
        ({"p": 2.5}, "p"),
        ({"p": 5.0}, "p"),
        ({"d": 6.0}, "d"),
        ({"p": True}, "p"),
        ({"psi0": np.nan}, "psi0"),
        ({"lam": np.inf}, "lam"),
        ({"psi_inf": -np.inf}, "psi_inf"),
    ],
    ids=[
        "psi0-zero", "psi0-negative", "psi_inf-zero", "psi_inf-negative", "lam-zero",
        "lam-negative", "p-even", "p-zero", "p-negative", "d-below-p", "p-non-integer",
        "p-float", "d-float", "p-bool", "psi0-nan", "lam-inf", "psi_inf-minus-inf",
    ],
)
def test_envelope_validation(override, name):
    kwargs = {**PAPER, **override}
    with pytest.raises(InvalidParameter) as info:
        FixedTimeEnvelope(**kwargs)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.name == name
    assert f"{name}={kwargs[name]!r}" in str(err)


def test_paper_exponents_p5_d6_are_accepted():
    env = FixedTimeEnvelope(**PAPER)
    assert (env.p, env.d) == (5, 6)
    assert env == ENV


@pytest.mark.parametrize(
    "t", [-1.0, -1e-12, np.array([0.0, 1.0, -2.0]), np.nan], ids=["minus-one", "tiny-negative", "array", "nan"]
)
@pytest.mark.parametrize("method", ["value", "rate"])
def test_negative_or_nan_time_is_rejected(t, method):
    with pytest.raises(InvalidParameter) as info:
        getattr(ENV, method)(t)
    assert info.value.name == "t"


# --- ExponentialEnvelope ------------------------------------------------------


def test_exponential_envelope_basics():
    env = ExponentialEnvelope(psi0=5.0, psi_inf=0.02, rate_l=0.5)
    assert env.value(0.0) == pytest.approx(5.02)
    assert env.initial_value == 5.02
    assert env.settling_time == pytest.approx(math.log(250.0) / 0.5)
    assert env.value(env.settling_time) == pytest.approx(2 * 0.02)
    t = np.linspace(0.0, 20.0, 41)
    np.testing.assert_allclose(env.rate(t), -0.5 * (env.value(t) - 0.02), rtol=1e-14)
    assert env.value(1e3) == pytest.approx(0.02)
    assert ExponentialEnvelope(psi0=0.01, psi_inf=0.02, rate_l=1.0).settling_time == 0.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"rate_l": 0.0}, "rate_l"), ({"psi0": -1.0}, "psi0"), ({"psi_inf": np.nan}, "psi_inf")],
    ids=["rate-zero", "psi0-negative", "psi_inf-nan"],
)
def test_exponential_envelope_validation(kwargs, name):
    with pytest.raises(InvalidParameter) as info:
        ExponentialEnvelope(**{"psi0": 5.0, "psi_inf": 0.02, "rate_l": 0.5, **kwargs})
    assert info.value.name == name


# --- error transformation, eq. 9-10 ----------------------------------------------


def test_Psi_eps_round_trip():
    eps = np.concatenate([np.linspace(-50.0, 50.0, 201), [0.0, 1e-300, -1e-12]])
    psi = 0.7
    e = e_from_eps(eps, psi)
    assert np.all(np.abs(e) < psi)
    np.testing.assert_allclose(eps_from_e(e, psi), eps, rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(Psi(eps), (2 / np.pi) * np.arctan(eps))


def test_dPsi_matches_finite_differences():
    eps = np.linspace(-5.0, 5.0, 41)
    h = 1e-6
    np.testing.assert_allclose(dPsi(eps), (Psi(eps + h) - Psi(eps - h)) / (2 * h), rtol=1e-8)


@pytest.mark.parametrize("e", [1.0, -1.0, 1.5, np.array([0.1, 2.0])], ids=["on-upper", "on-lower", "beyond", "array"])
def test_eps_from_e_raises_outside_the_funnel(e):
    with pytest.raises(InvalidParameter) as info:
        eps_from_e(e, 1.0)
    assert info.value.name == "e"


def test_eps_from_e_masked_marks_the_outside_nan():
    e = np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 0.999, 1.0, 3.0])
    eps, inside = eps_from_e_masked(e, 1.0)
    np.testing.assert_array_equal(inside, [False, False, True, True, True, True, False, False])
    assert np.all(np.isnan(eps[~inside]))
    np.testing.assert_allclose(eps[inside], np.tan(np.pi * e[inside] / 2))


def test_xi_and_phi_reproduce_eps_dot_of_eq16():
    """From e = psi Psi(eps): eps_dot = xi e_dot + phi (eq. 15-16), checked by finite differences."""
    t = np.linspace(0.5, 6.0, 23)
    h = 1e-5

    def e_of(t):
        return 0.3 * np.cos(1.3 * t) + 0.05

    def eps_of(t):
        return eps_from_e(e_of(t), ENV.value(t))

    eps = eps_of(t)
    eps_dot_fd = (eps_of(t + h) - eps_of(t - h)) / (2 * h)
    e_dot = -0.3 * 1.3 * np.sin(1.3 * t)
    psi, psi_dot = ENV.value(t), ENV.rate(t)
    eps_dot = xi_of(eps, psi) * e_dot + phi_of(eps, psi, psi_dot)
    np.testing.assert_allclose(eps_dot, eps_dot_fd, rtol=1e-6, atol=1e-9)
    # and the closed forms of the definitions
    np.testing.assert_allclose(xi_of(eps, psi), 1.0 / (psi * dPsi(eps)), rtol=1e-14)
    np.testing.assert_allclose(phi_of(eps, psi, psi_dot), -psi_dot * Psi(eps) / (psi * dPsi(eps)), rtol=1e-13)
