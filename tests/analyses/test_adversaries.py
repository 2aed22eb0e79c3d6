"""The adversary families of the falsifier (usv_verify.analyses.adversaries): their boxes, decoding,
JSON and the repair of inadmissible initial states.

Short horizons keep every test fast; the benchmark (benchmarks/falsification.py) measures efficiency.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from usv_verify.analyses.adversaries import (InitialDomain, PiecewiseFamily, PolicyFamily, PulseFamily,
                                             PulseTrainFamily, StepFamily, family_from_json, policy_available,
                                             repair)
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.model.human import JoystickKind
from usv_verify.scenarios.shipped import get_scenario

H = 3.0  # s: short runs


@pytest.fixture(scope="module")
def pa1():
    return get_scenario("paper-fig3-pa1")


def _families():
    fams = [PiecewiseFamily(horizon=H, n_segments=6), PulseFamily(horizon=H), StepFamily(horizon=H),
            PulseTrainFamily(horizon=H)]
    if policy_available():
        fams.append(PolicyFamily(horizon=H))
    return fams


FAMILIES = _families()
IDS = [f.name for f in FAMILIES]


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


def test_pulse_train_decodes_period_duty_phase_amplitude(pa1):
    fam = PulseTrainFamily(horizon=1.0)
    assert fam.dimension == 18 and fam.lever_dimension == 12
    x = np.zeros(fam.dimension)
    x[0:4] = [-1.0, 0.0, 0.0, 1.0]  # u1: the shortest period (2 samples), half on, half a period late, +1
    x[4:8] = [1.0, -0.5, -1.0, -0.5]  # u2: the longest period (0.5 s = 200 samples), a quarter on, -0.5
    x[8:12] = [0.0, -1.0, 0.3, 1.0]  # u3: duty 0, a released lever
    js = fam.decode(pa1, x).joystick
    assert js.kind is JoystickKind.PIECEWISE and js.times.size == 400
    assert np.allclose(np.diff(js.times), 0.0025)
    v = js.values[0]
    assert np.array_equal(v[:6, 0], [0.0, 1.0, 0.0, 1.0, 0.0, 1.0])
    assert np.all(v[:50, 1] == -0.5) and np.all(v[50:200, 1] == 0.0) and np.all(v[200:250, 1] == -0.5)
    assert np.all(v[:, 2] == 0.0)
    p = fam.params(x)
    assert p["period"] == pytest.approx([0.005, 0.5, math.sqrt(0.005 * 0.5)], rel=0.05)
    assert p["on_time"][:2] == pytest.approx([0.0025, 0.125]) and p["on_time"][2] == 0.0
    assert p["amplitude"] == [1.0, -0.5, 1.0]


def test_pulse_train_spans_its_period_range_on_whole_samples(pa1):
    fam = PulseTrainFamily(horizon=2.0, min_period=0.01, max_period=0.2)
    x = np.random.default_rng(3).uniform(-1, 1, (200, fam.dimension))
    period, on, shift, amp = fam._trains(x[:, :12])
    assert period.min() >= 4 and period.max() <= 80  # 0.01-0.2 s in 2.5 ms samples
    assert np.all((on >= 0) & (on <= period)) and np.all((shift >= 0) & (shift < period))
    v = fam.decode(pa1, x).joystick.values
    assert v.min() >= -1 and v.max() <= 1 and np.all((v == 0) | (v == np.repeat(amp[:, None, :], v.shape[1], 1)))


def test_face_seeds_push_at_the_face(pa1):
    """Every open-loop family's face seed is a constant push along the face's outward normal (the train's
    with duty 1), the same lever as the piecewise family's."""
    for fam in [f for f in FAMILIES if f.name != "policy"]:
        for face in range(pa1.polytope.m):
            lev = fam.face_seeds(pa1, face)
            x = np.concatenate([lev, np.zeros(fam.dimension - lev.size)])
            js = fam.decode(pa1, x[None]).joystick
            ref = PiecewiseFamily(horizon=H, n_segments=6).face_seeds(pa1, face)[:3]
            got = js.evaluate_at(np.linspace(0.0, H - 0.01, 17))[:, 0, :]
            assert np.allclose(got, ref), (fam.name, face)


@pytest.mark.parametrize("make", [lambda: PiecewiseFamily(horizon=0.0), lambda: PiecewiseFamily(n_segments=0),
                                  lambda: PiecewiseFamily(n_segments=2.5), lambda: PulseFamily(resolution=-1.0),
                                  lambda: InitialDomain(init_offset=(-0.1, 0, 0)),
                                  lambda: PulseTrainFamily(min_period=0.004), lambda: PulseTrainFamily(max_period=0.004),
                                  lambda: PulseTrainFamily(resolution=0.0)],
                         ids=["horizon0", "segments0", "segments-float", "resolution-negative", "negative-offset",
                              "train-period-below-two-samples", "train-periods-reversed", "train-resolution0"])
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
