"""Tests of usv_verify.model.constraints (eq. 18-19, Remark 4)."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from usv_verify.model.constraints import PA1, PA2, PA3, PA4, Polytope, constraint_groups
from usv_verify.errors import InvalidParameter
from usv_verify.model.plant import rotation

CENTER_PA1 = np.array([-1.5, -1.0, 0.0])


# --- Polytope -----------------------------------------------------------------


def test_margin_at_center_of_pa1_is_half_width_in_x():
    # half-widths: x 0.5, y 1.5, phi 1.57
    assert PA1.signed_margin(CENTER_PA1) == pytest.approx(0.5)
    np.testing.assert_allclose(np.sort(PA1.row_margins(CENTER_PA1)), [0.5, 0.5, 1.5, 1.5, 1.57, 1.57])


@pytest.mark.parametrize(
    "eta",
    [[-1.0, -1.0, 0.0], [-2.0, 0.0, 0.0], [-1.5, 0.5, 0.0], [-1.5, -1.0, -1.57], [-1.0, 0.5, 1.57]],
    ids=["x-upper", "x-lower", "y-upper", "phi-lower", "corner"],
)
def test_margin_on_boundary_is_zero(eta):
    assert PA1.signed_margin(eta) == pytest.approx(0.0, abs=1e-12)
    assert PA1.contains(eta)


@pytest.mark.parametrize(
    ("eta", "distance"),
    [([-0.7, -1.0, 0.0], 0.3), ([-2.25, -1.0, 0.0], 0.25), ([-1.5, 1.5, 0.0], 1.0), ([-1.5, -1.0, 2.0], 0.43)],
    ids=["x-above", "x-below", "y-above", "phi-above"],
)
def test_margin_outside_is_minus_distance(eta, distance):
    assert PA1.signed_margin(eta) == pytest.approx(-distance)
    assert not PA1.contains(eta)
    assert PA1.contains(eta, tol=distance + 1e-9)
    assert not PA1.contains(eta, tol=distance - 1e-9)


def test_margin_normalises_non_unit_rows():
    # 3 x <= 6, i.e. x <= 2: point x = 5 is 3 away, not 9
    p = Polytope(S=[[3.0, 0.0]], T=[-6.0])
    assert p.signed_margin([5.0, 7.0]) == pytest.approx(-3.0)
    np.testing.assert_allclose(p.row_norms, [3.0])


def test_values_and_batch_shapes():
    eta = np.array([[-1.5, -1.0, 0.0], [0.0, 0.0, 0.0]])
    expected = eta @ PA1.S.T + PA1.T
    np.testing.assert_allclose(PA1.values(eta), expected)
    # rows: x-1<=0... for P_a1: x+1, -x-2, y-0.5, -y-2.5, phi-1.57, -phi-1.57
    np.testing.assert_allclose(PA1.values(CENTER_PA1), [-0.5, -0.5, -1.5, -1.5, -1.57, -1.57])
    batch = np.zeros((4, 5, 3))
    assert PA1.values(batch).shape == (4, 5, 6)
    assert PA1.signed_margin(batch).shape == (4, 5)
    assert PA1.contains(batch).shape == (4, 5)
    np.testing.assert_array_equal(PA1.contains(eta), [True, False])


def test_unbounded_box_rows():
    assert (PA2.m, PA2.n) == (4, 3)
    np.testing.assert_array_equal(
        PA2.S, [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
    )
    np.testing.assert_allclose(PA2.T, [1.0, 0.0, -1.57, -1.57])
    assert PA2.contains([1e6, 1e6, 0.0])
    assert not PA2.contains([0.5, 1.0, 0.0])


@pytest.mark.parametrize(
    ("polytope", "m", "name"),
    [(PA1, 6, "P_a1"), (PA2, 4, "P_a2"), (PA3, 6, "P_a3"), (PA4, 4, "P_a4")],
    ids=["PA1", "PA2", "PA3", "PA4"],
)
def test_paper_sets(polytope, m, name):
    assert polytope.m == m
    assert polytope.name == name


def test_box_with_all_infinite_bounds_in_one_coordinate():
    p = Polytope.box([-np.inf, 0.0], [np.inf, 1.0])
    assert p.m == 2
    assert p.contains([-1e9, 0.5])


def test_arrays_are_read_only():
    with pytest.raises(ValueError):
        PA1.S[0, 0] = 5.0
    with pytest.raises(ValueError):
        PA1.T[0] = 5.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(S=[[1.0, 0.0], [0.0, 0.0]], T=[0.0, 0.0]), "S[1]"),
        (dict(S=[[1.0, 0.0]], T=[0.0, 1.0]), "T"),
        (dict(S=[1.0, 0.0], T=[0.0]), "S"),
        (dict(S=np.zeros((0, 3)), T=np.zeros(0)), "S"),
        (dict(S=[[np.nan, 1.0]], T=[0.0]), "S"),
        (dict(S=[[1.0, 1.0]], T=[np.inf]), "T"),
    ],
    ids=["zero-row", "T-shape-mismatch", "S-not-2d", "no-rows", "S-nan", "T-inf"],
)
def test_polytope_validation(kwargs, name):
    with pytest.raises(InvalidParameter, match=r"^" + name.replace("[", r"\[").replace("]", r"\]") + "=") as err:
        Polytope(**kwargs)
    assert err.value.name == name


@pytest.mark.parametrize(
    ("lower", "upper", "name"),
    [
        ([0.0, 1.0], [1.0, 1.0], "upper[1]"),
        ([2.0, 0.0], [1.0, 1.0], "upper[0]"),
        ([np.inf, 0.0], [np.inf, 1.0], "upper[0]"),
        ([np.nan, 0.0], [1.0, 1.0], "lower"),
        ([0.0, 0.0], [1.0, 1.0, 1.0], "upper"),
        ([-np.inf, -np.inf], [np.inf, np.inf], "lower"),
    ],
    ids=["equal-bounds", "lower-above-upper", "lower-plus-inf", "nan-bound", "shape-mismatch", "no-finite-bound"],
)
def test_box_validation(lower, upper, name):
    with pytest.raises(InvalidParameter) as err:
        Polytope.box(lower, upper)
    assert err.value.name == name
    assert str(err.value).startswith(f"{name}=")


def test_eta_of_wrong_width_is_rejected():
    with pytest.raises(InvalidParameter, match="eta"):
        PA1.values([0.0, 0.0])


def test_contains_rejects_negative_tol():
    with pytest.raises(InvalidParameter, match="tol"):
        PA1.contains(CENTER_PA1, tol=-1.0)


# --- constraint groups --------------------------------------------------------


def test_pa1_has_eight_invertible_groups_one_row_per_opposite_pair():
    gs = constraint_groups(PA1)
    assert gs.n_groups == 8 <= comb(PA1.m, PA1.n)
    assert gs.rows.shape == (8, 3)
    for g in gs.groups:
        # opposite pairs are rows (0,1), (2,3), (4,5) of a box
        assert sorted(r // 2 for r in g.rows) == [0, 1, 2]
        np.testing.assert_allclose(g.S @ g.S_inv, np.eye(3), atol=1e-12)
        np.testing.assert_array_equal(g.S, PA1.S[list(g.rows)])
        np.testing.assert_array_equal(g.T, PA1.T[list(g.rows)])
    assert [g.rows for g in gs.groups] == sorted(g.rows for g in gs.groups)  # lexicographic
    assert gs.S.shape == (8, 3, 3) and gs.T.shape == (8, 3)


def test_pa2_has_two_groups_one_per_phi_bound():
    # The brief expected 1 group, but P_a2 has 4 rows (-x, -y, +phi, -phi) and
    # two invertible 3-subsets, one per heading bound; (0, 2, 3) and (1, 2, 3)
    # hold both parallel phi rows and are singular.
    gs = constraint_groups(PA2)
    assert [g.rows for g in gs.groups] == [(0, 1, 2), (0, 1, 3)]


def test_fewer_rows_than_dimensions_gives_one_non_square_group():
    p = Polytope(S=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], T=[-1.0, -1.0])
    gs = constraint_groups(p)
    assert gs.n_groups == 1
    assert gs.groups[0].rows == (0, 1)
    assert gs.groups[0].S_inv is None
    assert gs.x(np.zeros((5, 3))).shape == (5, 1, 2)


def test_groups_skip_singular_subsets():
    # rows 0 and 1 are parallel: only (0, 2) and (1, 2) are groups
    p = Polytope(S=[[1.0, 0.0], [2.0, 0.0], [0.0, 1.0]], T=[0.0, 0.0, 0.0])
    assert [g.rows for g in constraint_groups(p).groups] == [(0, 2), (1, 2)]


def test_no_invertible_group_is_an_error():
    p = Polytope(S=[[1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]], T=[0.0, -1.0, 0.0], name="slab")
    with pytest.raises(InvalidParameter, match="polytope='slab'"):
        constraint_groups(p)


@pytest.mark.parametrize("cond_max", [1.0, 0.0, np.nan], ids=["one", "zero", "nan"])
def test_cond_max_validation(cond_max):
    with pytest.raises(InvalidParameter, match="cond_max"):
        constraint_groups(PA1, cond_max=cond_max)


@pytest.fixture
def batch():
    rng = np.random.default_rng(20240518)
    eta = rng.normal(size=(7, 3)) + CENTER_PA1
    V = rng.normal(size=(7, 3))
    return eta, V


def test_group_x_matches_loop(batch):
    eta, _ = batch
    gs = constraint_groups(PA1)
    x = gs.x(eta)
    assert x.shape == (7, 8, 3)
    for b in range(7):
        for i, g in enumerate(gs.groups):
            np.testing.assert_allclose(x[b, i], g.S @ eta[b] + g.T, rtol=1e-14, atol=1e-14)
            # eq. 19 picks the polytope's own rows
            np.testing.assert_allclose(x[b, i], PA1.values(eta[b])[list(g.rows)], rtol=1e-14, atol=1e-14)


def test_group_x_dot_is_S_J_V(batch):
    eta, V = batch
    gs = constraint_groups(PA1)
    x_dot = gs.x_dot(eta[:, 2], V)
    assert x_dot.shape == (7, 8, 3)
    J = rotation(eta[:, 2])
    for b in range(7):
        for i, g in enumerate(gs.groups):
            np.testing.assert_allclose(x_dot[b, i], g.S @ J[b] @ V[b], rtol=1e-14, atol=1e-14)


def test_group_x_dot_is_time_derivative_of_x(batch):
    eta, V = batch
    gs = constraint_groups(PA2)
    h = 1e-6
    eta_dot = np.einsum("bij,bj->bi", rotation(eta[:, 2]), V)
    numeric = (gs.x(eta + h * eta_dot) - gs.x(eta - h * eta_dot)) / (2 * h)
    np.testing.assert_allclose(gs.x_dot(eta[:, 2], V), numeric, atol=1e-8)


def test_x_dot_needs_n_3():
    gs = constraint_groups(Polytope.box([0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(InvalidParameter, match="polytope.n"):
        gs.x_dot(np.zeros(2), np.zeros((2, 3)))
