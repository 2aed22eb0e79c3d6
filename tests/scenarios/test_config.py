"""Scenario files (usv_verify.scenarios.config): the paper files, user files, a malformed corpus and a fuzzer."""

from __future__ import annotations

import copy
import hashlib
import json
import re
import string
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, strategies as st

import _toml
from usv_verify.scenarios.config import SCHEMA, load_scenario
from usv_verify.scenarios.config_errors import ConfigError
from usv_verify.scenarios.gates import DEFAULT_GATES, Gate, Variants
from usv_verify.model.constraints import PA1, PA2, PA3, PA4
from usv_verify.model.controller import PAPER_DESIGN, TermForm
from usv_verify.model.disturbance import NO_DISTURBANCE
from usv_verify.errors import InvalidParameter, UnknownName, UsvVerifyError
from usv_verify.model.human import DEFAULT_GAIN, Joystick, JoystickKind
from usv_verify.model.performance import ExponentialEnvelope
from usv_verify.model.plant import CYBERSHIP2, earth_to_body
from usv_verify.profiles import get_budget
from usv_verify.model.reference import Reference
from usv_verify.scenarios.shipped import (
    INITIAL_OFFSET,
    PAPER_SCENARIOS,
    PAPER_SWITCH,
    Scenario,
    get_scenario,
    scenario_names,
    scenario_text,
)
from usv_verify.model.shared import BlendLaw, SwitchParams
from usv_verify.sim.simulator import ClockMode, SimOptions, simulate
from usv_verify.verdicts import Verdict

MALFORMED = Path(__file__).parent / "malformed"
CORPUS = sorted(MALFORMED.glob("*.toml"))
PAPER_FILES = Path(__file__).resolve().parents[2] / "usv_verify" / "scenarios" / "files"

MINIMAL = f"""
schema = "{SCHEMA}"
name = "minimal"

[set]
lower = [-2.0, -2.5, -1.57]
upper = [-1.0, 0.5, 1.57]

[reference]
line = {{ start = [-1.75, -2.0], heading = 1.3, speed = 0.05 }}

[human]
kind = "constant"
level = [1.0, 0.0, 0.0]
"""


# --------------------------------------------------------------------------------------
# The paper scenarios, written out by hand as scenarios.py defined them before the files
# --------------------------------------------------------------------------------------


def _expected(name, figure, polytope, reference, lever, switch=PAPER_SWITCH) -> Scenario:
    eta_d, eta_d_dot = reference.evaluate(0.0)
    eta0 = eta_d[0] + np.array([0.01, -0.01, 0.01])
    return Scenario(
        name=name, description=PAPER_SCENARIOS[name].description, figure=figure, polytope=polytope,
        switch=switch, reference=reference, joystick=Joystick(kind="constant", level=lever), eta0=eta0,
        V0=earth_to_body(eta0[2], eta_d_dot[0]),
    )


EXPECTED = {
    "paper-fig3-pa1": _expected("paper-fig3-pa1", "Fig. 3", PA1, Reference.line((-1.75, -2.0), 1.3, 0.05),
                                (1.0, 0.0, 0.0), SwitchParams(b1=0.3, b2=0.45)),
    "paper-fig3-pa2": _expected("paper-fig3-pa2", "Fig. 3", PA2, Reference.line((1.5, 0.5), 0.4, 0.05),
                                (0.0, -1.0, 0.0)),
    "paper-fig4-pa3": _expected("paper-fig4-pa3", "Fig. 4", PA3,
                                Reference(c0=[-1.925, -1.2, 1.2], c1=[0.0, 0.05, 0.0], A=[0.05, 0.0, 0.2],
                                          w=[0.2, 0.0, 0.15]),
                                (1.0, 0.0, 0.0), SwitchParams(b1=0.1, b2=0.15)),
    "paper-fig4-pa4": _expected("paper-fig4-pa4", "Fig. 4", PA4,
                                Reference(c0=[1.0, 1.0, 0.0], c1=[0.04, 0.0, 0.0], A=[0.0, 0.3, 0.3],
                                          w=[0.0, 0.2, 0.2]),
                                (-1.0, 0.0, 0.0)),
}

_ARRAYS = ("eta0", "V0", "joystick_gain")
_SAME = ("name", "description", "figure", "t_final", "dt", "control_every", "switch", "controller", "plant",
         "disturbance")


def assert_same_scenario(got: Scenario, want: Scenario) -> None:
    """Field by field, exact (the arrays bit for bit)."""
    for key in _SAME:
        assert getattr(got, key) == getattr(want, key), key
    for key in _ARRAYS:
        np.testing.assert_array_equal(getattr(got, key), getattr(want, key), err_msg=key)
    assert (got.actuator_limits is None) == (want.actuator_limits is None)
    assert got.polytope.name == want.polytope.name
    np.testing.assert_array_equal(got.polytope.S, want.polytope.S)
    np.testing.assert_array_equal(got.polytope.T, want.polytope.T)
    for key in ("c0", "c1", "A", "w", "phase"):
        np.testing.assert_array_equal(getattr(got.reference, key), getattr(want.reference, key), err_msg=key)
    gj, wj = got.joystick, want.joystick
    assert gj.kind is wj.kind
    for key in ("level", "level2", "amplitude", "times", "values"):
        np.testing.assert_array_equal(getattr(gj, key), getattr(wj, key), err_msg=f"joystick.{key}")
    for key in ("t_start", "t_switch", "omega", "phase"):
        assert getattr(gj, key) == getattr(wj, key), f"joystick.{key}"


def test_paper_scenarios_order_and_names():
    assert scenario_names() == ["paper-fig3-pa1", "paper-fig3-pa2", "paper-fig4-pa3", "paper-fig4-pa4"]
    assert sorted(p.stem for p in PAPER_FILES.glob("*.toml")) == scenario_names()


@pytest.mark.parametrize("name", list(EXPECTED))
def test_paper_file_equals_the_python_definition(name):
    assert_same_scenario(PAPER_SCENARIOS[name], EXPECTED[name])
    assert get_scenario(name) is PAPER_SCENARIOS[name]


@pytest.mark.parametrize("name", list(EXPECTED))
def test_paper_file_loads_from_its_path(name):
    path = PAPER_FILES / f"{name}.toml"
    cfg = load_scenario(path)
    assert_same_scenario(cfg.scenario, EXPECTED[name])
    assert cfg.source == str(path)
    assert cfg.text == scenario_text(name) == path.read_text(encoding="utf-8")
    assert cfg.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert cfg.variants == Variants(clock=(ClockMode.RESTART, ClockMode.GLOBAL),
                                    blend=(BlendLaw.CONSISTENT, BlendLaw.PRINTED_EQ46))
    # gated: the readings whose verdict is found by the paper's own case under every profile
    # (printed-eq46 on P_a3 needs the ci budget's random search, so it is reported, not gated)
    assert [g.claim for g in cfg.gates] == ["thm3.invariance", "thm3.invariance.global-clock",
                                            "thm3.invariance.human-only"]


def test_paper_file_defaults_are_the_library_defaults():
    sc = PAPER_SCENARIOS["paper-fig3-pa1"]
    assert sc.controller == PAPER_DESIGN and sc.plant == CYBERSHIP2
    assert sc.disturbance == NO_DISTURBANCE and sc.actuator_limits is None
    np.testing.assert_array_equal(sc.joystick_gain, DEFAULT_GAIN)
    assert sc.sim_options() == SimOptions(t_final=30.0)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_paper_gates_match_the_claims_registry(name):
    from usv_verify.claims import get_claim

    cfg = load_scenario(scenario_text(name))
    for gate in cfg.gates:
        claim_id = f"{gate.claim}/{cfg.scenario.polytope.name}"
        assert gate.expected is get_claim(claim_id).expected, claim_id


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["auto", "human", "shared"])
@pytest.mark.parametrize("name", list(EXPECTED))
def test_simulation_identical_to_the_python_definition(name, mode):
    """Regression: the TOML-loaded scenarios simulate exactly as the former Python definitions."""
    opts = SimOptions(t_final=3.0, keep_series=False)
    got = simulate(PAPER_SCENARIOS[name].problem(), mode, opts).scenario_summary(0)
    want = simulate(EXPECTED[name].problem(), mode, opts).scenario_summary(0)
    assert got == want


def test_scenario_text_unknown_name():
    with pytest.raises(UnknownName, match="paper-fig3-pa1"):
        scenario_text("paper-fig9")


def test_loading_prints_nothing(capsys):
    load_scenario(scenario_text("paper-fig4-pa3"))
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


# --------------------------------------------------------------------------------------
# User files
# --------------------------------------------------------------------------------------


def test_minimal_file_takes_the_paper_defaults():
    cfg = load_scenario(MINIMAL, source="minimal.toml")
    sc = cfg.scenario
    assert sc.controller == PAPER_DESIGN and sc.plant == CYBERSHIP2 and sc.switch == PAPER_SWITCH
    assert (sc.t_final, sc.dt, sc.control_every) == (30.0, 0.0025, 1)
    eta_d, eta_d_dot = sc.reference.evaluate(0.0)
    np.testing.assert_array_equal(sc.eta0, eta_d[0] + INITIAL_OFFSET)
    np.testing.assert_array_equal(sc.V0, earth_to_body(sc.eta0[2], eta_d_dot[0]))
    assert cfg.gates == DEFAULT_GATES == (Gate(claim="thm3.invariance", expected=Verdict.NOT_REFUTED),
                                          Gate(claim="thm3.invariance.human-only", expected=Verdict.FALSIFIED))
    assert cfg.variants == Variants()
    assert cfg.source == "minimal.toml" and cfg.text == MINIMAL
    assert cfg.sha256 == hashlib.sha256(MINIMAL.encode()).hexdigest()


def test_round_trip_of_a_user_file_with_one_change(tmp_path):
    text = scenario_text("paper-fig3-pa1").replace("b2 = 0.45", "b2 = 0.4")
    assert text != scenario_text("paper-fig3-pa1")
    path = tmp_path / "my-case.toml"
    path.write_text(text, encoding="utf-8")
    cfg = load_scenario(path)
    assert cfg.scenario.switch == SwitchParams(b1=0.3, b2=0.4)
    assert_same_scenario(cfg.scenario, replace(EXPECTED["paper-fig3-pa1"], switch=SwitchParams(b1=0.3, b2=0.4)))
    assert cfg.source == str(path) and cfg.text == text
    assert load_scenario(str(path)).sha256 == cfg.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_model_mismatch_changes_only_the_controller_model():
    cfg = load_scenario(MINIMAL + "\n[controller.model]\nm11 = 30.0\nname = \"heavier\"\n")
    sc = cfg.scenario
    assert sc.plant == CYBERSHIP2
    assert sc.controller.model == replace(CYBERSHIP2, m11=30.0, name="heavier")


def test_plant_change_carries_over_to_the_model_and_renames_it():
    sc = load_scenario(MINIMAL + "\n[plant]\nd11 = 1.0\n").scenario
    assert sc.plant.d11 == 1.0 and sc.plant.name == "CyberShip II (modified)"
    assert sc.controller.model == sc.plant


def test_matrix_form_equals_box_form():
    rows = json.dumps(PA1.S.tolist())
    text = MINIMAL.replace("lower = [-2.0, -2.5, -1.57]\nupper = [-1.0, 0.5, 1.57]",
                           f"name = \"P_a1\"\nS = {rows}\nT = {json.dumps(PA1.T.tolist())}")
    P = load_scenario(text).scenario.polytope
    np.testing.assert_array_equal(P.S, PA1.S)
    np.testing.assert_array_equal(P.T, PA1.T)


@pytest.mark.parametrize("human, kind", [
    ('kind = "step"\nlevel = [1.0, 0.0, 0.0]\nlevel2 = [0.0, 0.5, 0.0]\nt_switch = 2.0', JoystickKind.STEP),
    ('kind = "ramp"\nlevel = [1.0, 0.0, 0.0]\nlevel2 = [0.0, 0.5, 0.0]\nt_start = 1.0\nt_switch = 2.0',
     JoystickKind.RAMP),
    ('kind = "sinusoid"\namplitude = [0.5, 0.5, 0.0]\nomega = 0.3\nphase = 0.1', JoystickKind.SINUSOID),
    ('kind = "piecewise"\ntimes = [0.0, 5.0]\nvalues = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]\ngain = [2.0, 1.5, 1.5]',
     JoystickKind.PIECEWISE),
], ids=["step", "ramp", "sinusoid", "piecewise"])
def test_every_joystick_kind_loads(human, kind):
    text = MINIMAL.replace('kind = "constant"\nlevel = [1.0, 0.0, 0.0]', human)
    sc = load_scenario(text).scenario
    assert sc.joystick.kind is kind
    assert sc.joystick.evaluate(6.0).shape == (1, 3)


def test_optional_tables_load():
    text = MINIMAL + """
[envelope.V]
kind = "exponential"
psi0 = 5.0
psi_inf = 0.02
rate_l = 0.8

[controller]
form = "sigma-guard"
sigma = 0.01

[switch]
dangerous_reading = "printed"

[initial]
eta0 = [-1.74, -2.01, 1.31]
V0 = [0.05, 0.0, 0.0]

[simulation]
t_final = 12.0
dt = 0.005
control_every = 2

[disturbance]
constant = [0.1, 0.1, 0.0]
amplitude = [0.05, 0.05, 0.0]
omega = 0.8

[actuators]
limits = [2.0, 1.5, 1.5]

[variants]
clock = ["restart"]
blend = ["printed-eq46"]

[[gate]]
claim = "thm3.invariance.printed-eq46"
expected = "inconclusive"
"""
    cfg = load_scenario(text)
    sc = cfg.scenario
    assert sc.controller.env_V == ExponentialEnvelope(psi0=5.0, psi_inf=0.02, rate_l=0.8)
    assert sc.controller.gains.form is TermForm.SIGMA_GUARD and sc.controller.gains.sigma == 0.01
    assert sc.switch.dangerous_reading.value == "printed"
    np.testing.assert_array_equal(sc.V0, [0.05, 0.0, 0.0])
    assert sc.sim_options() == SimOptions(t_final=12.0, dt=0.005, control_every=2)
    np.testing.assert_array_equal(sc.actuator_limits, [2.0, 1.5, 1.5])
    assert not sc.disturbance.is_zero
    assert cfg.variants == Variants(clock=(ClockMode.RESTART,), blend=(BlendLaw.PRINTED_EQ46,))
    assert cfg.gates == (Gate(claim="thm3.invariance.printed-eq46", expected=Verdict.INCONCLUSIVE),)


def test_missing_file_is_a_config_error(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(ConfigError, match="absent.toml: cannot read the file"):
        load_scenario(path)


def test_non_utf8_file_is_a_config_error(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(MINIMAL.replace("minimal", "caf\xe9").encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_scenario(path)


# --------------------------------------------------------------------------------------
# The malformed corpus: every file must fail with a one-line message naming the key path
# --------------------------------------------------------------------------------------


def _expectations(path: Path) -> list[str]:
    return re.findall(r"^# expect: (.*)$", path.read_text(encoding="utf-8"), re.M)


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 20
    for path in CORPUS:
        assert _expectations(path), f"{path.name} states no '# expect:' line"


@pytest.mark.parametrize("path", CORPUS, ids=[p.name for p in CORPUS])
def test_malformed_file_is_rejected(path):
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    err = info.value
    msg = str(err)
    assert isinstance(err, InvalidParameter) and isinstance(err, ValueError) and isinstance(err, UsvVerifyError)
    assert "\n" not in msg and "Traceback" not in msg
    assert msg.startswith(f"{path}: ")
    for expected in _expectations(path):
        assert expected in msg, f"{expected!r} not in {msg!r}"
    if err.path:  # the key path is named right after the file name
        assert msg.startswith(f"{path}: {err.path}")


def test_text_source_is_named():
    with pytest.raises(ConfigError, match=r"^inline: simulation\.dt = -1\.0: must lie in \[1e-06, 1\] \(s; docs/limits.md\)$"):
        load_scenario(MINIMAL + "\n[simulation]\ndt = -1.0\n", source="inline")


# --------------------------------------------------------------------------------------
# Fuzzer: mutations of a valid document either load or raise ConfigError
# --------------------------------------------------------------------------------------

_key, _value = _toml.key, _toml.value


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def to_toml(doc: dict, path: tuple[str, ...] = ()) -> str:
    """A tiny TOML writer: scalars and arrays inline, tables as [headers], arrays of tables as [[headers]]."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not _is_table_array(v)]
    for k, v in doc.items():
        sub = path + (k,)
        header = ".".join(_key(p) for p in sub)
        if isinstance(v, dict):
            lines.append(f"\n[{header}]")
            lines.append(to_toml(v, sub))
        elif _is_table_array(v):
            for item in v:
                lines.append(f"\n[[{header}]]")
                lines.extend(f"{_key(kk)} = {_value(vv)}" for kk, vv in item.items())
    return "\n".join(line for line in lines if line)


BASE_DOC = tomllib.loads(scenario_text("paper-fig3-pa1"))


def test_serializer_round_trips_every_paper_file():
    for name in scenario_names():
        doc = tomllib.loads(scenario_text(name))
        assert tomllib.loads(to_toml(doc)) == doc
        assert_same_scenario(load_scenario(to_toml(doc)).scenario, PAPER_SCENARIOS[name])


def _locations(node, prefix=()):
    """Every (container path, key) in the document."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_locations(v, prefix + (k,)))
    return out


def _tables(node, prefix=()):
    out = [prefix] if isinstance(node, dict) else []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.extend(_tables(v, prefix + (k,)))
    return out


def _at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


_ASCII = string.ascii_letters + string.digits + "_-. "
_KNOWN_KEYS = sorted({k for loc in _locations(BASE_DOC) for k in loc if isinstance(k, str)}
                     | {"S", "T", "offset", "eta0", "V0", "times", "values", "limits", "rate_l", "model", "c0"})
HUGE = [1e308, -1e308, 10**30, -(10**30), 1e-320, 2**63, 0, -0.0, -1.0, 1e9]
SCALARS = st.one_of(
    st.text(_ASCII, max_size=8), st.booleans(), st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(HUGE), st.sampled_from(_KNOWN_KEYS),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.lists(st.lists(st.floats(-3, 3), min_size=2, max_size=4), max_size=3),
    st.dictionaries(st.sampled_from(_KNOWN_KEYS), SCALARS, max_size=2),
)


def _mutate(data, doc) -> None:
    """Apply one random mutation to ``doc`` in place."""
    op = data.draw(st.sampled_from(["delete", "insert", "replace", "nan", "huge", "negate", "scale"]), label="op")
    if op == "insert":
        table = _at(doc, data.draw(st.sampled_from(_tables(doc)), label="table"))
        key = data.draw(st.one_of(st.sampled_from(_KNOWN_KEYS), st.text(string.ascii_letters + "_", min_size=1,
                                                                        max_size=8)), label="key")
        table[key] = data.draw(VALUES, label="value")
        return
    locs = _locations(doc)
    if not locs:
        return
    loc = data.draw(st.sampled_from(locs), label="location")
    parent, key = _at(doc, loc[:-1]), loc[-1]
    old = parent[key]
    if op == "delete":
        del parent[key]
    elif op == "replace":
        parent[key] = data.draw(VALUES.filter(lambda v: type(v) is not type(old)), label="value")
    elif op == "nan":
        parent[key] = float("nan")
    elif op == "huge":
        parent[key] = data.draw(st.sampled_from(HUGE), label="value")
    elif op in ("negate", "scale"):
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            factor = -1 if op == "negate" else data.draw(st.sampled_from([0, 1e-9, 1e9, 1e300, 3]), label="factor")
            parent[key] = old * factor
    else:
        raise AssertionError(op)


def _check_loads_or_config_error(text: str) -> None:
    try:
        cfg = load_scenario(text, source="fuzz.toml")
    except ConfigError as err:
        msg = str(err)
        assert "\n" not in msg and msg.startswith("fuzz.toml: "), msg
    else:
        assert cfg.scenario.name and cfg.gates


@pytest.mark.slow
@get_budget().hypothesis_settings(max_examples=4 * get_budget().max_examples, deadline=None)
@given(data=st.data())
@example(data=None)  # the unmutated file
def test_fuzzed_file_loads_or_raises_config_error(data):
    doc = copy.deepcopy(BASE_DOC)
    if data is not None:
        for _ in range(data.draw(st.integers(1, 3), label="n_mutations")):
            _mutate(data, doc)
    _check_loads_or_config_error(to_toml(doc))


@pytest.mark.parametrize("text", [
    MINIMAL.replace("level = [1.0, 0.0, 0.0]", "level = [1e308, 0.0, 0.0]"),
    MINIMAL.replace("speed = 0.05", "speed = 1e308"),
    MINIMAL.replace("lower = [-2.0, -2.5, -1.57]", "lower = [-1e308, -2.5, -1.57]"),
    MINIMAL + "\n[envelope.eta]\nkind = \"fixed-time\"\npsi0 = 1e308\nlam = 1e-308\n",
    MINIMAL + "\n[envelope.eta]\nkind = \"fixed-time\"\np = 100000000000000000001\nd = 100000000000000000001\n",
    MINIMAL + "\n[simulation]\ncontrol_every = 100000000000000000000000\n",
    MINIMAL + "\n[controller]\nk_eta = 1e308\nk_V = 1e308\n",
    MINIMAL + "\n[plant]\nm11 = 100000000000000000000000000000000000000000000000000000000000000000000000000000000"
              "00000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
              "00000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
              "00000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
              "0000000000000\n",
    MINIMAL.replace("[set]", "[set]\nS = [[1e308, 0.0, 0.0], [-1e308, 0.0, 0.0], [0.0, 1e308, 0.0]]\nT = [1.0, 1.0, 1.0]")
           .replace("lower = [-2.0, -2.5, -1.57]\nupper = [-1.0, 0.5, 1.57]\n", ""),
], ids=["huge-lever", "huge-speed", "huge-bound", "huge-envelope", "huge-p-d", "huge-control-every", "huge-k",
        "int-overflowing-float", "huge-S"])
def test_extreme_numbers_load_or_raise_config_error(text):
    _check_loads_or_config_error(text)
