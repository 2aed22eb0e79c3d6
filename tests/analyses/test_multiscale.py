"""The multiscale search (usv_verify/analyses/multiscale.py): exact lifting between resolutions, the exact
budget and its cap after the first counterexample, determinism, the design sample, and planted faults it
must find (and a design it must not falsify)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from usv_verify.analyses.adversaries import PiecewiseFamily
from usv_verify.analyses.multiscale import _reward, arm_label, default_arms, lift, search
from usv_verify.errors import InvalidParameter
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.verdicts import clopper_pearson_interval

SC = get_scenario("paper-fig3-pa1")
H = 8.0  # short trajectories: the tests are about the search, not about the paper's sets


def _levers(fam, x, times):
    cases = fam.decode(SC, np.asarray(x)[None])
    return np.stack([cases.joystick.evaluate(float(t))[0] for t in times])


@pytest.mark.parametrize("coarse, fine", [(3, 6), (3, 12), (6, 48), (5, 10)])
def test_a_coarse_point_lifts_to_the_same_joystick_and_initial_state(coarse, fine):
    c, f = PiecewiseFamily(horizon=H, n_segments=coarse), PiecewiseFamily(horizon=H, n_segments=fine)
    x = np.random.default_rng(coarse * fine).uniform(-1, 1, c.dimension)
    y = lift(x, c, f)
    times = np.linspace(0.0, H - 1e-6, 397)
    np.testing.assert_array_equal(_levers(c, x, times), _levers(f, y, times))
    np.testing.assert_array_equal(c.decode(SC, x[None]).eta0, f.decode(SC, y[None]).eta0)


def test_lifting_across_horizons_is_refused():
    with pytest.raises(InvalidParameter, match="horizon"):
        lift(np.zeros(15), PiecewiseFamily(horizon=H, n_segments=3), PiecewiseFamily(horizon=2 * H, n_segments=6))


def test_the_arms_cover_every_time_scale():
    labels = [arm_label(f) for f in default_arms(H)]
    assert labels == ["policy", "pulse", "step", "piecewise/3", "piecewise/6", "piecewise/12", "piecewise/24",
                      "piecewise/48", "pulse-train"]


def _weak_switch(sc):
    """Planted fault: switch thresholds a tenth of the paper's (the autonomy is called far too late)."""
    return dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * 0.1,
                                                              b2=sc.switch.b2 * 0.1))


def test_a_planted_weak_switch_is_found_and_the_budget_is_capped_after_it():
    rep = search(SC, Variant(name="weak", patch=_weak_switch), budget=400, seed=3, horizon=H, deep_share=0.1)
    assert rep.falsified and rep.first.robustness < 0
    assert rep.deepest.robustness <= rep.first.robustness
    assert rep.n_simulations <= min(400, rep.first.simulation + math.ceil(0.1 * 400))
    assert rep.deep_simulations == rep.n_simulations - rep.first.simulation
    assert rep.stop_reason.value == "counterexample-found"
    assert sum(a.simulations for a in rep.arms) == rep.n_simulations


def test_deep_share_zero_stops_at_the_first_counterexample():
    rep = search(SC, Variant(name="weak", patch=_weak_switch), budget=400, seed=3, horizon=H, deep_share=0.0)
    assert rep.falsified and rep.n_simulations == rep.first.simulation and rep.deep_simulations == 0


def test_without_a_fault_on_a_wide_set_nothing_exits_and_the_budget_is_spent_exactly():
    P = SC.polytope
    wide = dataclasses.replace(SC, polytope=dataclasses.replace(P, T=P.T - 50.0 * P.row_norms))
    rep = search(wide, budget=150, seed=1, horizon=H)
    assert not rep.falsified and rep.first is None and rep.deepest.robustness > 0
    assert rep.n_simulations == 150 and rep.stop_reason.value == "budget-spent"
    assert rep.design.n > 0 and rep.design.exits == 0
    lo, hi = rep.design.interval()
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / rep.design.n))


def test_the_search_is_a_function_of_its_seed():
    a = search(SC, budget=60, seed=11, horizon=H).to_json()
    b = search(SC, budget=60, seed=11, horizon=H).to_json()
    c = search(SC, budget=60, seed=12, horizon=H).to_json()
    for d in (a, b, c):
        d.pop("seconds")
    assert a == b and a != c


@pytest.mark.parametrize("kw, match", [({"budget": 0}, "budget"), ({"budget": 2.5}, "budget"),
                                       ({"design_share": 1.0}, "design_share"), ({"deep_share": -0.1}, "deep_share"),
                                       ({"arms": ()}, "arms")])
def test_bad_arguments_are_refused_by_name(kw, match):
    args = {"budget": 10, "seed": 1, "horizon": H, **kw}
    with pytest.raises(InvalidParameter, match=match):
        search(SC, **args)


def test_an_arm_on_another_horizon_is_refused():
    with pytest.raises(InvalidParameter, match="arms"):
        search(SC, budget=10, seed=1, horizon=H, arms=default_arms(2 * H))


def test_the_reward_is_progress():
    assert _reward(math.inf, 0.5, math.inf) == 1.0  # a first finite value, and the campaign's best
    assert _reward(0.1, 0.1, 0.0) == 0.0  # no progress
    assert _reward(0.1, 0.05, 0.0) == pytest.approx(0.25)  # half the arm's value, not the campaign's best
    assert _reward(0.1, -0.01, 0.0) == 1.0


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (1, 1000)])
def test_the_clopper_pearson_interval(k, n):
    from scipy.stats import binom
    lo, hi = clopper_pearson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    if k < n:  # the defining tail equations, each tail 2.5 %
        assert binom.cdf(k, n, hi) == pytest.approx(0.025, rel=1e-6)
    if k > 0:
        assert binom.sf(k - 1, n, lo) == pytest.approx(0.025, rel=1e-6)
