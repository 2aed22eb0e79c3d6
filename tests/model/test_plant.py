"""Tests of usv_verify.model.plant (eq. 1-6, 17): analytic properties of J, C, D and M."""

from __future__ import annotations

import numpy as np
import pytest

from usv_verify.errors import InvalidParameter
from usv_verify.model.plant import (
    CYBERSHIP2,
    VesselParams,
    body_to_earth,
    coriolis,
    coriolis_times,
    damping_matrix,
    derivatives,
    earth_to_body,
    kinetic_energy,
    mass_matrix,
    rotation,
    wrap_angle,
)

RNG_SEED = 20240611


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(RNG_SEED)


# --- J(phi), eq. 1 ------------------------------------------------------------


def test_rotation_is_orthogonal_with_unit_determinant(rng):
    phi = rng.uniform(-10.0, 10.0, size=(7, 5))
    J = rotation(phi)
    assert J.shape == (7, 5, 3, 3)
    eye = np.broadcast_to(np.eye(3), J.shape)
    np.testing.assert_allclose(J @ np.swapaxes(J, -1, -2), eye, atol=1e-15)
    np.testing.assert_allclose(np.swapaxes(J, -1, -2) @ J, eye, atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(J), 1.0, rtol=0, atol=1e-14)


def test_rotation_of_quarter_turn_maps_surge_to_north():
    # J(pi/2) (1, 0, 0) = (0, 1, 0): a vessel heading pi/2 surging moves along +y
    np.testing.assert_allclose(rotation(np.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-16)


def test_body_to_earth_and_back_match_J_and_its_transpose(rng):
    phi = rng.uniform(-np.pi, np.pi, size=11)
    V = rng.normal(size=(11, 3))
    J = rotation(phi)
    np.testing.assert_allclose(body_to_earth(phi, V), np.einsum("bij,bj->bi", J, V), atol=1e-15)
    np.testing.assert_allclose(earth_to_body(phi, V), np.einsum("bji,bj->bi", J, V), atol=1e-15)
    np.testing.assert_allclose(earth_to_body(phi, body_to_earth(phi, V)), V, atol=1e-15)


def test_body_to_earth_broadcasts_one_heading_over_many_vectors(rng):
    V = rng.normal(size=(4, 3))
    out = body_to_earth(np.float64(0.3), V)
    assert out.shape == (4, 3)
    np.testing.assert_allclose(out, V @ rotation(0.3).T, atol=1e-15)


# --- C(V), eq. 4 --------------------------------------------------------------


def test_coriolis_is_skew_symmetric_and_does_no_work(rng):
    V = rng.normal(size=(20, 3)) * [1.0, 0.5, 2.0]
    C = coriolis(V)
    assert C.shape == (20, 3, 3)
    np.testing.assert_array_equal(C, -np.swapaxes(C, -1, -2))
    work = np.einsum("bi,bij,bj->b", V, C, V)
    np.testing.assert_allclose(work, 0.0, atol=1e-13)


def test_coriolis_times_equals_matrix_product(rng):
    V = rng.normal(size=(20, 3))
    np.testing.assert_allclose(coriolis_times(V), np.einsum("bij,bj->bi", coriolis(V), V), rtol=1e-14, atol=1e-14)


def test_coriolis_entries_follow_eq4():
    u, v, r = 0.2, -0.1, 0.3
    p = CYBERSHIP2
    C = coriolis(np.array([u, v, r]))
    assert C[0, 2] == pytest.approx(-(p.m22 * v + p.m23 * r))
    assert C[1, 2] == pytest.approx(p.m11 * u)
    assert C[0, 0] == C[0, 1] == C[1, 0] == C[1, 1] == C[2, 2] == 0.0


# --- derivatives, eq. 2 -------------------------------------------------------


def test_derivatives_solve_the_equation_of_motion(rng):
    eta = rng.normal(size=(6, 3))
    V = rng.normal(size=(6, 3))
    tau = rng.normal(size=(6, 3))
    d = rng.normal(size=3)
    eta_dot, V_dot = derivatives(eta, V, tau, CYBERSHIP2, d)
    np.testing.assert_allclose(eta_dot, body_to_earth(eta[:, 2], V), atol=1e-15)
    # M V_dot + C(V) V + D V = tau + d
    lhs = V_dot @ CYBERSHIP2.M.T + coriolis_times(V) + V @ CYBERSHIP2.D.T
    np.testing.assert_allclose(lhs, tau + d, atol=1e-12)


@pytest.mark.parametrize(
    ("eta_shape", "V_shape", "tau_shape", "out_shape"),
    [
        ((3,), (3,), (3,), (3,)),
        ((5, 3), (5, 3), (5, 3), (5, 3)),
        ((5, 3), (5, 3), (3,), (5, 3)),
        ((2, 4, 3), (2, 4, 3), (4, 3), (2, 4, 3)),
    ],
    ids=["single", "batch", "shared-input", "two-batch-axes"],
)
def test_derivatives_shapes_and_broadcasting(eta_shape, V_shape, tau_shape, out_shape, rng):
    eta, V, tau = (rng.normal(size=s) for s in (eta_shape, V_shape, tau_shape))
    eta_dot, V_dot = derivatives(eta, V, tau)
    assert eta_dot.shape == out_shape
    assert V_dot.shape == out_shape
    # each row equals the unbatched evaluation
    flat = [derivatives(e, w, t) for e, w, t in zip(
        eta.reshape(-1, 3), V.reshape(-1, 3), np.broadcast_to(tau, V.shape).reshape(-1, 3))]
    np.testing.assert_allclose(V_dot.reshape(-1, 3), np.array([f[1] for f in flat]), rtol=1e-14)


def test_free_motion_at_rest_stays_at_rest():
    eta_dot, V_dot = derivatives(np.array([1.0, 2.0, 0.5]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(eta_dot, 0.0)
    np.testing.assert_array_equal(V_dot, 0.0)


# --- VesselParams -------------------------------------------------------------


def test_cybership2_values():
    p = CYBERSHIP2
    assert (p.m11, p.m22, p.m23, p.m32, p.m33) == (25.8, 33.8, 1.0948, 1.0948, 2.76)
    assert (p.d11, p.d22, p.d23, p.d32, p.d33) == (0.72253, 0.88965, 7.25, -0.0313, 1.9)
    np.testing.assert_array_equal(
        mass_matrix(p), [[25.8, 0.0, 0.0], [0.0, 33.8, 1.0948], [0.0, 1.0948, 2.76]]
    )
    np.testing.assert_array_equal(
        damping_matrix(p), [[0.72253, 0.0, 0.0], [0.0, 0.88965, 7.25], [0.0, -0.0313, 1.9]]
    )
    np.testing.assert_allclose(p.M @ p.Minv, np.eye(3), atol=1e-15)
    assert not p.M.flags.writeable and not p.D.flags.writeable


def test_cybership2_damping_has_indefinite_symmetric_part():
    # paper-notes section 1: free motion need not lose energy at every instant
    eig = np.linalg.eigvalsh(0.5 * (CYBERSHIP2.D + CYBERSHIP2.D.T))
    np.testing.assert_allclose(eig, [-2.25, 0.72, 5.04], atol=0.01)
    assert np.all(np.linalg.eigvals(CYBERSHIP2.Minv @ CYBERSHIP2.D).real > 0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"m11": -1.0}, "m11"),
        ({"m22": 0.0}, "m22"),
        ({"m33": np.nan}, "m33"),
        ({"d11": -0.5}, "d11"),
        ({"d23": np.inf}, "d23"),
        ({"m32": 1.0}, "m32"),
        ({"m23": 2.0}, "m32"),
        ({"m23": 20.0, "m32": 20.0}, "M"),
    ],
    ids=["negative-m11", "zero-m22", "nan-m33", "negative-d11", "inf-d23", "m32-ne-m23", "m23-ne-m32", "M-indefinite"],
)
def test_vessel_params_validation_names_the_parameter(kwargs, name):
    with pytest.raises(InvalidParameter) as info:
        VesselParams(**kwargs)
    assert isinstance(info.value, ValueError)
    assert info.value.name == name
    assert str(info.value).startswith(f"{name}=")


def test_scaled_copy_scales_every_entry():
    p = CYBERSHIP2.scaled(mass=2.0, damping=0.5)
    np.testing.assert_allclose(p.M, 2.0 * CYBERSHIP2.M)
    np.testing.assert_allclose(p.D, 0.5 * CYBERSHIP2.D)
    assert "x2" in p.name


# --- wrap_angle, kinetic energy -----------------------------------------------


def test_wrap_angle_range_and_equivalence(rng):
    a = np.concatenate([rng.uniform(-100.0, 100.0, 1000), np.pi * np.arange(-7, 8)])
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    turns = (a - w) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    assert wrap_angle(np.pi) == -np.pi
    assert wrap_angle(-np.pi) == -np.pi
    assert wrap_angle(0.5) == 0.5


def test_wrap_angle_just_below_minus_pi_stays_in_range():
    """Regression: (a + pi) % 2pi rounded to 2pi for a just below -pi and returned +pi."""
    w = wrap_angle(np.nextafter(-np.pi, -np.inf))
    assert -np.pi <= w < np.pi


def test_kinetic_energy(rng):
    V = rng.normal(size=(9, 3))
    E = kinetic_energy(V)
    assert E.shape == (9,)
    np.testing.assert_allclose(E, 0.5 * np.einsum("bi,ij,bj->b", V, CYBERSHIP2.M, V), rtol=1e-14)
    assert np.all(E > 0)  # M is positive definite
    assert kinetic_energy(np.array([1.0, 0.0, 0.0])) == pytest.approx(0.5 * 25.8)
