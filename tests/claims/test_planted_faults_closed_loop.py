"""Planted faults: the closed-loop claims catch broken controllers.

``thm1.autonomy`` is falsified with the paper's gains (tau_f = 5 s), so the
faults are planted into a configuration for which it is not refuted: the same
controller with a faster filter, tau_f = 0.5 s (max |e| after T about 1e-5 m
over the ci domain). Each fault must turn the verdict to ``falsified``.
Likewise ``fig5.ftppc`` (falsified at 0.003 m with the paper's gains) is not
refuted with tau_f = 0.5 s and must turn falsified when the envelope's psi_inf
is tampered with. The designs are injected through the check functions'
``design`` argument; code faults are monkeypatched for one test only. Every
check runs under the ``ci`` budget whatever the active profile, so these
verdicts are deterministic.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import usv_verify.model.controller as controller_module
from usv_verify.claims import closed_loop as cl
from usv_verify.model.controller import PAPER_DESIGN, FtppcDesign
from usv_verify.model.filter import FilterParams, filter_derivatives
from usv_verify.model.plant import earth_to_body
from usv_verify.profiles import get_budget
from usv_verify.sim.simulator import Mode, SimOptions, Status, simulate
from usv_verify.verdicts import Verdict

CI = get_budget("ci")
FAST_FILTER = replace(PAPER_DESIGN, filt=FilterParams(tau_f=0.5), name="FTPPC, tau_f = 0.5 s")


# -- the check's own machinery -----------------------------------------------------------------


@pytest.mark.parametrize("design", [PAPER_DESIGN, FAST_FILTER, cl.PPC_DESIGN, cl.NO_PPC_DESIGN],
                         ids=["ftppc", "ftppc-fast-filter", "classic-ppc", "no-ppc"])
def test_designs_survive_the_witness_json(design):
    doc = json.loads(json.dumps(cl.design_to_json(design)))
    assert cl.design_from_json(doc) == design


def test_remark6_filter_agrees_with_the_simulator_at_engagement():
    draw = {"seed": 7, **{k: 1.0 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}
    eta0, V0, ref = cl._candidates(np.random.default_rng(3), 64, draw)
    ok_eta, ok_V = cl.remark6_rows(PAPER_DESIGN, eta0, V0, ref)
    ok = ok_eta & ok_V
    assert 0 < ok.sum() < ok.size  # the full-scale domain has both kinds of rows
    res = simulate(cl._thm1_problem(PAPER_DESIGN, eta0, V0, ref), Mode.AUTO,
                   SimOptions(t_final=0.01, keep_series=False))
    failed = np.array([s is Status.PRECONDITION_FAILED for s in res.status])
    np.testing.assert_array_equal(failed, ~ok)


def test_redrawn_batches_satisfy_remark6_and_count_the_rejections():
    draw = {"seed": 11, **{k: 1.0 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}
    sc = cl.thm1_scenarios(draw, 32, PAPER_DESIGN)
    assert sc.batch == 32
    assert sc.n_rejected_V > 0  # the full-scale domain needs redraws (the velocity level binds)
    assert sc.n_candidates - sc.n_rejected_eta - sc.n_rejected_V >= 32
    ok_eta, ok_V = cl.remark6_rows(PAPER_DESIGN, sc.eta0, sc.V0, sc.reference)
    assert ok_eta.all() and ok_V.all()


# -- thm1.autonomy ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_thm1_is_not_refuted_with_a_fast_filter():
    r = cl.thm1_autonomy(CI, FAST_FILTER, refine=False)
    assert r.verdict is Verdict.NOT_REFUTED, r.summary
    assert r.evidence["n_scenarios"] == CI.sim_batch * CI.sim_batches
    assert r.evidence["max_err_after_T_passing"]["max"] < 1e-4  # measured 1.5e-5 m


def _filter_with_flipped_omega_sign(omega, kappa_hat, params):
    alpha_c_dot, kappa_dot = filter_derivatives(omega, kappa_hat, params)
    return alpha_c_dot + 2.0 * (1.0 / params.tau_f + 0.5) * omega, kappa_dot  # +(1/tau + 1/2) omega


def _alpha_with_flipped_vz_sign(eta, eta_d_dot, z6, bt, common):
    return earth_to_body(eta[..., 2], eta_d_dot + common[:, :3] + bt.v[:, :3] * z6[:, :3])  # +v z


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["filter-omega-sign", "virtual-control-vz-sign"])
def test_thm1_catches_a_planted_fault(numpy_engine, fault, monkeypatch):
    if fault == "filter-omega-sign":
        monkeypatch.setattr(controller_module, "filter_derivatives", _filter_with_flipped_omega_sign)
    else:
        monkeypatch.setattr(FtppcDesign, "_alpha", staticmethod(_alpha_with_flipped_vz_sign))
    r = cl.thm1_autonomy(CI, FAST_FILTER, refine=False)
    assert r.verdict is Verdict.FALSIFIED, r.summary
    w = r.witness
    assert w["status"] == Status.BARRIER_BREACHED.value
    assert set(w["input"]) >= {"eta0", "V0", "reference", "design", "t_final", "dt"}
    replayed = cl.replay_thm1(json.loads(json.dumps(w)))  # the fault is still planted
    assert replayed.verdict is Verdict.FALSIFIED and replayed.evidence["message"] == w["message"]


# -- fig5.ftppc --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_fig5_ftppc_is_not_refuted_with_a_fast_filter():
    r = cl.fig5_ftppc(CI, FAST_FILTER)
    assert r.verdict is Verdict.NOT_REFUTED, r.summary
    worst = max(p["max_pos_after_T"] for p in r.evidence["per_scenario"].values())
    assert worst < 1e-4  # measured 5.1e-5 m (paper-fig4-pa4)


@pytest.mark.slow
def test_fig5_ftppc_catches_a_tampered_psi_inf():
    env = replace(FAST_FILTER.env_eta, psi_inf=1e-4)  # 200 times narrower than the design's 0.02
    tampered = replace(FAST_FILTER, env_eta=env, env_V=env)
    r = cl.fig5_ftppc(CI, tampered)
    assert r.verdict is Verdict.FALSIFIED, r.summary
    assert r.witness["measured"]["status"] == Status.BARRIER_BREACHED.value
    assert cl.design_from_json(r.witness["input"]["designs"]["FTPPC"]).env_eta.psi_inf == 1e-4
