"""The compiled continuous-time loop of Theorem 1 (``simulate_continuous(..., integrator="compiled")``)
against the ``solve_ivp`` reference: agreement inside and at a breach, the barrier event located to
its tolerance, the choice of integrator, and planted faults in both paths.

Stated tolerances (the kernel is scipy's DOP853 step for step, so the two differ by rounding only,
amplified where the loop is stiff): on a run of a few seconds the maxima agree to 1e-8 relative, a
barrier event's time to 1e-7 s (measured 1.1e-9 s: near the barrier the step sequences part, nfev 3281
against 3188); over the claim's 15 s cases, where the explicit solver runs at its stability
limit and rounding changes the step sequence (nfev differs by ~2 %), to 1e-3 relative (measured
2.7e-4 on the worst of the four; solve_ivp's own error against rtol 1e-11 there is 4e-4).
"""

import dataclasses

import numpy as np
import pytest

from usv_verify.claims.closed_loop import PAPER_DESIGN, _thm1_problem, thm1_scenarios
from usv_verify.errors import InvalidParameter
from usv_verify.model.controller import FtppcDesign
from usv_verify.model.performance import FixedTimeEnvelope
from usv_verify.sim import continuous as C
from usv_verify.sim.compiled_holds import preferred_integrator
from usv_verify.sim.continuous import ClosedLoop, simulate_continuous
from usv_verify.sim.types import Status

pytest.importorskip("numba")

NOMINAL = {"seed": 0, **{k: 0.1 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}
EDGE = {"seed": 7, **{k: 1.0 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}
RTOL, ATOL = 1e-8, 1e-10  # the claim's


def _problem(draw, design=PAPER_DESIGN):
    sc = thm1_scenarios(draw, 1, design)
    return _thm1_problem(design, sc.eta0, sc.V0, sc.reference)


def _fast_funnel():
    env = PAPER_DESIGN.env_eta
    fast = FixedTimeEnvelope(psi0=env.psi0, psi_inf=1e-4, lam=20 * env.lam, p=env.p, d=env.d)
    return dataclasses.replace(PAPER_DESIGN, env_eta=fast)


def _both(problem, t_final, **kw):
    a = simulate_continuous(problem, t_final=t_final, rtol=RTOL, atol=ATOL, integrator="compiled", **kw)
    b = simulate_continuous(problem, t_final=t_final, rtol=RTOL, atol=ATOL, integrator="solve_ivp", **kw)
    assert (a.integrator, b.integrator) == ("compiled", "solve_ivp")
    return a, b


def _close(a, b, rel):
    return abs(a - b) <= rel * max(abs(a), abs(b))


def test_compiled_agrees_with_solve_ivp_on_a_run_that_stays_inside():
    a, b = _both(_problem(EDGE), 1.5)
    assert a.status is b.status is Status.OK
    assert a.message == b.message and a.t_stop == b.t_stop == 1.5
    assert _close(a.max_abs_z_eta, b.max_abs_z_eta, 1e-8) and _close(a.max_abs_z_V, b.max_abs_z_V, 1e-8)
    assert abs(a.nfev - b.nfev) <= 0.02 * b.nfev
    assert a.n_invalid_rhs == b.n_invalid_rhs == 0


def test_compiled_agrees_with_solve_ivp_on_a_run_that_breaches():
    a, b = _both(_problem(NOMINAL, _fast_funnel()), 1.0)
    assert a.status is b.status is Status.BARRIER_BREACHED
    assert a.message == b.message, (a.message, b.message)
    assert abs(a.t_stop - b.t_stop) < 1e-7  # measured 1.1e-9 s (the step sequences part near the barrier)
    assert _close(a.max_abs_z_eta, b.max_abs_z_eta, 1e-8) and _close(a.max_abs_z_V, b.max_abs_z_V, 1e-8)
    assert abs(a.nfev - b.nfev) <= 0.05 * b.nfev


def test_the_barrier_event_is_located_to_its_tolerance():
    """At the stop point the barrier variable is (1 - barrier_tol) k: the event function (numpy, the
    solve_ivp path's) is zero there to the root's tolerance, and positive a little earlier."""
    tol = 1e-4
    problem = _problem(NOMINAL, _fast_funnel())
    loop = ClosedLoop(problem)
    run = C._run_compiled(problem, loop, 1.0, loop.design.settling_time, RTOL, ATOL, tol, 400_000)
    assert run.code == C._EVENT and 0.0 < run.t_end < 1.0
    out = loop.output(run.t_end, run.y_end)
    assert out.valid[0]
    z = max(float(np.max(np.abs(out.z_eta[0]))) / loop.k_eta, float(np.max(np.abs(out.z_V[0]))) / loop.k_V)
    assert abs(z - (1.0 - tol)) < 1e-9, z
    r = simulate_continuous(problem, t_final=1.0, rtol=RTOL, atol=ATOL, integrator="compiled")
    assert r.max_z_over_k == pytest.approx(1.0 - tol, abs=1e-9)
    # the metric maxima are read up to the event and no further: an earlier stop gives smaller maxima
    early = simulate_continuous(problem, t_final=0.9 * run.t_end, rtol=RTOL, atol=ATOL, integrator="compiled")
    assert early.ok and early.max_z_over_k < 1.0 - tol


def test_the_evaluation_cap_ends_both_the_same_way():
    a, b = _both(_problem(NOMINAL), 0.5, max_nfev=20)
    assert a.status is b.status is Status.SOLVER_FAILED
    assert a.message == b.message and a.nfev == b.nfev == 20
    assert np.isnan(a.t_stop) and np.isnan(b.t_stop)


def test_the_integrator_is_chosen_as_documented():
    problem = _problem(NOMINAL)
    assert C.choose_continuous_integrator(problem)[0] == "compiled"
    assert C.choose_continuous_integrator(problem, "RK45")[0] == "solve_ivp"
    with pytest.raises(InvalidParameter):
        C.choose_continuous_integrator(problem, "RK45", "compiled")
    with preferred_integrator("solve_ivp"):
        assert simulate_continuous(problem, t_final=0.05).integrator == "solve_ivp"
    assert simulate_continuous(problem, t_final=0.05).integrator == "compiled"
    assert simulate_continuous(problem, t_final=0.05, method="RK45").integrator == "solve_ivp"


@dataclasses.dataclass(frozen=True, kw_only=True)
class _WrongSign(FtppcDesign):
    """A planted fault: the control law's tau with the wrong sign (a subclass: the kernel does not know it)."""

    def output(self, *args, **kw):
        out = super().output(*args, **kw)
        return dataclasses.replace(out, tau=-out.tau)


def test_a_planted_wrong_sign_goes_to_solve_ivp_and_is_caught():
    planted = _WrongSign(**{f.name: getattr(PAPER_DESIGN, f.name) for f in dataclasses.fields(FtppcDesign)
                           if f.init})
    problem = _problem(NOMINAL, planted)
    which, why = C.choose_continuous_integrator(problem)
    assert which == "solve_ivp" and "_WrongSign" in why
    with pytest.raises(InvalidParameter):
        simulate_continuous(problem, t_final=0.5, integrator="compiled")
    clean = simulate_continuous(_problem(NOMINAL), t_final=1.0, rtol=RTOL, atol=ATOL)
    bad = simulate_continuous(problem, t_final=1.0, rtol=RTOL, atol=ATOL)
    assert clean.ok and clean.integrator == "compiled"
    assert bad.integrator == "solve_ivp" and bad.status is Status.BARRIER_BREACHED, bad.message


def test_a_fault_planted_in_the_compiled_parameters_breaks_the_agreement(monkeypatch):
    """The agreement checks above have teeth: the plant's damping with the wrong sign in the kernel's
    parameters only (solve_ivp untouched) moves the compiled run far outside the stated tolerance."""
    problem = _problem(EDGE)
    good = C._L.loop_params

    def planted(*args, **kw):
        H = good(*args, **kw)
        PD = -H.PD
        PD.setflags(write=H.PD.flags.writeable)  # the same array type: no new compilation
        return H._replace(PD=PD)

    ref = simulate_continuous(problem, t_final=1.5, rtol=RTOL, atol=ATOL, integrator="solve_ivp")
    monkeypatch.setattr(C._L, "loop_params", planted)
    bad = simulate_continuous(problem, t_final=1.5, rtol=RTOL, atol=ATOL, integrator="compiled")
    assert bad.status is not ref.status or not _close(bad.max_abs_z_eta, ref.max_abs_z_eta, 1e-3), (bad, ref)


@pytest.mark.slow
def test_the_claims_first_case_agrees_over_15_s():
    """The first sampled breach the claim integrates (standard budget), 15 s: same ending, maxima to 1e-3."""
    from usv_verify.claims import continuous_claims as CC
    from usv_verify.claims.closed_loop import DT, THM1_T_FINAL
    from usv_verify.profiles import get_budget

    _, cases = CC._sampled_breaches(get_budget("standard"), PAPER_DESIGN, THM1_T_FINAL, DT)
    *_, problem = CC._problem_of(cases[1]["input"])
    a, b = _both(problem, THM1_T_FINAL)
    assert a.status is b.status is Status.OK and a.message == b.message
    assert _close(a.max_z_over_k, b.max_z_over_k, 1e-3), (a.max_z_over_k, b.max_z_over_k)
    assert _close(a.max_abs_error_after_T, b.max_abs_error_after_T, 1e-3)
    assert abs(a.nfev - b.nfev) <= 0.05 * b.nfev
