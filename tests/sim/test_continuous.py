"""The continuous-time closed loop (usv_verify.sim.continuous) against the batched simulator."""

import dataclasses

import numpy as np
import pytest

from usv_verify.claims.closed_loop import PAPER_DESIGN, _thm1_problem, thm1_scenarios
from usv_verify.sim.continuous import BARRIER_BREACHED, OK, ClosedLoop, simulate_continuous
from usv_verify.errors import InvalidParameter
from usv_verify.model.performance import FixedTimeEnvelope
from usv_verify.sim.simulator import Mode, SimOptions, simulate
from _marks import slow

NOMINAL = {"seed": 0, **{k: 0.1 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}
EDGE = {"seed": 7, **{k: 1.0 for k in ("s_pos", "s_head", "s_vel", "s_speed", "s_amp", "s_freq")}}


def _problem(draw, design=PAPER_DESIGN, n=1):
    sc = thm1_scenarios(draw, n, design)
    return _thm1_problem(design, sc.eta0, sc.V0, sc.reference)


def _position_gap(problem, t_final, dt, t_grid, sol_eta):
    r = simulate(problem, Mode.AUTO, SimOptions(t_final=t_final, dt=dt, control_every=1, keep_series=True))
    eta = np.stack([np.interp(t_grid, r.series.t, r.series.eta[:, 0, j]) for j in range(2)])
    return float(np.max(np.hypot(*(eta - sol_eta))))


@slow
def test_agrees_with_batched_simulator_at_small_period():
    """At a 0.25 ms controller period the sampled loop is within 5e-4 m of the continuous one, O(h).

    Observed (edge-of-domain scenario, 3 s): 2.5 ms -> 2.4e-3 m, 0.25 ms -> 2.2e-4 m (ratio ~10.5).
    """
    from scipy.integrate import solve_ivp

    problem = _problem(EDGE)
    t_final = 3.0
    res = simulate_continuous(problem, t_final=t_final)
    assert res.status == OK and res.max_z_over_k < 1.0
    loop = ClosedLoop(problem)
    grid = np.linspace(0.0, t_final, 301)
    sol = solve_ivp(loop.rhs, (0.0, t_final), loop.y0, method="DOP853", rtol=1e-9, atol=1e-11, t_eval=grid)
    assert sol.status == 0 and loop.invalid == 0
    fine = _position_gap(problem, t_final, 0.00025, grid, sol.y[:2])
    coarse = _position_gap(problem, t_final, 0.0025, grid, sol.y[:2])
    assert fine < 5e-4, fine
    assert coarse > 3.0 * fine, (coarse, fine)  # first order in the period


def test_barrier_event_fires_on_a_fast_funnel():
    env = PAPER_DESIGN.env_eta
    fast = FixedTimeEnvelope(psi0=env.psi0, psi_inf=1e-4, lam=20 * env.lam, p=env.p, d=env.d)
    design = dataclasses.replace(PAPER_DESIGN, env_eta=fast)
    res = simulate_continuous(_problem(NOMINAL, design), t_final=1.0)
    assert res.status == BARRIER_BREACHED, res.message
    assert 0.0 < res.t_stop < 1.0
    assert res.max_z_over_k == pytest.approx(1.0, abs=2e-4)
    assert np.isfinite([res.max_abs_z_eta, res.max_abs_z_V]).all()


def test_bad_input_raises():
    with pytest.raises(InvalidParameter):
        simulate_continuous(_problem(NOMINAL, n=2), t_final=1.0)
    with pytest.raises(InvalidParameter):
        simulate_continuous(_problem(NOMINAL), t_final=1.0, mode="shared")
    with pytest.raises(InvalidParameter):
        simulate_continuous(_problem(NOMINAL), t_final=-1.0)


# -- the one closed loop (usv_verify/sim/closed_loop.py) --------------------------------------------
def test_the_state_vector_packs_and_unpacks_in_the_documented_order():
    from usv_verify.sim import closed_loop as cl

    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(4, 3)) for _ in range(4)] + [rng.normal(size=(4, 3, 3))]
    x = cl.pack(*parts)
    assert x.shape == (4, cl.N_STATE) and cl.N_STATE == cl.N_PLANT + cl.N_CONTROLLER == 21
    np.testing.assert_array_equal(x[:, 12:21], parts[4].reshape(4, 9))  # Mhat row-major, last
    for a, b in zip(cl.unpack(x), parts):
        np.testing.assert_array_equal(a, b)
    one = cl.pack(*(p[0] for p in parts))
    np.testing.assert_array_equal(one, x[0])
    np.testing.assert_array_equal(cl.pack_plant(parts[0], parts[1]), x[:, :cl.N_PLANT])


def test_every_continuous_path_uses_the_one_right_hand_side(monkeypatch):
    """A fault planted in ``closed_loop.plant_rhs`` reaches the continuous loop, the solve_ivp
    reference and the margins' linearization: none of them packs or integrates eq. 2 itself."""
    from usv_verify.analyses.margins.operating_point import _closed_loop_rhs
    from usv_verify.claims.margin_claims import settled_study
    from usv_verify.scenarios.shipped import get_scenario
    from usv_verify.sim import closed_loop as cl
    from usv_verify.sim.ivp_reference import simulate_reference

    problem = _problem(NOMINAL)
    sc = get_scenario("paper-fig3-pa1")
    opts = SimOptions(t_final=0.05, keep_series=False)
    point = settled_study(PAPER_DESIGN).point

    def evaluate():
        loop = ClosedLoop(problem)
        return (loop.rhs(0.1, loop.y0).copy(), simulate_reference(sc.problem(), "human", opts).eta[-1].copy(),
                _closed_loop_rhs(point, point.state[None], point.design, point.plant)[0][0].copy())

    clean = evaluate()
    good = cl.plant_rhs
    monkeypatch.setattr(cl, "plant_rhs", lambda x, tau, plant, d=None: 1.5 * good(x, tau, plant, d))
    faulty = evaluate()
    for name, a, b in zip(("continuous", "ivp_reference", "margins"), clean, faulty):
        assert not np.allclose(a, b, rtol=1e-9, atol=1e-12), f"{name} does not use closed_loop.plant_rhs"
