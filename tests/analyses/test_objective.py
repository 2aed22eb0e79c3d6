"""The falsifier's objective (usv_verify.analyses.objective): robustness of a batch of points, the repair
and penalty of inadmissible points, the switch's stress, and the replay of a case the search found."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from usv_verify.analyses.adversaries import PiecewiseFamily, PolicyFamily, PulseFamily, StepFamily, policy_available
from usv_verify.analyses.multiscale import search
from usv_verify.analyses.objective import PENALTY, Objective, StopReason, extremal_points, replay_case, robustness
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import get_scenario
from _marks import slow

H = 3.0  # s: short runs


@pytest.fixture(scope="module")
def pa1():
    return get_scenario("paper-fig3-pa1")


def thresholds(scale):
    def patch(sc):
        return dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * scale,
                                                                  b2=sc.switch.b2 * scale))
    return patch


#: a planted, easy fault: the switch thresholds cut to a fifth, the autonomy called far too late
EASY_FAULT = Variant(name="thresholds-x0.2", patch=thresholds(0.2))
FAMILIES = [PiecewiseFamily(horizon=H, n_segments=6), PulseFamily(horizon=H), StepFamily(horizon=H)]
FAMILIES += [PolicyFamily(horizon=H)] if policy_available() else []
IDS = [f.name for f in FAMILIES]


def test_a_broken_loop_is_clipped_below_every_small_exit():
    r = robustness([0.3, -0.01, -50.0, np.nan, 1e140], [False, False, True, True, True])
    assert r[0] == 0.3 and r[1] == -0.01
    assert list(r[2:]) == [-2.0, -2.0, -1.0]  # clipped to [-2, -1]; NaN counts as the deepest


def test_extremal_points_sit_on_the_bounds_with_the_stated_probability():
    u = extremal_points(np.random.default_rng(0), 4000, 5, p=0.9)
    on = np.isin(u, (-1.0, 1.0)).mean()
    assert abs(on - 0.9) < 0.02 and u.min() >= -1 and u.max() <= 1


@pytest.mark.parametrize("family", FAMILIES, ids=IDS)
def test_the_robustness_is_the_smallest_margin_of_each_run(pa1, family):
    ev = Objective(sc=pa1, family=family, variant=EASY_FAULT)(
        np.random.default_rng(4).uniform(-1, 1, (12, family.dimension)))
    assert ev.simulated.all()
    broken = np.array([s.value != "ok" for s in ev.status])
    assert np.array_equal(ev.robustness, robustness(ev.min_margin, broken))


@pytest.mark.parametrize("family", FAMILIES, ids=IDS)
def test_a_case_the_search_found_replays_to_its_robustness(pa1, family):
    r = search(pa1, EASY_FAULT, budget=48, seed=2, horizon=H, arms=[family], deep_share=0.0)
    run = r.deepest
    case = json.loads(json.dumps(run.case))
    ev = replay_case(pa1, EASY_FAULT, case)
    assert ev.robustness[0] == run.robustness


@slow
def test_unrepairable_points_are_penalised_not_simulated(pa1):
    # an initial domain whose every state lies outside R_s: nothing can be simulated
    fam = PiecewiseFamily(horizon=1.0, n_segments=2)
    far = dataclasses.replace(pa1, reference=dataclasses.replace(pa1.reference, c0=pa1.reference.c0 + 10.0))
    ev = Objective(sc=far, family=fam)(np.zeros((3, fam.dimension)))
    assert not ev.simulated.any() and np.all(ev.robustness == PENALTY)
    r = search(far, Variant(), budget=5, seed=0, horizon=1.0, arms=[fam], time_limit=5.0)
    assert r.n_simulations == 0 and r.n_unrepairable > 0
    assert r.stop_reason in (StopReason.EXHAUSTED, StopReason.TIME)


def test_stress_is_handovers_plus_autonomy_time(pa1):
    fam = PiecewiseFamily(horizon=H, n_segments=3)
    ob = Objective(sc=pa1, family=fam, variant=EASY_FAULT)
    push = np.concatenate([fam.face_seeds(pa1, 4), np.zeros(6)])  # full yaw at phi <= 1.57: the switch acts
    ev = ob(np.stack([push, np.zeros(fam.dimension)]))
    assert ev.stress[0] >= 1.0 and ev.stress[0] > ev.stress[1] >= 0.0


@pytest.mark.skipif(not policy_available(), reason="the 'policy' joystick kind is not in this build")
def test_the_policy_human_alone_finds_the_easy_fault(pa1):
    fam = PolicyFamily(horizon=6.0)
    assert fam.dimension == 13
    r = search(pa1, EASY_FAULT, budget=100, seed=0, horizon=6.0, arms=[fam], deep_share=0.0)
    assert r.first is not None and r.first.case["params"]["theta"] is not None
