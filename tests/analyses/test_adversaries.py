"""The adversary families of the falsifier (usv_verify.analyses.adversaries): their boxes, decoding,
JSON and the repair of inadmissible initial states.

Short horizons keep every test fast; the benchmark (benchmarks/falsification.py) measures efficiency.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from usv_verify.analyses.adversaries import (InitialDomain, PiecewiseFamily, PolicyFamily, PulseFamily, StepFamily,
                                             family_from_json, policy_available, repair)
from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.model.human import JoystickKind
from usv_verify.scenarios.shipped import get_scenario

H = 3.0  # s: short runs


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
