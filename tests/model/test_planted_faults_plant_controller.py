"""Every plant, controller and envelope claim catches a fault planted in the implementation.

Each test monkeypatches one plausible bug where the check looks it up at call
time (a class method, or a module attribute of ``usv_verify.model.plant``,
``usv_verify.model.controller``, ``usv_verify.model.filter`` or
``usv_verify.claims.envelope``) and asserts that the registry verdict in the
``ci`` profile flips: to ``falsified`` for a claim that holds, away from
``falsified`` for a finding whose cause the fault removes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import usv_verify.claims.envelope as envelope_claims
import usv_verify.model.controller as controller
import usv_verify.model.filter as filt
import usv_verify.model.plant as plant
from usv_verify.claims import get_claim, run_claim
from usv_verify.model.controller import FtppcDesign, TermForm
from usv_verify.model.performance import FixedTimeEnvelope
from usv_verify.verdicts import Verdict

# -- the faults ---------------------------------------------------------------------------------


def _sheared_rotation(monkeypatch):
    """J(phi) with +sin in both off-diagonal places: not orthogonal."""
    orig = plant.rotation

    def rotation(phi):
        J = orig(phi).copy()
        J[..., 0, 1] = -J[..., 0, 1]
        return J

    monkeypatch.setattr(plant, "rotation", rotation)


def _coriolis_sign_flip(monkeypatch):
    """C[2, 0] = -a instead of +a: C no longer skew."""
    orig = plant.coriolis

    def coriolis(V, params=plant.CYBERSHIP2):
        C = orig(V, params).copy()
        C[..., 2, 0] = -C[..., 2, 0]
        return C

    monkeypatch.setattr(plant, "coriolis", coriolis)


def _coriolis_times_sign_flip(monkeypatch):
    """The plant's C(V) V with the yaw entry a u - b v written as a u + b v."""
    orig = plant.coriolis_times

    def coriolis_times(V, params=plant.CYBERSHIP2):
        out = orig(V, params).copy()
        out[..., 2] = out[..., 2] + 2.0 * params.m11 * V[..., 0] * V[..., 1]
        return out

    monkeypatch.setattr(plant, "coriolis_times", coriolis_times)


def _positive_definite_damping(monkeypatch):
    """A vessel whose D has a positive-definite symmetric part: free motion then does lose energy."""
    monkeypatch.setattr(plant, "CYBERSHIP2", replace(plant.CYBERSHIP2, d23=0.5, d32=0.5, name="PD damping"))


def _pd_damping_and_coriolis_flip(monkeypatch):
    """PD damping, but C(V) V no longer power-free: dE/dt != -V^T D V, caught by the identity."""
    _positive_definite_damping(monkeypatch)
    _coriolis_times_sign_flip(monkeypatch)


def _naive_division(monkeypatch):
    """The terms with z in a denominator evaluated as printed, without guard or limit form (0/0 at z = 0)."""
    bt, ev = controller.barrier_terms, controller._ev2_over_2vz
    monkeypatch.setattr(controller, "barrier_terms", lambda z, psi, psi_dot, k, l, form, sigma:
                        bt(z, psi, psi_dot, k, l, TermForm.SIGMA_GUARD, 0.0))
    monkeypatch.setattr(controller, "_ev2_over_2vz", lambda z, psi, v, form, sigma:
                        ev(z, psi, v, TermForm.SIGMA_GUARD, 0.0))


def _guard_does_not_zero(monkeypatch):
    """The sigma guard forgets to zero its terms (it computes the unguarded value everywhere)."""
    bt, ev = controller.barrier_terms, controller._ev2_over_2vz
    monkeypatch.setattr(controller, "barrier_terms", lambda z, psi, psi_dot, k, l, form, sigma:
                        bt(z, psi, psi_dot, k, l, TermForm.LIMIT_STABLE, sigma))
    monkeypatch.setattr(controller, "_ev2_over_2vz",
                        lambda z, psi, v, form, sigma: ev(z, psi, v, TermForm.LIMIT_STABLE, sigma))


def _t1_doubled(monkeypatch):
    """T1 twice too large (a lost factor 1/2 in l/(z xi) sin cos)."""
    bt = controller.barrier_terms

    def barrier_terms(*args):
        out = bt(*args)
        return replace(out, T1=2.0 * out.T1)

    monkeypatch.setattr(controller, "barrier_terms", barrier_terms)


def _v_without_tan_squared(monkeypatch):
    """v = 1 - k^2/(xi psi) tan(theta): sec^2 replaced by 1 (v then goes negative)."""
    bt = controller.barrier_terms

    def barrier_terms(z, psi, psi_dot, k, l, form, sigma):
        out = bt(z, psi, psi_dot, k, l, form, sigma)
        tn = np.tan(np.pi * np.asarray(z) ** 2 / (2.0 * np.asarray(k) ** 2))
        return replace(out, v=out.v - tn * tn)

    monkeypatch.setattr(controller, "barrier_terms", barrier_terms)


def _kappa_forcing_sign_flip(monkeypatch):
    """kappa_dot = -b |omega| - b_bar kappa (sign of the forcing flipped)."""
    orig = filt.filter_derivatives

    def filter_derivatives(omega, kappa_hat, params):
        a, kd = orig(omega, kappa_hat, params)
        return a, kd - 2.0 * params.b * np.abs(omega)

    monkeypatch.setattr(filt, "filter_derivatives", filter_derivatives)


def _euler_double_step(monkeypatch):
    """The controller states advance by 2 h per sample (a period mix-up): h b_bar <= 1 no longer suffices."""
    orig = FtppcDesign.advance
    monkeypatch.setattr(FtppcDesign, "advance", lambda self, state, out, h, rows: orig(self, state, out, 2.0 * h, rows))


def _psi_wrong_exponent(monkeypatch):
    """psi = base^(1/a + 0.1): psi(0) != psi0 + psi_T."""

    def value(self, t, psi0=None):
        t = np.asarray(t, dtype=float)
        base, before = self._base(t, psi0)
        return np.where(before, base ** (1.0 / self.a + 0.1), 0.0) + self.psi_inf

    monkeypatch.setattr(FixedTimeEnvelope, "value", value)


def _rate_wrong_exponent(monkeypatch):
    """psi_dot = -lam base^((1-a)/a + 0.1): disagrees with the derivative of psi."""

    def value_rate(self, t, psi0=None):
        base, before = self._base(t, psi0)
        r = np.where(before, base ** ((1.0 - self.a) / self.a + 0.1), 0.0)
        return base * r + self.psi_inf, -self.lam * r

    monkeypatch.setattr(FixedTimeEnvelope, "value_rate", value_rate)


def _rate_offset_near_T(monkeypatch):
    """psi_dot = -lam (base^((1-a)/a) + (1 - a)): for a < 1 it no longer tends to 0 at T (psi not C^1)."""

    def value_rate(self, t, psi0=None):
        base, before = self._base(t, psi0)
        r = np.where(before, base ** ((1.0 - self.a) / self.a) + (1.0 - self.a), 0.0)
        return base * r + self.psi_inf, -self.lam * r

    monkeypatch.setattr(FixedTimeEnvelope, "value_rate", value_rate)


def _rate_not_zero_after_T(monkeypatch):
    """psi_dot keeps the value -lam after T: psi_dot jumps at T for every a (both branches of the check)."""

    def value_rate(self, t, psi0=None):
        base, before = self._base(t, psi0)
        r = np.where(before, base ** ((1.0 - self.a) / self.a), 0.0)
        return base * r + self.psi_inf, np.where(before, -self.lam * r, -self.lam)

    monkeypatch.setattr(FixedTimeEnvelope, "value_rate", value_rate)


def _funnel_one_over_pi(monkeypatch):
    """e = psi (1/pi) arctan(eps): still inside psi, but no longer inverted by tan(pi e / (2 psi))."""
    monkeypatch.setattr(envelope_claims, "e_from_eps", lambda eps, psi: np.asarray(psi) * np.arctan(eps) / np.pi)


def _xi_missing_half(monkeypatch):
    """xi = pi (1 + eps^2) / psi (the 1/2 of 1/(psi dPsi/deps) lost)."""
    monkeypatch.setattr(envelope_claims, "xi_of",
                        lambda eps, psi: np.pi * (1.0 + np.asarray(eps) ** 2) / np.asarray(psi))


#: (claim id, fault, verdict the claim must give with the fault in place)
FAULTS = [
    ("plant.J-orthogonal", _sheared_rotation, Verdict.FALSIFIED),
    ("plant.C-skew", _coriolis_sign_flip, Verdict.FALSIFIED),
    ("plant.C-skew", _coriolis_times_sign_flip, Verdict.FALSIFIED),
    ("plant.energy-decay", _positive_definite_damping, Verdict.NOT_REFUTED),
    ("plant.energy-decay", _pd_damping_and_coriolis_flip, Verdict.FALSIFIED),
    ("rem7.finite", _naive_division, Verdict.FALSIFIED),
    ("rem7.guarded-terms-vanish", _guard_does_not_zero, Verdict.FALSIFIED),
    ("rem7.guarded-terms-vanish", _t1_doubled, Verdict.FALSIFIED),
    ("rem7.guard-effect", _guard_does_not_zero, Verdict.NOT_REFUTED),
    ("v.controller-positive", _v_without_tan_squared, Verdict.FALSIFIED),
    ("prop1.kappa-nonneg", _kappa_forcing_sign_flip, Verdict.FALSIFIED),
    ("prop1.kappa-nonneg.euler", _kappa_forcing_sign_flip, Verdict.FALSIFIED),
    ("prop1.kappa-nonneg.euler", _euler_double_step, Verdict.FALSIFIED),
    ("def1.psi-bounds", _psi_wrong_exponent, Verdict.FALSIFIED),
    ("def1.rate", _rate_wrong_exponent, Verdict.FALSIFIED),
    ("def1.c1-at-T", _rate_offset_near_T, Verdict.FALSIFIED),
    ("rem2.funnel-roundtrip", _funnel_one_over_pi, Verdict.FALSIFIED),
    ("eq16.transformed-dynamics", _xi_missing_half, Verdict.FALSIFIED),
]


def _param(cid, fault, verdict):
    marks = [pytest.mark.claim(cid)] + ([pytest.mark.slow] if cid == "rem7.guard-effect" else [])
    return pytest.param(cid, fault, verdict, id=f"{cid}-{fault.__name__.lstrip('_')}", marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("claim_id, fault, verdict", [_param(*f) for f in FAULTS])
def test_planted_fault_is_caught(numpy_engine, claim_id, fault, verdict, monkeypatch):
    fault(monkeypatch)
    run = run_claim(claim_id, "ci")
    assert run.result.verdict is verdict, (
        f"{claim_id} with {fault.__name__}: verdict {run.result.verdict.value}, wanted {verdict.value}\n"
        f"{run.result.summary}")
    if verdict is Verdict.FALSIFIED and get_claim(claim_id).replay is not None:
        # the witness replays against the faulty implementation
        assert get_claim(claim_id).replay(run.result.witness).verdict is Verdict.FALSIFIED


def test_every_claim_has_a_fault_that_flips_its_verdict():
    flips = {cid for cid, _, v in FAULTS if v is not get_claim(cid).expected}
    ids = {"plant.J-orthogonal", "plant.C-skew", "plant.energy-decay", "rem7.finite", "rem7.guarded-terms-vanish",
           "rem7.guard-effect", "v.controller-positive", "prop1.kappa-nonneg", "prop1.kappa-nonneg.euler",
           "def1.psi-bounds", "def1.rate", "def1.c1-at-T", "rem2.funnel-roundtrip", "eq16.transformed-dynamics"}
    assert flips == ids


@pytest.mark.claim("def1.c1-at-T")
def test_a_fault_failing_two_branches_is_falsified_not_error(numpy_engine, monkeypatch):
    """Regression: with report_multiple_bugs on, two raise sites gave an ExceptionGroup -> verdict error."""
    _rate_not_zero_after_T(monkeypatch)
    assert run_claim("def1.c1-at-T", "ci").result.verdict is Verdict.FALSIFIED
