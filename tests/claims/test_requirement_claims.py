"""STL requirements of scenario files as claims ``req.<id>/<scenario>`` (issue 13, deliver item 5).

* ``always (margin >= 0)`` in human mode on the shipped scenario paper-fig3-pa1 comes out
  falsified with a witness that validates and replays to the same robustness;
* a requirement that holds (the surge speed bound of examples/requirements.toml) comes out
  not-refuted with the campaign's evidence; one on a signal that is undefined where it is read is
  inconclusive, never not-refuted;
* planted faults: a monitor with min and max swapped is caught by the claim's own re-check against
  the reference implementation (verdict error), and a tampered witness is refused;
* the loader: every bad requirement is refused naming ``requirement[i].<key>`` (and the column of a
  bad formula), through ``usv-verify validate`` with exit 2.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usv_verify.analyses import stl
from usv_verify.analyses.adversaries import PiecewiseFamily
from usv_verify.analyses.objective import Objective
from usv_verify.claims.registry import execute
from usv_verify.claims.requirement_claims import requirement_budget, requirement_claims
from usv_verify.claims.witness import validate_witness
from usv_verify.errors import InvalidParameter, WitnessError
from usv_verify.profiles import get_budget
from usv_verify.scenarios.config import load_scenario
from usv_verify.scenarios.config_errors import ConfigError
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.verdicts import Verdict

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = (ROOT / "usv_verify/scenarios/files/paper-fig3-pa1.toml").read_text()
EXAMPLE = ROOT / "examples/requirements.toml"
QUICK = get_budget("quick")


def with_requirements(text: str) -> str:
    """The shipped scenario file extended with ``[[requirement]]`` tables."""
    return SHIPPED + "\n" + text


def one_claim(req_text: str):
    claims = requirement_claims(load_scenario(with_requirements(req_text)))
    assert len(claims) == 1
    return claims[0]


HUMAN_STAYS = '''
[[requirement]]
id = "stay-in-set"
mode = "human"
stl = "always (margin >= 0)"
expected = "falsified"
'''


@pytest.fixture(scope="module")
def human_run():
    c = one_claim(HUMAN_STAYS)
    return c, execute(c, QUICK)


def test_human_mode_leaves_the_set_falsified_with_a_witness_that_replays(human_run):
    c, run = human_run
    assert c.id == "req.stay-in-set/paper-fig3-pa1" and c.gated and c.expected is Verdict.FALSIFIED
    r = run.result
    assert r.verdict is Verdict.FALSIFIED, r.summary
    w = r.witness
    assert w["claim_id"] == c.id and w["scenario"] == "paper-fig3-pa1"
    assert w["requirement"] == {"id": "stay-in-set", "mode": "human", "stl": "always (margin >= 0)"}
    rob = w["case"]["robustness"]
    assert rob < 0
    # the robustness of always (margin >= 0) is the smallest margin at the controller samples
    assert r.evidence["robustness_at_t0"] == pytest.approx(rob)
    assert r.evidence["reference_robustness"] == pytest.approx(rob, abs=1e-12)
    assert r.evidence["halved_step_robustness"] < 0
    doc = json.loads(json.dumps({"claim_id": c.id, "witness": w}, allow_nan=False))  # strict JSON
    claim, witness = validate_witness(doc, c)
    replayed = claim.replay(witness)
    assert replayed.verdict is Verdict.FALSIFIED
    assert f"{rob:.6g}" in replayed.summary
    assert "usv-verify replay" in w["replay"]


def test_the_falsified_run_really_leaves_the_set(human_run):
    """Independent of the monitor: the witness's run, re-simulated, has a sample outside P_a1."""
    from usv_verify.claims.requirement_claims import replay_requirement

    c, run = human_run
    cfg = load_scenario(with_requirements(HUMAN_STAYS))
    _value, rho, res = replay_requirement(cfg.scenario, cfg.requirements[0], run.result.witness["case"])
    margins = res.series.margin[:, 0]
    assert float(np.nanmin(margins)) == pytest.approx(rho)
    assert float(np.nanmin(margins)) < 0
    assert cfg.scenario.polytope.signed_margin(res.series.eta[int(np.nanargmin(margins))]).item() < 0


def test_a_tampered_witness_is_refused(human_run):
    c, run = human_run
    w = run.result.witness
    bad_stl = {**w, "requirement": {**w["requirement"], "stl": "always (margin >= -100)"}}
    with pytest.raises(WitnessError, match="witness.requirement.stl"):
        validate_witness({"claim_id": c.id, "witness": bad_stl}, c)
    x = list(w["case"]["x"])
    x[-1] = 3.0
    with pytest.raises(WitnessError, match=r"witness.case.x\["):
        validate_witness({"claim_id": c.id, "witness": {**w, "case": {**w["case"], "x": x}}}, c)
    moved = {**w["case"], "eta0": [v + 0.5 for v in w["case"]["eta0"]]}
    with pytest.raises(WitnessError, match="witness.case.eta0"):
        validate_witness({"claim_id": c.id, "witness": {**w, "case": moved}}, c)


def test_the_example_file_states_gated_and_ungated_requirements():
    cfg = load_scenario(EXAMPLE)
    claims = {c.id: c for c in requirement_claims(cfg)}
    name = cfg.scenario.name
    assert set(claims) == {f"req.{r}/{name}" for r in ("human-leaves", "surge-limit", "takes-over-near-face")}
    assert claims[f"req.surge-limit/{name}"].gated and claims[f"req.surge-limit/{name}"].expected is Verdict.NOT_REFUTED
    ungated = claims[f"req.takes-over-near-face/{name}"]
    assert not ungated.gated and ungated.expected is Verdict.NOT_REFUTED
    # the example is the shipped scenario but for its name
    shipped = PAPER_SCENARIOS["paper-fig3-pa1"]
    assert cfg.scenario.polytope.name == shipped.polytope.name and np.array_equal(cfg.scenario.eta0, shipped.eta0)


@pytest.mark.slow
def test_a_requirement_that_holds_is_not_refuted_with_the_campaigns_evidence():
    cfg = load_scenario(EXAMPLE)
    c = next(c for c in requirement_claims(cfg) if c.id.startswith("req.surge-limit/"))
    r = execute(c, QUICK).result
    assert r.verdict is Verdict.NOT_REFUTED, r.summary
    ev = r.evidence
    assert ev["n_trajectories"] == requirement_budget(QUICK)  # the scenario's case + every family's share
    assert ev["n_cases"] >= 1 and "initial design" in ev["distribution"]
    assert 0 < ev["robustness"] <= 2.0  # 2 m/s minus the fastest surge speed found
    assert ev["reference_robustness"] == pytest.approx(ev["robustness_at_t0"], abs=1e-12)
    assert ev["search"]["runs_undefined"] == 0
    assert r.witness is None


@pytest.mark.slow
def test_a_requirement_on_an_undefined_signal_is_inconclusive_not_holding():
    c = one_claim('''
[[requirement]]
id = "z-bound"
mode = "shared"
stl = "always (abs(z_eta_x) < 0.3)"
''')
    r = execute(c, QUICK).result
    # z_eta is defined only while the autonomy is engaged: every run reads it undefined somewhere
    assert r.verdict is Verdict.INCONCLUSIVE, r.summary
    assert "undefined" in r.summary


@pytest.mark.slow
def test_a_monitor_with_min_and_max_swapped_is_caught(monkeypatch):
    """The planted fault makes always (margin >= 0) read the largest margin (positive): the claim
    would come out not-refuted, but its re-check of the decisive run against the reference
    implementation disagrees, so the verdict is error (and the gate, expecting falsified, fails)."""
    real = stl._suffix
    monkeypatch.setattr(stl, "_suffix", lambda x, op: real(x, np.maximum if op is np.minimum else np.minimum))
    c = one_claim(HUMAN_STAYS)
    r = execute(c, QUICK).result
    assert r.verdict is Verdict.ERROR, r.summary
    assert "reference" in r.summary
    assert r.verdict is not c.expected


def test_the_objective_hook_of_the_falsifier():
    sc = PAPER_SCENARIOS["paper-fig3-pa1"]
    fam = PiecewiseFamily(horizon=1.0, n_segments=2)
    seen = []

    def f(res):
        seen.append(res.series.t.size)
        return np.full(len(res.names), 0.125)
    ev = Objective(sc=sc, family=fam, trace_robustness=f)(np.zeros((40, fam.dimension)))
    assert np.all(ev.robustness[ev.simulated] == 0.125)
    assert sum(1 for _ in seen) >= 3  # 40 rows in chunks of 16
    assert seen[0] == int(round(1.0 / 0.0025)) + 1  # every controller sample recorded


# -- the loader -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("table, where, rule", [
    ('id = "a"\nmode = "human"\nstl = "always (margn >= 0)"', "requirement[0].stl", "column 9: expected a signal"),
    ('id = "a"\nmode = "human"\nstl = "always (margin >= )"', "requirement[0].stl", "column 19"),
    ('id = "a"\nmode = "human"\nstl = "always (margin >= 0)"\nfoo = 1', "requirement[0].foo", "unknown key"),
    ('id = "a b"\nmode = "human"\nstl = "x >= 0"', "requirement[0].id", "A-Z a-z 0-9"),
    ('id = "a"\nmode = "robot"\nstl = "x >= 0"', "requirement[0].mode", "'auto', 'human', 'shared'"),
    ('id = "a"\nmode = "human"\nstl = "x >= 0"\nexpected = "proved"', "requirement[0].expected", "not-refuted"),
    ('id = "a"\nmode = "human"', "requirement[0].stl", "required key is missing"),
    ('id = "a"\nmode = "human"\nstl = 3', "requirement[0].stl", "must be a string"),
    ('id = "a"\nmode = "human"\nstl = "always[0.001, 0.002] x >= 0"', "requirement[0].stl", "holds no controller"),
    ('id = "a"\nmode = "human"\nstl = "always (psi_x >= 0)"', "requirement[0].stl", "never defined in human mode"),
])
def test_a_bad_requirement_is_refused_naming_its_key(table, where, rule):
    with pytest.raises(ConfigError) as err:
        load_scenario(with_requirements("[[requirement]]\n" + table + "\n"))
    assert err.value.path == where, str(err.value)
    assert rule in str(err.value)


def test_duplicate_requirement_ids_are_refused():
    t = '[[requirement]]\nid = "a"\nmode = "human"\nstl = "x >= 0"\n'
    with pytest.raises(ConfigError, match=r"requirement\[1\].id.*already used by requirement\[0\]"):
        load_scenario(with_requirements(t + t))


def test_usv_verify_validate_exits_2_on_a_bad_formula(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(with_requirements('[[requirement]]\nid = "a"\nmode = "shared"\nstl = "always (margin >= 0"\n'))
    proc = subprocess.run([sys.executable, "-m", "usv_verify.cli", "validate", str(bad)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "requirement[0].stl" in proc.stderr and "column 20: expected ')'" in proc.stderr
    ok = subprocess.run([sys.executable, "-m", "usv_verify.cli", "validate", str(EXAMPLE)], capture_output=True,
                        text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr


def test_a_file_without_requirements_has_no_requirement_claims():
    assert requirement_claims(load_scenario(SHIPPED)) == []


def test_the_simulation_table_sets_the_runs_of_a_requirement():
    text = SHIPPED.replace("t_final = 30.0", "t_final = 4.0").replace("control_every = 1", "control_every = 2")
    assert text != SHIPPED
    cfg = load_scenario(text + '\n[[requirement]]\nid = "slow"\nmode = "human"\nstl = "always (u <= 0.05)"\n')
    c = requirement_claims(cfg)[0]
    r = execute(c, QUICK).result
    assert r.verdict is Verdict.FALSIFIED, r.summary  # full ahead exceeds 0.05 m/s within 4 s
    assert r.evidence["monitor_period"] == pytest.approx(0.005) and r.evidence["horizon"] == 4.0
    assert r.witness["variant"]["dt"] == 0.0025 and r.witness["variant"]["control_every"] == 2
    assert r.witness["case"]["family"]["horizon"] == 4.0
    from usv_verify.claims.requirement_claims import replay_requirement
    _v, rho, res = replay_requirement(cfg.scenario, cfg.requirements[0], r.witness["case"])
    assert res.options.control_period == pytest.approx(0.005) and res.series.t[-1] == pytest.approx(4.0)
    assert rho == pytest.approx(0.05 - float(np.max(res.series.V[:, 0, 0])))


def test_a_falsifier_that_ignores_the_requirement_is_caught(monkeypatch):
    """Planted fault: the search optimises the margin instead of the requirement's robustness. The
    decisive run then does not replay to the robustness the search reported: verdict error."""
    import usv_verify.claims.requirement_claims as rc

    real = rc.run_campaign

    def ignores(*args, trace_robustness=None, **kw):
        return real(*args, **kw)
    monkeypatch.setattr(rc, "run_campaign", ignores)
    c = next(c for c in requirement_claims(load_scenario(EXAMPLE)) if c.id.startswith("req.surge-limit/"))
    r = execute(c, QUICK).result
    assert r.verdict is Verdict.ERROR, r.summary
    assert "does not replay" in r.summary
