"""Tests of usv_verify.model.shared (eq. 20, 46-48)."""

from __future__ import annotations

import numpy as np
import pytest

from usv_verify.model.constraints import PA1, constraint_groups
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.model.shared import (
    BlendLaw,
    Classification,
    DangerousReading,
    SwitchParams,
    blend,
    classify,
    g_b,
    in_dangerous_set,
    in_hysteresis_set,
    in_safe_set,
    n_autonomy_groups,
    update_switch,
)

B1, B2 = 0.1, 0.3
CONSISTENT = SwitchParams(b1=B1, b2=B2)
PRINTED = SwitchParams(b1=B1, b2=B2, dangerous_reading=DangerousReading.PRINTED)


# --- parameters ---------------------------------------------------------------


def test_switch_params_defaults_to_consistent_reading():
    assert CONSISTENT.dangerous_reading is DangerousReading.CONSISTENT
    assert SwitchParams(b1=1, b2=2, dangerous_reading="printed").dangerous_reading is DangerousReading.PRINTED


@pytest.mark.parametrize(
    ("b1", "b2", "name"),
    [(0.0, 1.0, "b1"), (-0.1, 1.0, "b1"), (np.nan, 1.0, "b1"), (0.5, 0.5, "b2"), (0.5, 0.2, "b2"), (0.1, np.inf, "b2")],
    ids=["b1-zero", "b1-negative", "b1-nan", "b2-equal-b1", "b2-below-b1", "b2-inf"],
)
def test_switch_params_validation(b1, b2, name):
    with pytest.raises(InvalidParameter) as err:
        SwitchParams(b1=b1, b2=b2)
    assert err.value.name == name
    assert str(err.value).startswith(f"{name}=")


def test_b2_error_names_b1():
    with pytest.raises(InvalidParameter, match=r"b2=0.2 is invalid: must be > b1 = 0.5"):
        SwitchParams(b1=0.5, b2=0.2)


def test_unknown_dangerous_reading():
    with pytest.raises(UnknownName, match="printed, consistent"):
        SwitchParams(b1=0.1, b2=0.2, dangerous_reading="literal")


# --- g_b ----------------------------------------------------------------------


def test_g_b_properties():
    b = 0.3
    assert g_b(0.0, b) == 0.0
    x_in = np.linspace(-b + 1e-6, 0.0, 201)
    g_in = g_b(x_in, b)
    assert np.all(g_in >= 0.0)
    assert np.all(np.diff(g_in) < 0.0)  # decreasing
    assert g_b(-b + 1e-9, b) > 1e8
    assert np.all(g_b(np.linspace(1e-3, 10.0, 50), b) < 0.0)
    np.testing.assert_allclose(g_b(-0.1, b), 1.0 / 0.2 - 1.0 / 0.3)


def test_g_b_is_inf_at_and_beyond_minus_b_without_warnings():
    # filterwarnings = error would turn a division warning into a failure
    np.testing.assert_array_equal(g_b(np.array([-0.3, -0.5, -1e9]), 0.3), np.inf)


def test_g_b_ordering_of_the_two_barriers():
    x_neg = np.linspace(-B1 + 1e-6, -1e-6, 50)
    assert np.all(g_b(x_neg, B1) > g_b(x_neg, B2))
    x_pos = np.linspace(1e-3, 5.0, 50)
    assert np.all(g_b(x_pos, B1) < g_b(x_pos, B2))


def test_g_b_rejects_bad_b():
    with pytest.raises(InvalidParameter, match="^b="):
        g_b(0.0, 0.0)


# --- classification -----------------------------------------------------------

# With b1 = 0.1, b2 = 0.3: g_b1(-0.05) = 10, g_b2(-0.05) = 0.667,
# g_b2(-0.2) = 6.67, g_b1(0.1) = -5, g_b2(0.1) = -0.833.
CASES = [
    # id, x (one group), x_dot, label CONSISTENT, label PRINTED
    ("deep-inside-fast", [-1.0, -1.0, -1.0], [100.0, 100.0, 100.0], "safe", "safe"),
    ("b2-band-slow", [-0.2, -1.0, -1.0], [1.0, 0.0, 0.0], "safe", "safe"),
    ("b2-band-fast", [-0.2, -1.0, -1.0], [10.0, 0.0, 0.0], "hysteresis", "hysteresis"),
    ("b1-band-approach-fast", [-0.05, -1.0, -1.0], [12.0, 0.0, 0.0], "dangerous", "dangerous"),
    ("b1-band-approach-moderate", [-0.05, -1.0, -1.0], [5.0, 0.0, 0.0], "hysteresis", "hysteresis"),
    ("b1-band-receding", [-0.05, -1.0, -1.0], [-1.0, 0.0, 0.0], "safe", "safe"),
    ("at-minus-b1-infinite-barrier", [-0.1, -1.0, -1.0], [100.0, 0.0, 0.0], "hysteresis", "hysteresis"),
    ("boundary-moving-out", [0.0, -1.0, -1.0], [0.5, 0.0, 0.0], "dangerous", "hysteresis"),
    ("boundary-at-rest", [0.0, -1.0, -1.0], [0.0, 0.0, 0.0], "dangerous", "safe"),
    ("outside-moving-out", [0.1, -1.0, -1.0], [0.5, 0.0, 0.0], "dangerous", "hysteresis"),
    ("outside-returning-fast", [0.1, -1.0, -1.0], [-1.0, 0.0, 0.0], "dangerous", "safe"),
    ("outside-returning-very-fast", [0.1, -1.0, -1.0], [-6.0, 0.0, 0.0], "safe", "safe"),
    ("one-row-dangerous-one-hysteresis", [-0.05, -0.2, -1.0], [12.0, 10.0, 0.0], "dangerous", "dangerous"),
]


def _label(cls: Classification) -> str:
    (label,) = [k for k in ("safe", "dangerous", "hysteresis") if getattr(cls, k).item()]
    return label


@pytest.mark.parametrize(("x", "x_dot", "expected"), [c[1:4] for c in CASES], ids=[c[0] for c in CASES])
def test_classify_consistent(x, x_dot, expected):
    assert _label(classify([x], [x_dot], CONSISTENT)) == expected


@pytest.mark.parametrize(("x", "x_dot", "expected"), [(c[1], c[2], c[4]) for c in CASES], ids=[c[0] for c in CASES])
def test_classify_printed(x, x_dot, expected):
    assert _label(classify([x], [x_dot], PRINTED)) == expected


def test_classify_is_vectorized_and_partitions():
    x = np.array([c[1] for c in CASES])[:, None, :].repeat(2, axis=1)  # (B, N_c=2, n)
    x_dot = np.array([c[2] for c in CASES])[:, None, :].repeat(2, axis=1)
    cls = classify(x, x_dot, CONSISTENT)
    assert cls.safe.shape == (len(CASES), 2)
    total = cls.safe.astype(int) + cls.dangerous + cls.hysteresis
    np.testing.assert_array_equal(total, 1)
    for b, case in enumerate(CASES):
        assert _label(classify([case[1]], [case[2]], CONSISTENT)) == case[3]
        assert bool(getattr(cls, case[3])[b, 0])


def test_classify_rejects_non_finite():
    with pytest.raises(InvalidParameter, match="^x_dot="):
        classify([[-1.0, -1.0, -1.0]], [[np.nan, 0.0, 0.0]], CONSISTENT)


def test_pa1_approach_of_one_face_makes_its_four_groups_dangerous():
    gs = constraint_groups(PA1)
    eta = np.array([-1.05, -1.0, 0.0])  # 5 cm inside the face x <= -1 (row 0)
    V = np.array([12.0, 0.0, 0.0])  # heading 0: straight at the face
    cls = classify(gs.x(eta), gs.x_dot(eta[2], V), CONSISTENT)
    has_row0 = np.any(gs.rows == 0, axis=1)
    np.testing.assert_array_equal(cls.dangerous, has_row0)
    np.testing.assert_array_equal(cls.safe, ~has_row0)
    assert in_dangerous_set(cls) and not in_safe_set(cls) and not in_hysteresis_set(cls)


def test_region_unions_and_intersections():
    cls = Classification(
        safe=np.array([[True, True], [True, False], [False, False]]),
        dangerous=np.array([[False, False], [False, False], [True, False]]),
        hysteresis=np.array([[False, False], [False, True], [False, True]]),
    )
    np.testing.assert_array_equal(in_safe_set(cls), [True, False, False])
    np.testing.assert_array_equal(in_dangerous_set(cls), [False, False, True])
    np.testing.assert_array_equal(in_hysteresis_set(cls), [False, True, False])


@pytest.mark.parametrize(
    "flags",
    [(True, True, False), (False, False, False), (True, False, True)],
    ids=["safe-and-dangerous", "none", "safe-and-hysteresis"],
)
def test_classification_must_be_a_partition(flags):
    s, d, h = (np.array([f]) for f in flags)
    with pytest.raises(InvalidParameter, match="exactly one"):
        Classification(safe=s, dangerous=d, hysteresis=h)


# --- latch (eq. 47-48) --------------------------------------------------------


def _cls(label: str) -> Classification:
    return Classification(**{k: np.array([k == label]) for k in ("safe", "dangerous", "hysteresis")})


@pytest.mark.parametrize(
    ("k_prev", "label", "expected"),
    [
        (0.0, "safe", 1.0),
        (1.0, "safe", 1.0),
        (0.0, "hysteresis", 0.0),
        (1.0, "hysteresis", 1.0),
        (0.0, "dangerous", 0.0),
        (1.0, "dangerous", 0.0),
    ],
    ids=["0-safe", "1-safe", "0-hyst", "1-hyst", "0-dangerous", "1-dangerous"],
)
def test_latch_truth_table(k_prev, label, expected):
    k = update_switch(np.array([k_prev]), _cls(label))
    assert k.dtype == float
    np.testing.assert_array_equal(k, [expected])


def test_update_switch_is_pure_and_broadcasts():
    k_prev = np.array([1.0, 1.0, 0.0])
    cls = Classification(
        safe=np.array([False, False, True]),
        dangerous=np.array([True, False, False]),
        hysteresis=np.array([False, True, False]),
    )
    np.testing.assert_array_equal(update_switch(k_prev, cls), [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(k_prev, [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(update_switch(1.0, cls), [0.0, 1.0, 1.0])


@pytest.mark.parametrize("k_prev", [0.5, 2.0, np.nan], ids=["half", "two", "nan"])
def test_update_switch_rejects_non_binary_k_prev(k_prev):
    with pytest.raises(InvalidParameter, match="^k_prev="):
        update_switch(k_prev, _cls("hysteresis"))


# --- blend (eq. 46) -----------------------------------------------------------

U_H = np.array([0.5, -0.2, 0.1])
TAU = np.array([3.0, 1.0, -2.0])


@pytest.mark.parametrize("law", list(BlendLaw), ids=[law.value for law in BlendLaw])
def test_blend_all_human_is_transparent(law):
    u_s, k = blend(np.ones(8), U_H, TAU, law)
    assert k == 1.0
    np.testing.assert_array_equal(u_s, U_H)


@pytest.mark.parametrize("law", list(BlendLaw), ids=[law.value for law in BlendLaw])
def test_blend_one_group_at_zero_gives_tau(law):
    k_groups = np.ones(8)
    k_groups[3] = 0.0
    u_s, k = blend(k_groups, U_H, TAU, law)
    assert k == 0.0
    np.testing.assert_allclose(u_s, TAU)


def test_printed_blend_multiplies_tau_by_number_of_groups_at_zero():
    gs = constraint_groups(PA1)
    eta = np.array([-1.05, -1.0, 0.0])
    V = np.array([12.0, 0.0, 0.0])
    cls = classify(gs.x(eta), gs.x_dot(eta[2], V), CONSISTENT)
    k_groups = update_switch(np.ones(gs.n_groups), cls)
    assert n_autonomy_groups(k_groups) == 4
    u_printed, k = blend(k_groups, U_H, TAU, BlendLaw.PRINTED_EQ46)
    u_consistent, _ = blend(k_groups, U_H, TAU, BlendLaw.CONSISTENT)
    assert k == 0.0
    np.testing.assert_allclose(u_printed, 4.0 * TAU)
    np.testing.assert_allclose(u_consistent, TAU)


def test_blend_is_vectorized():
    k_groups = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    u_h = np.tile(U_H, (3, 1))
    u_s, k = blend(k_groups, u_h, TAU, BlendLaw.PRINTED_EQ46)
    np.testing.assert_array_equal(k, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(u_s, [U_H, TAU, 2.0 * TAU])
    np.testing.assert_array_equal(n_autonomy_groups(k_groups), [0, 1, 2])


def test_blend_accepts_law_value_and_rejects_unknown():
    u_s, _ = blend(np.zeros(2), U_H, TAU, "printed-eq46")
    np.testing.assert_allclose(u_s, 2.0 * TAU)
    with pytest.raises(UnknownName, match="consistent, printed-eq46"):
        blend(np.zeros(2), U_H, TAU, "sum")


@pytest.mark.parametrize("law", list(BlendLaw), ids=[law.value for law in BlendLaw])
def test_blend_law_formula_is_documented(law):
    assert law.formula.startswith("u_s = ")
