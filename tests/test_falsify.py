"""The falsification engine (usv_verify.analyses.adversaries, usv_verify.analyses.falsify).

Short horizons keep every test fast; the benchmark (benchmarks/falsification.py) measures efficiency.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from usv_verify.analyses.adversaries import (InitialDomain, PiecewiseFamily, PolicyFamily, PulseFamily, StepFamily,
                                             family_from_json, policy_available, repair)
from usv_verify.analyses.falsify import (METHODS, PENALTY, FalsificationReport, Objective, StopReason, falsify,
                                         replay_case)
from usv_verify.scenarios.reading import Variant
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.model.human import JoystickKind
from usv_verify.scenarios.shipped import get_scenario

H = 3.0  # s: short runs

needs_policy = pytest.mark.skipif("POLICY" not in JoystickKind.__members__,
                                  reason="the 'policy' joystick kind is not in this build yet")


@pytest.fixture(scope="module")
def pa1():
    return get_scenario("paper-fig3-pa1")


def _families():
    fams = [PiecewiseFamily(horizon=H, n_segments=6), PulseFamily(horizon=H), StepFamily(horizon=H)]
    if policy_available():
        fams.append(PolicyFamily(horizon=H))
    return fams


FAMILIES = _families()
IDS = [f.name for f in FAMILIES]


def thresholds(scale):
    def patch(sc):
        return dataclasses.replace(sc, switch=dataclasses.replace(sc.switch, b1=sc.switch.b1 * scale,
                                                                  b2=sc.switch.b2 * scale))
    return patch


#: a planted, easy fault: the switch thresholds cut to a fifth, the autonomy called far too late
EASY_FAULT = Variant(name="thresholds-x0.2", patch=thresholds(0.2))


@pytest.mark.parametrize("family", FAMILIES, ids=IDS)
def test_decode_ranges(pa1, family):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.5, 1.5, (50, family.dimension))  # outside the box too: clipped
    cases = family.decode(pa1, x)
    assert cases.x.min() >= -1 and cases.x.max() <= 1
    assert cases.batch == 50 and cases.joystick.batch == 50
    eta_d0, _ = pa1.reference.evaluate(0.0)
    assert np.all(np.abs(cases.eta0 - eta_d0[0]) <= np.asarray(family.init.init_offset) + 1e-12)
    assert np.all(np.abs(cases.V0) <= np.asarray(family.init.init_speed) + 1e-12)
    if cases.joystick.kind is JoystickKind.PIECEWISE:
        vals = cases.joystick.values
        assert vals.min() >= -1 and vals.max() <= 1
    params = cases.row(3)
    json.dumps(params)  # JSON-able
    assert params["family"]["kind"] == family.name and len(params["x"]) == family.dimension
    assert family.describe() and f"D = {family.dimension}" in family.describe()


def test_piecewise_dimension_and_params(pa1):
    fam = PiecewiseFamily(horizon=15.0)
    assert fam.n_segments == 40 and fam.dimension == 126
    x = np.linspace(-1, 1, fam.dimension)
    p = fam.params(x)
    assert np.allclose(np.ravel(p["levers"]), x[:120])
    assert np.allclose(p["delta"], x[120:123] * 0.1)


def test_pulse_decodes_onset_and_duration(pa1):
    fam = PulseFamily(horizon=10.0, resolution=0.5)
    x = np.zeros(fam.dimension)
    x[0], x[1], x[2:5] = -0.6, -0.8, [1.0, -0.5, 0.25]  # onset 2 s, duration 1 s
    js = fam.decode(pa1, x).joystick
    assert np.allclose(js.evaluate(1.9), 0.0)
    assert np.allclose(js.evaluate(2.1), [[1.0, -0.5, 0.25]])
    assert np.allclose(js.evaluate(3.1), 0.0)
    assert fam.params(x)["t_on"] == pytest.approx(2.0)


@pytest.mark.parametrize("make", [lambda: PiecewiseFamily(horizon=0.0), lambda: PiecewiseFamily(n_segments=0),
                                  lambda: PiecewiseFamily(n_segments=2.5), lambda: PulseFamily(resolution=-1.0),
                                  lambda: InitialDomain(init_offset=(-0.1, 0, 0))],
                         ids=["horizon0", "segments0", "segments-float", "resolution-negative", "negative-offset"])
def test_invalid_family(make):
    with pytest.raises(InvalidParameter):
        make()


def test_json_family_round_trip():
    for fam in FAMILIES:
        assert family_from_json(json.loads(json.dumps(fam.to_json()))) == fam
    with pytest.raises(UnknownName):
        family_from_json({"kind": "nope", "horizon": 1.0, "init_offset": [0, 0, 0], "init_speed": [0, 0, 0]})


def test_repair_maps_inadmissible_to_admissible(pa1):
    fam = PiecewiseFamily(horizon=H, n_segments=2, init=InitialDomain(init_offset=(2.0, 2.0, 2.0),
                                                                       init_speed=(0.5, 0.5, 0.5)))
    x = np.random.default_rng(1).uniform(-1, 1, (40, fam.dimension))
    assert not fam.admissible(pa1, x).all()  # the wide domain leaves P_a
    xr, ok = repair(fam, pa1, x)
    assert ok.all() and fam.admissible(pa1, xr).all()
    assert np.array_equal(xr[:, :6], x[:, :6])  # the levers are kept


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("budget", [1, 37])
def test_exact_budget_never_exceeded(pa1, method, budget):
    fam = PiecewiseFamily(horizon=1.0, n_segments=4)
    r = falsify(pa1, fam, Variant(), budget=budget, seed=3, methods=(method,), batch=16, stop_at_first=False,
                n_chains=4)
    assert r.n_simulations <= budget
    assert sum(r.phase_simulations.values()) == r.n_simulations
    if method != "annealing":  # scipy's annealers may end before their share
        assert r.n_simulations == budget and r.stop_reason is StopReason.BUDGET


def test_portfolio_spends_the_budget_exactly(pa1):
    r = falsify(pa1, PiecewiseFamily(horizon=1.0, n_segments=4), Variant(), budget=150, seed=0, batch=16,
                stop_at_first=False)
    assert r.n_simulations == 150 and r.stop_reason is StopReason.BUDGET
    assert {p.split("/")[0] for p in r.phase_simulations} <= {"face-seed", "initial-design", "cma-es", "local"}


def test_deterministic_by_seed(pa1):
    fam = PiecewiseFamily(horizon=1.0, n_segments=4)
    a, b, c = (falsify(pa1, fam, Variant(), budget=80, seed=s, batch=16, stop_at_first=False) for s in (5, 5, 6))
    assert a.best_robustness == b.best_robustness and a.best_case["x"] == b.best_case["x"]
    assert a.face_robustness == b.face_robustness
    assert c.best_case["x"] != a.best_case["x"]


def test_annealing_lockstep_is_deterministic(pa1):
    fam = PiecewiseFamily(horizon=1.0, n_segments=4)
    a, b = (falsify(pa1, fam, Variant(), budget=40, seed=2, methods=("annealing",), n_chains=4,
                    stop_at_first=False) for _ in range(2))
    assert a.best_case["x"] == b.best_case["x"] and a.n_simulations == b.n_simulations


def test_planted_easy_fault_is_found(pa1):
    r = falsify(pa1, PiecewiseFamily(horizon=6.0, n_segments=12), EASY_FAULT, budget=200, seed=0)
    assert r.falsified and r.stop_reason is StopReason.FOUND
    assert r.simulations_to_first is not None and r.simulations_to_first <= r.n_simulations <= 200
    assert r.found_by in r.phase_simulations and r.best_case["found_by"] == r.found_by
    assert r.best_case["robustness"] < 0


def test_unfaulted_control_is_not_found(pa1):
    r = falsify(pa1, PiecewiseFamily(horizon=6.0, n_segments=12), Variant(), budget=150, seed=0)
    assert not r.falsified and r.simulations_to_first is None
    assert r.stop_reason is StopReason.BUDGET and r.n_simulations == 150


def test_time_limit_stop_reason(pa1):
    r = falsify(pa1, PiecewiseFamily(horizon=1.0, n_segments=4), Variant(), budget=10_000, seed=0,
                methods=("uniform",), batch=8, time_limit=0.0)
    assert r.stop_reason is StopReason.TIME and r.n_simulations == 0


@pytest.mark.parametrize("family", FAMILIES, ids=IDS)
def test_face_robustness_min_equals_overall(pa1, family):
    ob = Objective(sc=pa1, family=family, variant=EASY_FAULT)
    ev = ob(np.random.default_rng(4).uniform(-1, 1, (24, family.dimension)))
    assert ev.simulated.all()
    assert np.array_equal(ev.faces.min(axis=1), ev.robustness)
    # each face value is at least the sampled minimum of the exact overall margin
    assert np.all(ev.faces >= ev.robustness[:, None])


def test_report_faces_agree_with_best(pa1):
    r = falsify(pa1, PiecewiseFamily(horizon=2.0, n_segments=4), Variant(), budget=64, seed=1, stop_at_first=False)
    assert min(r.face_robustness) == pytest.approx(r.best_robustness, abs=0.0)
    assert len(r.face_names) == pa1.polytope.m


@pytest.mark.parametrize("family", FAMILIES, ids=IDS)
def test_witness_round_trip_replays(pa1, family):
    r = falsify(pa1, family, EASY_FAULT, budget=48, seed=2, batch=16, stop_at_first=False)
    case = json.loads(json.dumps(r.best_case))
    ev = replay_case(pa1, EASY_FAULT, case)
    assert ev.robustness[0] == r.best_robustness
    doc = json.loads(json.dumps(r.to_json()))
    assert doc["n_simulations"] == r.n_simulations and doc["stop_reason"] == r.stop_reason.value


def test_unrepairable_points_are_penalised_not_simulated(pa1):
    # an initial domain whose every state lies outside R_s: nothing can be simulated
    fam = PiecewiseFamily(horizon=1.0, n_segments=2)
    far = dataclasses.replace(pa1, reference=dataclasses.replace(pa1.reference, c0=pa1.reference.c0 + 10.0))
    ob = Objective(sc=far, family=fam)
    ev = ob(np.zeros((3, fam.dimension)))
    assert not ev.simulated.any() and np.all(ev.robustness == PENALTY)
    r = falsify(far, fam, Variant(), budget=5, seed=0, methods=("uniform",), batch=4, time_limit=5.0)
    assert r.n_simulations == 0 and r.n_unrepairable > 0


@pytest.mark.parametrize("bad", [dict(budget=0), dict(budget=2.5), dict(methods=("nope",)), dict(methods=())],
                         ids=["budget0", "budget-float", "unknown-method", "no-method"])
def test_invalid_arguments(pa1, bad):
    kw = dict(budget=10, seed=0)
    kw.update(bad)
    with pytest.raises((InvalidParameter, UnknownName)):
        falsify(pa1, PiecewiseFamily(horizon=1.0, n_segments=2), Variant(), **kw)


def test_report_invariants():
    with pytest.raises(InvalidParameter):
        FalsificationReport(n_simulations=5, budget=4, best_robustness=1.0, best_case=None, found_by="",
                            simulations_to_first=None, stop_reason=StopReason.BUDGET, face_robustness=(),
                            face_names=(), phase_simulations={}, n_unrepairable=0, seconds=0.0, seed=0,
                            methods=("uniform",), family="piecewise", variant="x")


@needs_policy
def test_policy_family_reacts_and_finds_easy_fault(pa1):
    fam = PolicyFamily(horizon=6.0)
    assert fam.dimension == 13
    r = falsify(pa1, fam, EASY_FAULT, budget=100, seed=0)
    assert r.falsified and r.best_case["params"]["theta"] is not None


def test_stress_is_handovers_plus_autonomy_time(pa1):
    fam = PiecewiseFamily(horizon=H, n_segments=3)
    ob = Objective(sc=pa1, family=fam, variant=EASY_FAULT, per_face=False)
    push = np.concatenate([fam.face_seeds(pa1, 4), np.zeros(6)])  # full yaw at phi <= 1.57: the switch acts
    ev = ob(np.stack([push, np.zeros(fam.dimension)]))
    assert ev.stress[0] >= 1.0 and ev.stress[0] > ev.stress[1] >= 0.0
    assert np.all(np.isnan(ev.faces))  # per_face off
