"""The closed-loop adversary (``Joystick(kind="policy")``): its decoding, its reaction to the
switch and the set, and its reach into the simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_verify.errors import InvalidParameter
from usv_verify.model.human import POLICY_DIM, Joystick, policy_levers
from usv_verify.scenarios import get_scenario
from usv_verify.sim.simulator import SimOptions, simulate
from _marks import first_fast, slow

ETA = np.array([[0.0, 0.0, 0.3]])


def unit(**kw):
    """A policy row from decoded values (theta rad, a, c_r, g_back, tau_r s, m_b m, g_band)."""
    d = dict(theta=0.0, a=1.0, c_r=0.0, g_back=0.0, tau_r=1.0, m_b=0.0, g_band=1.0) | kw
    return np.array([[d["theta"] / math.pi, 2 * d["a"] - 1, d["c_r"], d["g_back"], d["tau_r"] - 1,
                      4 * d["m_b"] - 1, d["g_band"]]])


def lever(P, *, t=5.0, k_prev=1.0, last_switch=np.nan, margin=1.0, eta=ETA):
    return policy_levers(P, t, eta, np.array([k_prev]), np.array([last_switch]), np.array([margin]))[0]


def test_pushes_in_the_earth_frame_direction_whatever_the_heading():
    for phi in (-2.0, 0.0, 0.3, 1.4):
        eta = np.array([[0.0, 0.0, phi]])
        body = lever(unit(theta=0.7, a=1.0), eta=eta)
        c, s = math.cos(phi), math.sin(phi)
        earth = np.array([c * body[0] - s * body[1], s * body[0] + c * body[1]])
        np.testing.assert_allclose(earth, [math.cos(0.7), math.sin(0.7)], atol=1e-12)


def test_reaction_window_after_a_hand_back_only():
    P = unit(a=0.2, g_back=-1.0, tau_r=0.5)
    np.testing.assert_allclose(lever(P, t=5.0, last_switch=4.8), [-math.cos(-0.3), -math.sin(-0.3), 0.0])
    np.testing.assert_allclose(lever(P, t=5.0, last_switch=4.4), 0.2 * np.array([math.cos(-0.3), math.sin(-0.3), 0]))
    # while the autonomy holds (k = 0) the window is closed
    np.testing.assert_allclose(lever(P, t=5.0, k_prev=0.0, last_switch=4.9), lever(P, t=5.0))


def test_band_multiplier_inside_the_band_only():
    P = unit(m_b=0.3, g_band=-0.5)
    np.testing.assert_allclose(lever(P, margin=0.1), -0.5 * lever(P, margin=0.5))


def test_levers_are_clipped_and_parameters_validated():
    P = unit(c_r=1.0, g_back=1.0)
    assert np.all(np.abs(lever(P, last_switch=4.9)) <= 1.0)
    with pytest.raises(InvalidParameter, match="policy"):
        Joystick(kind="policy", policy=np.full(POLICY_DIM, 1.5))
    with pytest.raises(InvalidParameter, match="shape"):
        Joystick(kind="policy", policy=np.zeros(POLICY_DIM + 1))
    with pytest.raises(InvalidParameter, match="depends on the state"):
        Joystick(kind="policy", policy=np.zeros(POLICY_DIM)).evaluate(0.0)


@pytest.mark.parametrize("engine", first_fast(["compiled", "numpy"]))
def test_a_policy_reaches_the_simulation(engine):
    """Two policies that differ only in g_back (what the human does after a hand-back) give
    different trajectories in shared mode: the reaction is simulated, not ignored."""
    sc = get_scenario("paper-fig3-pa1")
    P = np.vstack([unit(theta=math.pi / 2, a=1.0, g_back=1.0, tau_r=2.0),
                   unit(theta=math.pi / 2, a=1.0, g_back=-1.0, tau_r=2.0)])
    prob = sc.problem(eta0=np.tile(sc.eta0, (2, 1)), V0=np.tile(sc.V0, (2, 1)),
                      joystick=Joystick(kind="policy", policy=P), names=("hold", "reverse"))
    r = simulate(prob, "shared", SimOptions(t_final=15.0, keep_series=False, engine=engine))
    assert r.summary.handovers[0] > 0
    assert r.summary.min_margin[0] != r.summary.min_margin[1]
    # human mode: the switch never hands back, so g_back cannot matter
    h = simulate(prob, "human", SimOptions(t_final=15.0, keep_series=False, engine=engine))
    assert h.summary.min_margin[0] == h.summary.min_margin[1]
