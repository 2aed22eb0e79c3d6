"""Tests of usv_verify.analyses.symbolic: the derivation checks of eq. 26-32 and Remark 7."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from usv_verify.analyses import symbolic as sym
from usv_verify.verdicts import CheckResult, Verdict

CONSISTENT = {
    "sym.eq27-28": sym.eq27_to_eq28,
    "sym.eq31-30-32": sym.eq31_in_eq30_gives_eq32,
    "sym.eq26-ev": sym.eq26_ev,
}

PRINTED = {
    "sym.eq27-28.printed-2k": sym.eq27_to_eq28_printed,
    "sym.eq31-30-32.printed-2k": sym.eq31_in_eq30_gives_eq32_printed,
    "sym.eq26-ev.printed-z-over-pi": sym.eq26_ev_printed,
}


@pytest.fixture(scope="module")
def results() -> dict[str, CheckResult]:
    return {r.claim_id: r for r in sym.all_checks()}


@pytest.mark.parametrize("claim_id", sorted(CONSISTENT))
def test_consistent_identity_is_proved(claim_id: str) -> None:
    r = CONSISTENT[claim_id]()
    assert r.claim_id == claim_id
    assert r.verdict is Verdict.PROVED, r.summary
    assert r.witness is None


def _witness_residual(witness: dict) -> float:
    expr = sp.sympify(witness["residual"])
    point = {sp.Symbol(name): sp.Float(value, 30) for name, value in witness["point"].items()}
    assert expr.free_symbols <= set(point), "the witness must fix every free symbol"
    return float(expr.xreplace(point).evalf(30))


@pytest.mark.parametrize("claim_id", sorted(PRINTED))
def test_printed_variant_is_falsified_with_replayable_witness(claim_id: str) -> None:
    r = PRINTED[claim_id]()
    assert r.claim_id == claim_id
    assert r.verdict is Verdict.FALSIFIED, r.summary
    assert r.witness is not None
    assert all(isinstance(v, float) for v in r.witness["point"].values())
    replayed = _witness_residual(r.witness)
    assert abs(replayed) > 1e-6
    assert replayed == pytest.approx(r.witness["residual_value"], rel=1e-9)
    assert r.witness["lhs_value"] - r.witness["rhs_value"] == pytest.approx(replayed, rel=1e-9)


@pytest.mark.slow
def test_remark7_limits_are_zero_and_first_term_is_linear() -> None:
    r = sym.remark7_limits()
    assert r.verdict is Verdict.PROVED, r.summary
    assert set(r.evidence["limits"].values()) == {"0"}
    assert len(r.evidence["limits"]) == 4
    lead = sp.sympify(r.evidence["leading_terms"]["l/(z xi) sin(theta) cos(theta)"])
    z, psi, l, k = sp.symbols("z psi l k")
    assert sp.simplify(lead - l * psi * z / k**2) == 0


def test_printed_step2_limit_without_square_is_falsified() -> None:
    r = sym.remark7_ev_limit_printed()
    assert r.verdict is Verdict.FALSIFIED
    assert sp.simplify(sp.sympify(r.witness["limit"]) - sp.Symbol("psi") / sp.pi) == 0
    assert r.witness["limit_value"] == pytest.approx(1 / np.pi)


def test_v_positive_for_k2_below_pi_is_proved() -> None:
    r = sym.v_positive_condition()
    assert r.verdict is Verdict.PROVED, r.summary
    assert all(p["verdict"] == "proved" for p in r.evidence["parts"].values())


def test_v_positive_beyond_k2_pi_is_proved_not_falsified() -> None:
    """The paper notes expected v to vanish for some k^2 > pi; it never does.

    v > sec^2(theta) - tan(theta)/theta > 0 for 0 < |z| < k and any k > 0, so the
    check is proved and no witness exists (the k^2 < pi condition is only sufficient).
    """
    r = sym.v_positive_beyond()
    assert r.claim_id == "sym.v-positive.k2-gt-pi"
    assert r.verdict is Verdict.PROVED, r.summary
    assert r.witness is None
    assert r.evidence["numeric_k_2_5"]["min_v"] > 0.5


@pytest.mark.parametrize("kk", [2.5, 5.0, 40.0], ids=lambda kk: f"k={kk}")
def test_v_has_no_zero_inside_barrier_independently(kk: float) -> None:
    """Independent numpy reference for sym.v-positive.k2-gt-pi, including near |z| = k."""
    zz = np.linspace(-kk, kk, 400_001)[1:-1]
    th = np.pi * zz**2 / (2 * kk**2)
    v = 1 / np.cos(th) ** 2 - 2 * kk**2 / (np.pi * (1 + zz**2)) * np.tan(th)
    assert np.all(v > 0)


# ---- the checker can fail ----------------------------------------------------


@pytest.mark.parametrize("index", range(7), ids=lambda i: f"flip-term-{i}")
def test_planted_sign_flip_in_alpha_is_falsified(index: int) -> None:
    th = sym.theta_of(sym.z, sym.k)
    terms = sym.eq31_terms(th, th)
    terms[index] = -terms[index]
    lhs, rhs = sym.eq32_sides(sp.Add(*terms), th)
    r = sym._identity_check("planted", lhs, rhs, statement="alpha with one sign flipped")
    assert r.verdict is Verdict.FALSIFIED, r.summary
    assert abs(_witness_residual(r.witness)) > 1e-6


def test_planted_fault_in_eq28_is_falsified() -> None:
    """Drop the factor 2 in eq. 28's psi' term."""
    xi_t = sym.xi_of(sym.z_f, sym.psi_f)
    lhs = sp.diff(sym.k**2 / (sp.pi * xi_t) * sp.tan(sym.theta_of(sym.z_f, sym.k)), sym.t)
    th = sym.theta_of(sym.z, sym.k)
    xi = sym.xi_of(sym.z, sym.psi)
    rhs = sym.v_of(sym.z, sym.psi, sym.k, th) * sym.z * sym.W + sym.k**2 * sym.dpsi * (
        1 + sym.z**2
    ) / (sym.psi**2 * xi**2) * sp.tan(th)
    r = sym._identity_check(
        "planted", lhs, rhs, [(sp.Derivative(sym.z_f, sym.t), xi_t * sym.W)], statement="factor 2"
    )
    assert r.verdict is Verdict.FALSIFIED


def test_identity_the_reduction_cannot_see_is_inconclusive_not_proved() -> None:
    """sin(2 theta) = 2 sin cos is true, but the reduction treats 2 theta as a new angle."""
    theta = sp.Symbol("theta", positive=True)
    r = sym._identity_check(
        "double-angle", sp.sin(2 * theta), 2 * sp.sin(theta) * sp.cos(theta), statement="double angle"
    )
    assert r.verdict is Verdict.INCONCLUSIVE


def test_unknown_symbol_is_error_not_proved() -> None:
    q = sp.Symbol("q")
    r = sym._identity_check("unknown", q + 1, 1 + q, statement="no domain for q")
    assert r.verdict is Verdict.ERROR
    assert "q" in r.evidence["error"]


def test_leftover_derivative_is_error() -> None:
    r = sym._identity_check(
        "leftover", sp.Derivative(sym.z_f, sym.t), sp.Integer(0), statement="z' not substituted"
    )
    assert r.verdict is Verdict.ERROR


# ---- the suite -----------------------------------------------------------------


@pytest.mark.slow
def test_all_checks_ids_order_and_json(results: dict[str, CheckResult]) -> None:
    assert tuple(results) == sym.CLAIM_IDS
    assert len(set(sym.CLAIM_IDS)) == len(sym.CLAIM_IDS)
    for r in results.values():
        assert r.verdict is not Verdict.ERROR, r.summary
        json.dumps(r.to_json(), allow_nan=False)
