"""Exact rational re-verification of the feasibility certificates, with planted faults.

A certificate from the LP solver is floating point; :mod:`usv_verify.analyses.exact`
re-checks it in exact rationals (repairing rounding on the solver's support), and
only then is a result ``proved`` (strength ``rigorous``). Each test plants a fault
the exact check must catch.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from usv_verify.analyses import exact as ex
from usv_verify.analyses.feasibility.assumption1 import _exact_farkas, nonempty, rank_condition
from usv_verify.analyses.feasibility.catalogue import check_all
from usv_verify.analyses.feasibility.certificate_check import _Ctx
from usv_verify.analyses.feasibility.compactness import _exact_dual, bounded
from usv_verify.analyses.feasibility.lemma1 import max_active, max_near, max_violated
from usv_verify.model.constraints import PA1, PA2, PA3, PA4, Polytope
from usv_verify.verdicts import Strength, Verdict

PAPER_SETS = [PA1, PA2, PA3, PA4]
B2 = {"P_a1": 0.45, "P_a2": 0.5, "P_a3": 0.15, "P_a4": 0.5}


def _hex_prism() -> Polytope:
    ang = np.arange(6) * np.pi / 3  # cos, sin in floating point: the rows are not exactly a hexagon
    S = np.vstack([np.column_stack([np.cos(ang), np.sin(ang), np.zeros(6)]), [[0, 0, 1], [0, 0, -1]]])
    return Polytope(S=S, T=-np.ones(8), name="hex")


def _random_polytope(seed: int) -> Polytope:
    rng = np.random.default_rng(seed)
    return Polytope(S=rng.normal(size=(9, 3)), T=-1.0 - rng.random(9), name=f"random-{seed}")


EMPTY = Polytope(S=[[1.0, 0.3, 0.1], [-1.0, -0.3, -0.1]], T=[0.1, 0.2], name="empty strip")
DUPLICATE = Polytope(S=np.vstack([PA1.S, [[1.0, 0.0, 0.0]]]), T=np.append(PA1.T, 1.0), name="P_a1 + duplicate")


@pytest.mark.parametrize("P", PAPER_SETS, ids=[P.name for P in PAPER_SETS])
def test_every_paper_proof_is_exact(P):
    for r in check_all(P, B2[P.name]):
        ev = r.evidence["exact_verification"]
        if r.verdict is Verdict.PROVED:
            assert r.strength is Strength.RIGOROUS and ev["passed"] and ev["certificates_checked"] >= 1, r.summary
        assert r.verdict is not Verdict.NOT_REFUTED, r.summary  # nothing here needed a downgrade


@pytest.mark.parametrize("seed", [3, 11, 13])
def test_rounded_certificates_are_repaired_exactly(seed):
    P = _random_polytope(seed)
    r = bounded(P)
    ev = r.evidence["exact_verification"]
    assert r.verdict is Verdict.PROVED and r.strength is Strength.RIGOROUS
    assert ev["repaired"] >= 1  # generic data: the solver's floats never satisfy S^T y = c exactly
    # the exact bounds agree with the LP box to rounding
    for key, val in r.evidence["exact_bounds"].items():
        sign, i = key[0], int(key.split("_")[1])
        lp = r.evidence["box_upper"][i] if sign == "+" else -r.evidence["box_lower"][i]
        assert val == pytest.approx(lp, abs=1e-7)


def test_the_float_hexagon_is_repaired_where_it_can_be():
    r = bounded(_hex_prism())
    assert r.verdict is Verdict.PROVED and r.evidence["exact_verification"]["repaired"] >= 1
    act = max_active(_hex_prism())
    assert act.verdict is Verdict.PROVED and act.strength is Strength.RIGOROUS, act.summary


# -- planted faults: a perturbed certificate fails ---------------------------------------------

def _ctx():
    return _Ctx()


def _st(P):
    return [[ex.q(P.S[j][i]) for j in range(P.m)] for i in range(P.n)]


@pytest.mark.parametrize("seed", [3, 11])
def test_a_repaired_dual_is_exact_and_one_changed_entry_breaks_it(seed):
    P = _random_polytope(seed)
    ctx = _ctx()
    c = np.array([1.0, 0.0, 0.0])
    import cvxpy as cp
    eta = cp.Variable(3)
    con = P.S @ eta + P.T <= 0
    cp.Problem(cp.Maximize(c @ eta), [con]).solve(solver="HIGHS")
    y_float = np.clip(con.dual_value, 0, None)
    assert not ex.is_nonneg_solution(_st(P), ex.qvec(c), ex.qvec(y_float))  # rounding: not exact as solved
    y = _exact_dual(P, ctx, y_float, c, "genuine")
    assert y is not None and ex.is_nonneg_solution(_st(P), ex.qvec(c), y)
    j = next(k for k, v in enumerate(y) if v > 0)
    for bad_value in (y[j] * (1 + Fraction(1, 10**12)), y[j] + 1, Fraction(0)):
        bad = list(y)
        bad[j] = bad_value  # one entry changed
        assert not ex.is_nonneg_solution(_st(P), ex.qvec(c), bad)
    bad = list(y)
    k = next(k for k, v in enumerate(y) if v == 0)
    bad[k] = Fraction(1, 10**9)  # an entry that was 0
    assert not ex.is_nonneg_solution(_st(P), ex.qvec(c), bad)


def test_a_repair_never_invents_a_certificate():
    ctx = _ctx()  # max eta_0 + 0 over P_a2 is unbounded: no y >= 0 has S^T y = e_0
    assert _exact_dual(PA2, ctx, np.ones(PA2.m), np.array([1.0, 0.0, 0.0]), "impossible") is None
    assert ctx.exact_failures


def test_a_perturbed_farkas_certificate_fails():
    y = np.array([1.0, 1.0]) / 0.3  # genuine: rows sum to 0, T.y = 0.3/0.3 = 1
    ctx = _ctx()
    assert _exact_farkas(EMPTY, ctx, y) is not None
    ctx = _ctx()
    assert _exact_farkas(PA1, ctx, np.array([1.0, 1.0, 0, 0, 0, 0])) is None  # P_a1 is not empty
    assert ctx.exact_failures


def test_exact_solution_is_exact_and_perturbation_is_caught():
    A = [[Fraction(1), Fraction(1), Fraction(0)], [Fraction(0), Fraction(1), Fraction(1)]]
    b = [Fraction(1), Fraction(1)]
    z, how = ex.nonneg_solution(A, b, [0.3, 0.7, 0.3])
    assert how == "exact" or how == "repaired"
    assert [sum(a * x for a, x in zip(row, z)) for row in A] == b and all(x >= 0 for x in z)
    # no nonnegative solution exists when the right side asks for a negative combination
    assert ex.nonneg_solution(A, [Fraction(-1), Fraction(1)], [0.0, 0.0, 1.0])[0] is None


def test_exact_rank_sees_what_floats_round_away():
    eps = 2.0 ** -60  # below double precision relative to 1: numpy's rank says 1, exact says 2
    M = [[ex.q(1.0), ex.q(1.0)], [ex.q(1.0), ex.q(1.0) + ex.q(eps)]]
    assert ex.rank(M) == 2 and ex.det(M) == Fraction(eps)
    assert np.linalg.matrix_rank(np.array([[1.0, 1.0], [1.0, 1.0 + eps]])) == 1


# -- planted faults: a set where Assumption 1 fails is never proved ----------------------------

def test_an_empty_set_is_falsified_with_an_exact_farkas_certificate():
    r = nonempty(EMPTY)
    assert r.verdict is Verdict.FALSIFIED and r.strength is Strength.RIGOROUS


def test_four_planes_through_a_vertex_fail_the_rank_condition_exactly():
    r = rank_condition(DUPLICATE)
    assert r.verdict is Verdict.FALSIFIED and r.strength is Strength.RIGOROUS


def test_an_unbounded_set_is_not_proved_compact():
    r = bounded(PA2)
    assert r.verdict is Verdict.FALSIFIED and r.strength is Strength.RIGOROUS


#: the checks the parametrized tests name
_CHECKS = {f.__name__: f for f in (nonempty, bounded, max_active, max_violated, max_near)}


@pytest.mark.parametrize("check", ["nonempty", "bounded", "max_active"])
def test_a_failing_exact_check_downgrades_to_numerical(check, monkeypatch):
    monkeypatch.setattr(ex, "point_in", lambda S, T, x: (False, Fraction(1)))
    monkeypatch.setattr(ex, "nonneg_solution", lambda *a, **k: (None, "failed"))
    r = _CHECKS[check](_random_polytope(3))
    assert r.verdict is not Verdict.PROVED
    if r.verdict is Verdict.NOT_REFUTED:
        assert r.strength is Strength.NUMERICAL and r.evidence["downgraded_from"] == "proved"
        assert "not proved" in r.summary and r.evidence["exact_verification"]["failures"]


def test_a_point_on_the_wrong_side_by_one_ulp_fails_exactly():
    S, T = ex.qmat(PA1.S), ex.qvec(PA1.T)
    inside = [Fraction(-1), Fraction(1, 2), Fraction(0)]  # on the faces x = -1 and y = 0.5
    assert ex.point_in(S, T, inside)[0]
    outside = [ex.q(np.nextafter(-1.0, 0.0)), Fraction(1, 2), Fraction(0)]  # x = -1 + 1 ulp: violates x <= -1
    ok, top = ex.point_in(S, T, outside)
    assert not ok and top > 0


@pytest.mark.slow
@pytest.mark.parametrize("check", ["max_violated", "max_near"])
def test_lemma1_witness_points_are_checked_exactly(check, monkeypatch):
    P = _random_polytope(3)
    args = (0.3,) if check == "max_near" else ()
    r = _CHECKS[check](P, *args)
    assert r.verdict is Verdict.FALSIFIED and r.strength is Strength.RIGOROUS, r.summary
    # planted: the exact row values disagree with the floats (no row violated, nothing in P_a)
    wrong = Fraction(1) if check == "max_near" else Fraction(-1)
    monkeypatch.setattr(ex, "row_values", lambda S, T, x: [wrong] * len(T))
    r = _CHECKS[check](P, *args)
    assert r.verdict is Verdict.FALSIFIED and r.strength is Strength.NUMERICAL
    assert any(f.startswith("witness:") for f in r.evidence["exact_verification"]["failures"])
