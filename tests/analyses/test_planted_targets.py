"""The benchmark's planted faults with memory (benchmarks/planted_faults.py, the last targets of
benchmarks/falsification.py): each one's intended counterexample really leaves P_a, and a coarse push at
the same face does not; a fault's memory lives for one simulation; ``Variant.faults`` reaches the loop.

One simulation of two rows per target, on the numpy engine (a fault replaces steps of its loop).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from usv_verify.analyses.adversaries import PolicyFamily, PulseTrainFamily, policy_available
from usv_verify.analyses.objective import Objective
from usv_verify.errors import InvalidParameter
from usv_verify.model.shared import blend
from usv_verify.scenarios.reading import Variant
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import Faults

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import falsification as F  # noqa: E402
import planted_faults as PF  # noqa: E402
from _marks import first_fast, slow

#: the benchmark's loop-fault targets (numpy engine, about 10 s): the slow set
pytestmark = pytest.mark.slow

FACE = 1  # P_a1's face x >= -2, 0.25 m from the reference's start
H = 10.0  # s: every intended exit happens before 9.1 s


@pytest.fixture(scope="module")
def pa1():
    return get_scenario("paper-fig3-pa1")


def _train(pa1, period_unit=None, duty_unit=None):
    """A pulse-train point pushing at FACE on every channel (the face seed: a constant push), or with the
    given period and duty coordinates; the initial state at the reference."""
    fam = PulseTrainFamily(horizon=H, init=F.SMALL_INIT)
    lev = fam.face_seeds(pa1, FACE).reshape(3, 4)
    if period_unit is not None:
        lev[:, 0], lev[:, 1] = period_unit, duty_unit
    return fam, np.concatenate([lev.ravel(), np.zeros(6)])


def _policy(pa1, g_band):
    """A policy point pushing at FACE, holding the push after a hand-back (g_back 1, tau_r 2 s), and
    multiplying the lever by ``g_band`` within 2 cm of the boundary (m_b = 0.25 (p + 1) = 0.02 m)."""
    fam = PolicyFamily(horizon=H, init=F.SMALL_INIT)
    s = pa1.polytope.S[FACE]
    return fam, np.array([math.atan2(s[1], s[0]) / math.pi, 1.0, 0.0, 1.0, 1.0, -0.92, g_band] + [0.0] * 6)


def _cases(pa1):
    """Per kept fault: its target, the intended counterexample and the coarse push (same family)."""
    by = {t.name: t for t in F.PLANTED}
    fine = _train(pa1, -1.0, 0.0)  # the shortest period (2 control periods), half on
    out = [(by["pa1-hold-off-retriggered"], fine, _train(pa1)),
           (by["pa1-tap-take-back"], fine, _train(pa1))]
    if policy_available():
        seed = PolicyFamily(horizon=H, init=F.SMALL_INIT)
        push = (seed, np.concatenate([seed.face_seeds(pa1, FACE), np.zeros(6)]))  # hold the push everywhere
        out += [(by["pa1-lever-frozen-in-auto"], _policy(pa1, -1.0), push),  # pull back near the boundary
                (by["pa1-grace-growing"], _policy(pa1, 0.0), push)]  # let go near the boundary
    return out


CASES = _cases(get_scenario("paper-fig3-pa1"))


@pytest.mark.parametrize("target, intended, coarse", first_fast(CASES), ids=[c[0].name for c in CASES])
def test_the_intended_counterexample_exits_and_a_push_does_not(pa1, target, intended, coarse):
    (fam, x), (_, y) = intended, coarse
    assert type(fam) is type(coarse[0])
    ev = Objective(sc=pa1, family=fam, variant=target.variant)(np.stack([x, y]))
    assert ev.simulated.all()
    assert ev.robustness[0] < 0, (target.name, ev.robustness, ev.messages)
    assert ev.robustness[1] > 0, (target.name, ev.robustness, ev.messages)
    assert all(st.value == "ok" for st in ev.status)


def test_the_unfaulted_loop_holds_the_intended_counterexamples(pa1):
    """Without the fault the same points stay inside: the exits are the fault's."""
    for target, (fam, x), _ in CASES[::2]:  # one train and one policy point
        ev = Objective(sc=pa1, family=fam, variant=Variant())(x[None])
        assert ev.robustness[0] > 0, target.name


@slow
def test_a_faults_memory_lives_for_one_simulation(pa1):
    """The same fault value gives the same result whatever ran before it (a run that ended early
    included): its memory starts afresh at each simulation's first control sample."""
    fault = PF.TakeoverHoldoff()
    fam, x = _train(pa1, -1.0, 0.0)
    short = PulseTrainFamily(horizon=0.5, init=F.SMALL_INIT)
    ob = Objective(sc=pa1, family=fam, variant=Variant(faults=fault.faults()))
    first = ob(x[None]).robustness[0]
    Objective(sc=pa1, family=short, variant=Variant(faults=fault.faults()))(np.zeros((3, short.dimension)))
    assert ob(x[None]).robustness[0] == first
    assert fault.t > 0.0  # the simulated time of the last sample was read off the plant steps


def test_variant_faults_are_validated_and_reach_the_loop(pa1):
    with pytest.raises(InvalidParameter, match="faults"):
        Variant(faults=lambda sc: sc)
    calls = []

    def counted(*args):
        calls.append(1)
        return blend(*args)

    var = Variant(name="counted", faults=Faults(blend=counted))
    assert var.options(0.1).faults is var.faults and Variant().options(0.1).faults is None
    _, x = _train(pa1)
    Objective(sc=pa1, family=PulseTrainFamily(horizon=0.1, init=F.SMALL_INIT), variant=var)(x[None])
    assert len(calls) == 41  # one per control sample, 0.1 s / 2.5 ms + 1: the Objective kept the faults



#: PSY-TaLiRo's first counterexample on all four loop faults (UniformRandom, 5 pchip points, seed 0, the
#: 1,139th simulation): an exit of the *unfaulted* loop, 4.5 um deep -- the background the control target
#: ``pa1-small-init-unfaulted`` measures
BACKGROUND_EXIT = [0.30055456668089775, -0.9390124247451952, 0.13869555310873838, -0.818205490874399,
                   -0.06844755835673744, -0.24526431648747082, 0.04029555995373513, 0.9951481993970666,
                   0.9588364130039946, -0.2082955241972786, 0.32430125068569127, 0.34889187780120334,
                   0.04108017731391467, -0.13849630979207816, 0.8450778925836515, 0.6565737999953272,
                   -0.47364598000331526, 0.15206589203826715, 0.9333043567115888, -0.03962702125641204,
                   -0.5275115637709542]


def test_the_control_target_is_the_faults_design_without_a_fault(pa1):
    """The unfaulted loop leaves P_a1 from the small domain too (this point, by a few micrometres): the
    control target is that design, so that a method's first hits on a fault can be read against it."""
    by = {t.name: t for t in F._targets()}
    ctrl = by["pa1-small-init-unfaulted"]
    assert ctrl.kind == "control" and ctrl.variant.faults is None
    for t in F.PLANTED:
        if t.variant.faults is not None:
            assert (t.scenario, t.horizon, t.init, t.variant.dt, t.variant.control_every) == \
                (ctrl.scenario, ctrl.horizon, ctrl.init, ctrl.variant.dt, ctrl.variant.control_every)
    fam = F.family_of("psy-taliro", 5, ctrl)
    rob = F.objective(ctrl, fam)(np.asarray(BACKGROUND_EXIT)[None]).robustness[0]
    assert -1e-4 < rob < 0
