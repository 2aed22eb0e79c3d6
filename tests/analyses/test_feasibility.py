"""Tests of usv_verify.analyses.feasibility (Assumption 1, Lemma 1, Remark 4; eq. 18-20)."""

from __future__ import annotations

import json

import cvxpy as cp
import numpy as np
import pytest

from usv_verify.analyses.feasibility import certificate_check
from usv_verify.analyses.feasibility.assumption1 import nonempty, rank_condition
from usv_verify.analyses.feasibility.catalogue import CLAIM_IDS, check_all
from usv_verify.analyses.feasibility.compactness import bounded
from usv_verify.analyses.feasibility.lemma1 import max_active, max_near, max_violated
from usv_verify.analyses.feasibility.remark4 import groups_invertible
from usv_verify.model.constraints import PA1, PA2, PA3, PA4, Polytope
from usv_verify.errors import InvalidParameter
from usv_verify.verdicts import Verdict

PAPER_SETS = [PA1, PA2, PA3, PA4]
PAPER_IDS = [P.name for P in PAPER_SETS]

# Known boxes of the bounded paper sets (section IV; m, m, rad).
BOXES = {
    "P_a1": ([-2.0, -2.5, -1.57], [-1.0, 0.5, 1.57]),
    "P_a3": ([-2.1, -1.5, -1.57], [-1.75, 1.5, 1.57]),
}


def _extend(P: Polytope, S, T, name: str) -> Polytope:
    return Polytope(S=np.vstack([P.S, S]), T=np.concatenate([P.T, T]), name=name)


def _hex_prism() -> Polytope:
    """Six side faces s_j = (cos(j pi/3), sin(j pi/3), 0), t_j = -1, plus |phi| <= 1."""
    j = np.arange(6)
    sides = np.column_stack([np.cos(j * np.pi / 3), np.sin(j * np.pi / 3), np.zeros(6)])
    S = np.vstack([sides, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    return Polytope(S=S, T=-np.ones(8), name="hex_prism")


HEX = _hex_prism()
# PA1 plus the redundant row x <= 5 (row 6).
PA1_REDUNDANT = _extend(PA1, [[1.0, 0.0, 0.0]], [-5.0], "P_a1 + (x <= 5)")
# PA1 plus x <= -1 again: four hyperplanes through the vertex (-1, 0.5, 1.57).
PA1_DUPLICATE = _extend(PA1, [[1.0, 0.0, 0.0]], [1.0], "P_a1 + (x <= -1 twice)")
# PA1 plus three redundant rows whose planes meet phi = 1.57 at (5, 0, 1.57), outside P_a1.
PA1_OUTSIDE = _extend(
    PA1, [[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 0.0, 0.0]], [-5.0, -5.0, -5.0], "P_a1 + 3 rows meeting outside"
)
EMPTY_1D = Polytope(S=[[1.0], [-1.0]], T=[1.0, 1.0], name="x <= -1, x >= 1 (n=1)")
EMPTY_3D = Polytope(S=[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], T=[1.0, 1.0], name="x <= -1, x >= 1 (n=3)")


# --- the paper's four sets -------------------------------------------------------


@pytest.mark.parametrize("P", PAPER_SETS, ids=PAPER_IDS)
def test_paper_set_is_nonempty_with_a_point_inside(P):
    res = nonempty(P)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["polytope"] == P.name
    assert P.contains(res.evidence["point"])
    assert res.evidence["min_margin"] > 0  # full-dimensional


@pytest.mark.parametrize("P", [PA1, PA3], ids=["P_a1", "P_a3"])
def test_bounded_paper_sets_are_proved_with_their_box(P):
    res = bounded(P)
    assert res.verdict is Verdict.PROVED
    lo, hi = BOXES[P.name]
    np.testing.assert_allclose(res.evidence["box_lower"], lo, atol=1e-9)
    np.testing.assert_allclose(res.evidence["box_upper"], hi, atol=1e-9)
    # boxes: the dual certificates are exact, so the certified box is the box
    assert res.evidence["max_dual_residual_l1"] == 0.0
    np.testing.assert_allclose(res.evidence["certified_upper"], hi, atol=1e-12)


@pytest.mark.parametrize("P", [PA2, PA4], ids=["P_a2", "P_a4"])
def test_unbounded_paper_sets_are_falsified_with_a_ray(P):
    res = bounded(P)
    assert res.verdict is Verdict.FALSIFIED
    d = np.array(res.witness["direction"])
    eta0 = np.array(res.witness["point"])
    assert np.linalg.norm(d) > 0
    assert np.all(P.S @ d <= 0)
    assert np.all(P.contains(eta0 + np.array([[0.0], [1e3], [1e6]]) * d))


@pytest.mark.parametrize("P", PAPER_SETS, ids=PAPER_IDS)
def test_paper_set_satisfies_the_rank_condition(P):
    res = rank_condition(P)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["n_subsets"] == {6: 15, 4: 1}[P.m]
    assert res.evidence["min_inconsistency"] > 0.1


@pytest.mark.parametrize("P", PAPER_SETS, ids=PAPER_IDS)
def test_literal_lemma1_holds_on_paper_sets_with_three_violations(P):
    # By hand: opposite rows of a box cannot both be violated, so at most one row
    # per coordinate: 3 = n (P_a2/P_a4 have one row for x and y: again 3).
    res = max_violated(P)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["max_violated"] == 3
    assert res.evidence["complete"] and res.evidence["n_ambiguous"] == 0
    eta = np.array(res.evidence["argmax_point"])
    assert np.count_nonzero(P.values(eta) > 0) == 3
    # one row per coordinate among the violated ones
    axes = {int(np.flatnonzero(P.S[j])[0]) for j in res.evidence["argmax_rows"]}
    assert axes == {0, 1, 2}


def test_box_corner_point_violates_exactly_three_rows_by_hand():
    eta = np.array([0.0, 1.0, 2.0])  # beyond the corner (-1, 0.5, 1.57) of P_a1
    assert np.count_nonzero(PA1.values(eta) > 0) == 3


@pytest.mark.parametrize("P", PAPER_SETS, ids=PAPER_IDS)
def test_at_most_three_rows_active_on_paper_sets(P):
    res = max_active(P)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["max_active"] == 3
    eta = np.array(res.evidence["argmax_point"])
    assert np.count_nonzero(np.abs(P.values(eta)) <= 1e-12) == 3  # a vertex (or edge point) of P_a


@pytest.mark.parametrize(("P", "n_groups"), [(PA1, 8), (PA2, 2), (PA3, 8), (PA4, 2)], ids=PAPER_IDS)
def test_paper_set_groups_are_invertible(P, n_groups):
    res = groups_invertible(P)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["n_groups"] == n_groups
    assert res.evidence["cond_max"] == pytest.approx(1.0)
    assert res.evidence["uncovered_rows"] == []


# --- lemma1.near-b2 --------------------------------------------------------------


@pytest.mark.parametrize(
    ("P", "critical"),
    [(PA1, 0.5), (PA2, 1.57), (PA3, 0.175), (PA4, 1.57), (HEX, 0.5)],
    ids=["P_a1", "P_a2", "P_a3", "P_a4", "hex"],
)
def test_critical_b2_is_half_the_narrowest_width(P, critical):
    # boxes: two opposite rows are both within b2 at the mid-plane once b2 >= half-width;
    # hexagon: three consecutive side faces (rank 2) at a face midpoint once b2 >= 1/2.
    below = max_near(P, b2=0.9 * critical)
    assert below.verdict is Verdict.PROVED
    assert below.evidence["critical_b2"] == pytest.approx(critical, abs=1e-9)
    above = max_near(P, b2=1.1 * critical)
    assert above.verdict is Verdict.FALSIFIED
    vals = np.array(above.witness["row_values"])
    rows = above.witness["near_rows"]
    assert np.all(vals <= 1e-12) and np.all(vals[rows] >= -1.1 * critical - 1e-12)
    assert above.witness["groups_containing"] == []


def test_pa3_fails_near_check_at_the_scenario_b2():
    # usv_verify.scenarios.shipped.PAPER_SWITCH uses b2 = 0.5; P_a3 is 0.35 m wide in x.
    res = max_near(PA3, b2=0.5)
    assert res.verdict is Verdict.FALSIFIED
    assert sorted(res.witness["near_rows"]) == [0, 1]  # x <= -1.75 and x >= -2.1
    assert res.witness["eta"][0] == pytest.approx(-1.925, abs=0.15)
    assert not res.evidence["tie"]


def test_pa1_at_b2_half_is_a_tie_closed_reading_fails():
    res = max_near(PA1, b2=0.5)
    assert res.verdict is Verdict.FALSIFIED
    assert res.evidence["tie"]
    np.testing.assert_allclose(np.array(res.witness["row_values"])[[0, 1]], [-0.5, -0.5], atol=1e-12)
    assert "open reading" in res.summary


# --- user sets: redundant, duplicate and degenerate rows ----------------------------


def test_redundant_row_keeps_rank_condition_but_breaks_literal_lemma1():
    assert rank_condition(PA1_REDUNDANT).verdict is Verdict.PROVED
    lit = max_violated(PA1_REDUNDANT)
    assert lit.verdict is Verdict.FALSIFIED
    assert lit.evidence["max_violated"] == 4
    eta = np.array(lit.witness["eta"])
    assert np.count_nonzero(PA1_REDUNDANT.values(eta) > 0) == 4
    assert {0, 6} <= set(lit.witness["violated_rows"])  # x <= -1 and x <= 5 together, at x > 5
    act = max_active(PA1_REDUNDANT)
    assert act.verdict is Verdict.PROVED and act.evidence["max_active"] == 3


def test_duplicate_row_fails_rank_condition_and_active_count():
    rank = rank_condition(PA1_DUPLICATE)
    assert rank.verdict is Verdict.FALSIFIED
    rows, point = rank.witness["rows"], np.array(rank.witness["common_point"])
    assert len(rows) == 4
    np.testing.assert_allclose(PA1_DUPLICATE.S[rows] @ point + PA1_DUPLICATE.T[rows], 0.0, atol=1e-12)
    act = max_active(PA1_DUPLICATE)
    assert act.verdict is Verdict.FALSIFIED and act.evidence["max_active"] == 4
    np.testing.assert_allclose(act.witness["eta"], [-1.0, 0.5, 1.57], atol=1e-9)


def test_rank_condition_is_strictly_stronger_than_the_active_count():
    # four planes meet at (5, 0, 1.57), outside P_a1: rank fails, no point of P_a has 4 active rows
    rank = rank_condition(PA1_OUTSIDE)
    assert rank.verdict is Verdict.FALSIFIED
    np.testing.assert_allclose(rank.witness["common_point"], [5.0, 0.0, 1.57], atol=1e-9)
    assert rank.witness["in_P"] is False
    act = max_active(PA1_OUTSIDE)
    assert act.verdict is Verdict.PROVED and act.evidence["max_active"] == 3


@pytest.mark.parametrize(
    ("T3", "verdict"), [(0.0, Verdict.FALSIFIED), (-1.0, Verdict.PROVED)], ids=["concurrent", "shifted"]
)
def test_rank_condition_detects_three_lines_through_one_point_in_2d(T3, verdict):
    P = Polytope(S=[[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], T=[0.0, 0.0, T3], name="2-D triangle")
    res = rank_condition(P)
    assert res.verdict is verdict
    if verdict is Verdict.FALSIFIED:
        np.testing.assert_allclose(res.witness["common_point"], [0.0, 0.0], atol=1e-12)


def test_parallel_box_rows_are_inconsistent_pairs():
    # x <= -1 and x >= -2 (rows 0, 1 of P_a1): rank S = 1 < rank [S T] = 2
    H = np.column_stack([PA1.S[:2], PA1.T[:2]])
    assert np.linalg.matrix_rank(PA1.S[:2]) == 1 < np.linalg.matrix_rank(H) == 2


@pytest.mark.slow
def test_flat_set_has_no_strict_double_violation_but_four_active_rows():
    flat = Polytope.box([0.0, -1.0, -1.0], [1.0, 1.0, 1.0], name="flat")
    flat = Polytope(S=flat.S, T=np.where(np.arange(6) == 0, 0.0, flat.T), name="x = 0 slab")  # x <= 0, x >= 0
    assert nonempty(flat).verdict is Verdict.PROVED
    lit = max_violated(flat)  # x > 0 and x < 0 never together: margin exactly 0, certified
    assert lit.verdict is Verdict.PROVED and lit.evidence["max_violated"] == 3
    assert max_active(flat).verdict is Verdict.FALSIFIED
    assert rank_condition(flat).verdict is Verdict.FALSIFIED


# --- empty sets -------------------------------------------------------------------


@pytest.mark.parametrize("P", [EMPTY_1D, EMPTY_3D], ids=["n=1", "n=3"])
def test_empty_set_is_falsified_with_a_farkas_certificate(P):
    res = nonempty(P)
    assert res.verdict is Verdict.FALSIFIED
    y = np.array(res.witness["y"])
    assert np.all(y >= 0)
    np.testing.assert_allclose(P.S.T @ y, 0.0, atol=1e-12)
    assert P.T @ y > 0


def test_empty_interval_is_bounded_for_every_offset():
    res = bounded(EMPTY_1D)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["empty"] is True


@pytest.mark.parametrize(
    "check", [bounded, max_active, lambda P: max_near(P, 0.3)], ids=["bounded", "active", "near"]
)
def test_empty_set_claims_about_its_points_are_vacuous(check):
    res = check(EMPTY_3D)
    assert res.verdict is Verdict.INCONCLUSIVE
    assert "empty" in res.summary and "vacuous" in res.summary


def test_empty_interval_violates_both_rows_at_zero():
    # n = 1: eta = 0 violates x <= -1 and x >= 1, 2 > n
    res = max_violated(EMPTY_1D)
    assert res.verdict is Verdict.FALSIFIED and res.evidence["max_violated"] == 2


# --- the hexagonal prism -------------------------------------------------------------


def test_hex_prism_rank_condition_holds():
    res = rank_condition(HEX)
    assert res.verdict is Verdict.PROVED
    assert res.evidence["n_subsets"] == 70  # C(8, 4)


def test_hex_prism_literal_lemma1_is_falsified_with_four_violations():
    res = max_violated(HEX)
    assert res.verdict is Verdict.FALSIFIED
    assert res.evidence["max_violated"] == 4  # 3 side faces (an open half-circle) + 1 phi bound
    assert res.evidence["complete"]
    eta = np.array(res.witness["eta"])
    violated = np.flatnonzero(HEX.values(eta) > 0)
    assert violated.size == 4
    assert np.count_nonzero(violated < 6) == 3 and np.count_nonzero(violated >= 6) == 1


def test_hex_prism_far_point_by_hand():
    # eta = (10, 0, 2): faces 0 (s.p = 10), 1 and 5 (s.p = 5) and phi <= 1
    vals = HEX.values([10.0, 0.0, 2.0])
    assert np.flatnonzero(vals > 0).tolist() == [0, 1, 5, 6]


def test_hex_prism_active_count_and_groups():
    act = max_active(HEX)
    assert act.verdict is Verdict.PROVED and act.evidence["max_active"] == 3  # hexagon vertex x phi bound
    grp = groups_invertible(HEX)
    assert grp.verdict is Verdict.PROVED
    assert grp.evidence["n_groups"] == 24  # 12 non-parallel side pairs x 2 phi rows
    assert grp.evidence["C(m,n)"] == 56


# --- planted faults -------------------------------------------------------------------


def _corrupting_solve(real):
    def solve(problem, ctx):
        status = real(problem, ctx)
        for var in problem.variables():
            if var.value is not None:
                var.value = np.asarray(var.value) + 10.0
        return status

    return solve


@pytest.mark.parametrize(
    "check",
    [nonempty, bounded, max_violated, max_active, lambda P: max_near(P, 0.3)],
    ids=["nonempty", "bounded", "literal", "active", "near"],
)
def test_corrupted_solver_point_yields_error_not_proved(monkeypatch, check):
    monkeypatch.setattr(certificate_check, "_solve", _corrupting_solve(certificate_check._solve))
    res = check(PA1)
    assert res.verdict is Verdict.ERROR
    assert "re-verification" in res.summary or "certif" in res.summary


@pytest.mark.parametrize(
    "check",
    [nonempty, bounded, max_violated, max_active, lambda P: max_near(P, 0.3)],
    ids=["nonempty", "bounded", "literal", "active", "near"],
)
def test_solver_failure_yields_error(monkeypatch, check):
    def fail(self, *args, **kwargs):
        raise cp.error.SolverError("planted failure")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    res = check(PA1)
    assert res.verdict is Verdict.ERROR
    assert "planted failure" in res.summary


def test_missing_solver_yields_error(monkeypatch):
    monkeypatch.setattr(certificate_check, "LP_SOLVER", "NO_SUCH_SOLVER")
    res = nonempty(PA1)
    assert res.verdict is Verdict.ERROR
    assert "not installed" in res.summary


def test_exhausted_budget_is_inconclusive():
    res = max_violated(HEX, max_lps=5)
    assert res.verdict is Verdict.INCONCLUSIVE
    assert res.evidence["complete"] is False


# --- bad input and result format ------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: nonempty("not a polytope"), "P"),
        (lambda: max_near(PA1, b2=0.0), "b2"),
        (lambda: max_near(PA1, b2=float("nan")), "b2"),
        (lambda: max_violated(PA1, eps=-1e-6), "eps"),
        (lambda: max_active(PA1, max_lps=0), "max_lps"),
        (lambda: rank_condition(PA1, rtol=-1.0), "rtol"),
        (lambda: check_all(PA1, b2=-1.0), "b2"),
    ],
    ids=["not-polytope", "b2-zero", "b2-nan", "eps-negative", "budget-zero", "rtol-negative", "check-all-b2"],
)
def test_invalid_input_raises_invalid_parameter(call, name):
    with pytest.raises(InvalidParameter) as info:
        call()
    assert info.value.name == name


@pytest.mark.slow
@pytest.mark.parametrize("P", [PA1, HEX], ids=["P_a1", "hex"])
def test_check_all_covers_every_claim_and_is_json(P):
    results = check_all(P, b2=0.3)
    assert [r.claim_id for r in results] == list(CLAIM_IDS)
    for r in results:
        assert r.evidence["polytope"] == P.name
        assert r.evidence["solver_warnings"] == []
        json.dumps(r.to_json(), allow_nan=False)
    assert all(r.verdict is not Verdict.ERROR for r in results)
