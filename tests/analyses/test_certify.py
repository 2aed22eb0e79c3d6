"""Certified trajectories (usv_verify.analyses.certify): the enclosure holds the float run, decides
a planted exit and a clearly-inside run, and a planted wrong enclosure is caught."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flint import arb, ctx

from usv_verify.analyses.certify.arb_plant import _Plant, _taylor
from usv_verify.analyses.certify.run import certify_case, certify_witness, float_containment
from usv_verify.analyses.intervals import Dual, atan_over, tan_over
from usv_verify.model.plant import derivatives
from usv_verify.scenarios import get_scenario
from _marks import slow

SC = get_scenario("paper-fig3-pa1")


@pytest.fixture(scope="module")
def shared_run():
    """The paper's P_a1 case, shared mode, through its first hand-overs (10.93 s, 11.3 s)."""
    return certify_case(SC, mode="shared", horizon=11.5)


def test_plant_derivative_ball_contains_float():
    P = _Plant(SC.plant)
    rng = np.random.default_rng(3)
    for _ in range(20):
        eta, V, u = rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3)
        fe, fv = derivatives(eta, V, u, SC.plant)
        x = [arb(float(a), 1e-12) for a in list(eta) + list(V)]
        f = P.rhs(x, [arb(float(a)) for a in u], [arb(0)] * 3)
        for j, fl in enumerate(list(fe) + list(fv)):
            assert f[j].contains(arb(float(fl))), (j, f[j], fl)
        # the first Taylor coefficient is the derivative
        X = _taylor(P, x, [arb(float(a)) for a in u], None, 1)
        for j in range(6):
            assert X[j][1].overlaps(f[j])


def test_removable_singularities_enclose_their_limits():
    for v in (arb(0, 1e-3), arb(0.2, 1e-9), arb(0.7, 1e-9)):
        d = tan_over(Dual.variable(v, 0, 1))
        mid = float(v.mid())
        exact = math.tan(mid) / mid if mid else 1.0
        assert d.v.contains(arb(exact)) or abs(float(d.v.mid()) - exact) < 1e-14
        z = atan_over(Dual.variable(v, 0, 1))
        exact = math.atan(mid) / mid if mid else 1.0
        assert abs(float(z.v.mid()) - exact) <= float(z.v.rad()) + 1e-14


def _hi_margins(X):
    """Upper ends of the face margins of a sample's position balls (the enclosure's own formula)."""
    S = [[arb(float(x)) for x in row] for row in SC.polytope.S]
    T = [arb(float(x)) for x in SC.polytope.T]
    return [float((-(S[j][0] * X[0] + S[j][1] * X[1] + S[j][2] * X[2] + T[j])
                   / sum((x * x for x in S[j]), arb(0)).sqrt()).upper()) for j in range(len(T))]


@pytest.mark.slow
def test_planted_exit_is_certified():
    r = certify_case(SC, mode="human", horizon=12.0)
    assert r.status == "exit certified" and r.certified
    assert r.min_margin_upper < 0 and r.min_margin_lower <= r.min_margin_upper
    assert math.isfinite(r.enclosure_width_max) and r.enclosure_width_max < 1e-6
    # until_exit (the claims' certification) stops at the first sample where the exit is proved: the same
    # enclosure up to there (a prefix of the full run's samples), the barrier question left open
    e = certify_case(SC, mode="human", horizon=12.0, until_exit=True)
    assert e.status == "exit certified" and e.certified and e.min_margin_upper < 0
    assert e.t_reached < r.t_reached and "first proved exit" in e.message and e.barrier_holds is None
    assert [t for t, _ in e.samples] == [t for t, _ in r.samples[:len(e.samples)]]
    assert e.min_margin_upper >= r.min_margin_upper  # the full run can only deepen the margin
    prev = [t for t, X in r.samples if t < e.t_reached]
    assert prev and all(min(_hi_margins(X)) >= 0 for _, X in r.samples[:len(prev)])  # not proved before


@pytest.mark.slow
def test_inside_short_run_is_certified():
    r = certify_case(SC, mode="shared", horizon=2.0)
    assert r.status == "inside certified" and r.certified
    assert 0 < r.min_margin_lower <= r.min_margin_upper
    assert r.undecided_switch_decisions["count"] == 0
    js = r.to_json()
    assert "samples" not in js and js["enclosure_width_max"] == r.enclosure_width_max


@pytest.mark.slow
def test_enclosure_contains_float_trajectory_through_handovers(shared_run):
    r = shared_run
    assert r.t_reached == pytest.approx(11.5) and len(r.handovers) >= 4
    assert r.status == "inside certified"
    assert r.barrier_max_upper is not None and r.barrier_max_upper < 1
    assert math.isfinite(r.enclosure_width_max) and 0 < r.enclosure_width_max < 1e-6
    assert all(math.isfinite(w) for _, w in r.width_trace)
    # at the scenario's dt the float run's own RK4 truncation error (up to 1e-12 on P_a2) exceeds
    # the enclosure's radius: compare with the plant step divided by 4 (controller period kept),
    # which shrinks that error by 256, and allow the float run's rounding (1e-16 relative)
    chk = float_containment(r, SC, refine=4, slack=1e-15)
    assert chk["checked"] == len(r.samples) and chk["violations"] == []


@pytest.mark.slow
def test_wrong_enclosure_is_caught(shared_run):
    r = shared_run
    from usv_verify.sim.simulator import SimOptions, simulate
    res = simulate(SC.problem(), "shared", SimOptions(t_final=r.horizon, dt=r.dt, engine="numpy"))
    # the sample and component where the float state is furthest from the ball's centre
    best = None
    for i, (t, X) in enumerate(r.samples):
        k = int(np.argmin(np.abs(res.series.t - t)))
        fl = list(res.series.eta[k, 0]) + list(res.series.V[k, 0])
        for j in range(6):
            d = abs(float(fl[j]) - float(X[j].mid()))
            if best is None or d > best[0]:
                best = (d, i, j)
    d, i, j = best
    assert d > 0
    t, X = r.samples[i]
    shrunk = list(X)
    shrunk[j] = arb(X[j].mid(), d / 10)  # planted: the ball shrunk below the float's distance
    planted = r.samples[:i] + [(t, shrunk)] + r.samples[i + 1:]
    chk = float_containment(r, SC, samples=planted)
    assert any(v[0] == t and v[1] == j for v in chk["violations"])


@slow
def test_autonomy_mode_certifies_the_barrier():
    r = certify_case(SC, mode="auto", horizon=1.0)
    assert r.certified and r.barrier_max_upper < 1
    chk = float_containment(r, SC, refine=4, slack=1e-15)
    assert chk["violations"] == []


@slow
def test_witness_replay():
    from usv_verify.analyses.adversaries import PiecewiseFamily
    fam = PiecewiseFamily(horizon=3.0, n_segments=3)
    x = np.array([1, 0, 0, 0, 1, 0, -1, 0, 0.5, 0, 0, 0, 0, 0, 0], dtype=float)  # three levers, start at eta_d(0)
    w = {"claim_id": "thm3.invariance.human-only/P_a1", "scenario": SC.name,
         "variant": {"name": "human-only", "mode": "human", "clock": "restart", "blend": "consistent",
                     "dt": 0.0025, "control_every": 1},
         "case": fam.decode(SC, x[None]).row(0)}
    r = certify_witness(w)
    assert r.certified and r.t_reached == pytest.approx(3.0)
    assert r.scenario.endswith("human-only/P_a1")


def test_precision_is_restored():
    before = ctx.prec
    certify_case(SC, mode="human", horizon=0.05, prec=96)
    assert ctx.prec == before


@slow
def test_policy_joystick_in_arb():
    from usv_verify.model.human import Joystick
    js = Joystick(kind="policy", policy=np.array([0.5, 1.0, 0.1, 1.0, 0.5, 0.2, 0.5]))
    r = certify_case(SC, mode="shared", horizon=2.0, joystick=js)
    assert r.certified and r.status == "inside certified"
    chk = float_containment(r, SC, joystick=js, refine=4, slack=1e-15)
    assert chk["checked"] == len(r.samples) and chk["violations"] == []


@slow
def test_two_precisions_enclose_the_same_trajectory():
    """Both enclosures hold the exact trajectory: they must overlap at every sample, and the
    128-bit one is the tighter."""
    lo = certify_case(SC, mode="auto", horizon=0.5, prec=53)
    hi = certify_case(SC, mode="auto", horizon=0.5, prec=128, order=8)
    assert len(lo.samples) == len(hi.samples)
    for (t, a), (_, b) in zip(lo.samples, hi.samples):
        assert all(x.overlaps(y) for x, y in zip(a, b)), t
    assert hi.enclosure_width_max < lo.enclosure_width_max


def test_straddling_switch_row_is_undecided():
    """A row of eq. 20 whose ball straddles the dangerous threshold cannot be decided; the same row
    away from it is."""
    from usv_verify.analyses.certify.enclosure import _Loop
    from usv_verify.analyses.intervals import Undecided
    from usv_verify.model.human import Joystick
    from usv_verify.sim.types import ClockMode, Mode
    from usv_verify.model.shared import BlendLaw
    loop = _Loop(SC, Mode.SHARED, ClockMode.RESTART, BlendLaw.CONSISTENT, 0.0025, 1, 1.0, SC.eta0, SC.V0,
                 Joystick(kind="constant", level=[0.0, 0.0, 0.0]), 6)
    # row 0 of P_a1 is x + 1 <= 0: x_row = -0.1 is inside the band (b1 = 0.3), g_b1(-0.1) = 5/3
    eta = [arb(-1.1, 1e-9), arb(-1.0), arb(0)]
    g1 = 1 / (arb(-0.1) + 0.3) - 1 / arb(0.3)
    with pytest.raises(Undecided):
        loop.switch(0.0, eta + [arb(g1.mid(), 1e-6), arb(0), arb(0)])
    k = loop.switch(0.0, eta + [g1 + 0.01, arb(0), arb(0)])  # certainly dangerous
    assert min(k) == 0.0
    k = loop.switch(0.0, eta + [g1 - 0.01, arb(0), arb(0)])  # certainly not dangerous
    assert min(k) == 1.0


def test_autonomy_barrier_question():
    r = certify_case(SC, mode="auto", horizon=0.5)
    assert r.barrier_holds is True and r.barrier_max_upper < 1
    h = certify_case(SC, mode="human", horizon=0.5)
    assert h.barrier_holds is None and h.barrier_max_upper is None
