"""Witness validation on replay: genuine witnesses replay (exit 0), forged ones are refused (exit 2,
one line naming the field and the rule), well-formed ones that do not reproduce exit 1.

The genuine witnesses come from ``usv-verify claims --only ... --witness-dir DIR --profile quick``.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from usv_verify.claims import get_claim
from usv_verify.claims.witness import WitnessShape, validate_witness
from usv_verify.errors import InvalidParameter, UsvVerifyError, WitnessError

#: every case edits witnesses a CLI run writes first (about 10 s of fixture): the slow set
pytestmark = pytest.mark.slow

CLAIMS = ("thm1.autonomy", "fig5.ftppc", "plant.energy-decay", "thm3.invariance/P_a3")
FILES = {"thm1.autonomy": "thm1.autonomy.json", "fig5.ftppc": "fig5.ftppc.json",
         "plant.energy-decay": "plant.energy-decay.json", "thm3.invariance/P_a3": "thm3.invariance_P_a3.json"}


def _cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, USV_VERIFY_DEBUG="")
    env.pop("USV_VERIFY_DEBUG")
    return subprocess.run([sys.executable, "-m", "usv_verify.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.fixture(scope="module")
def genuine(tmp_path_factory) -> dict[str, dict]:
    d = tmp_path_factory.mktemp("witnesses")
    out = _cli("claims", "--only", ",".join(CLAIMS), "--witness-dir", str(d), "--profile", "quick")
    assert out.returncode == 0, out.stderr
    docs = {cid: json.loads((d / name).read_text()) for cid, name in FILES.items()}
    for cid, doc in docs.items():
        assert doc["claim_id"] == cid
    return docs


def _write(tmp_path: Path, doc) -> Path:
    p = tmp_path / "w.json"
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return p


def _refused(doc, field: str, rule_part: str):
    with pytest.raises(WitnessError) as info:
        validate_witness(doc)
    assert info.value.field == field, str(info.value)
    assert rule_part in info.value.rule, str(info.value)
    return info.value


def test_witness_error_is_in_the_hierarchy():
    err = WitnessError("witness.input.eta0", "must be finite")
    assert isinstance(err, InvalidParameter) and isinstance(err, UsvVerifyError) and isinstance(err, ValueError)
    assert str(err) == "witness field 'witness.input.eta0': must be finite"


@pytest.mark.slow
@pytest.mark.parametrize("cid", CLAIMS)
def test_genuine_witnesses_validate(genuine, cid):
    c, w = validate_witness(genuine[cid])
    assert c.id == cid and w is genuine[cid]["witness"]


@pytest.mark.slow
@pytest.mark.parametrize("cid", CLAIMS)
def test_genuine_witnesses_replay_with_exit_0(genuine, cid, tmp_path):
    out = _cli("replay", str(_write(tmp_path, genuine[cid])))
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.startswith(f"{cid}: falsified [")


# -- generic rules ----------------------------------------------------------------------------

def _forge(genuine, cid, edit):
    doc = copy.deepcopy(genuine[cid])
    edit(doc)
    return doc


GENERIC = [
    ("not-an-object", lambda d: d.clear() or d.update({"claim_id": "x"}), "witness", "is missing"),
    ("unknown-claim", lambda d: d.update(claim_id="thm9.nonsense"), "claim_id", "registered claim id"),
    ("claim-id-type", lambda d: d.update(claim_id=7), "claim_id", "must be a string"),
    ("extra-file-field", lambda d: d.update(note="hi"), "note", "not a field of a witness file"),
    ("inner-claim-id", lambda d: d["witness"].update(claim_id="fig5.ppc"), "witness.claim_id", "must equal"),
    ("missing-field", lambda d: d["witness"].pop("input"), "witness.input", "is missing"),
    ("unknown-field", lambda d: d["witness"].update(inputs={}), "witness.inputs", "is not a field"),
    ("nan", lambda d: d["witness"]["input"].update(dt=math.nan), "witness.input.dt", "finite"),
    ("nan-string", lambda d: d["witness"]["input"]["eta0"].__setitem__(1, "nan"), "witness.input.eta0[1]",
     "finite"),
    ("seed-type", lambda d: d["witness"].update(seed="abc"), "witness.seed", "int"),
]


@pytest.mark.parametrize("name,edit,field,rule", GENERIC, ids=[g[0] for g in GENERIC])
def test_generic_rules(genuine, name, edit, field, rule):
    _refused(_forge(genuine, "thm1.autonomy", edit), field, rule)


def test_a_non_object_file_is_refused():
    _refused([1, 2], "(file)", "JSON object")


INVARIANCE = [
    ("scenario", lambda w: w.update(scenario="paper-fig3-pa1"), "witness.scenario", "claim's scenario"),
    ("unknown-scenario", lambda w: w.update(scenario="nowhere"), "witness.scenario", "known scenario"),
    ("variant", lambda w: w["variant"].update(name="printed-eq46"), "witness.variant.name", "claim's variant"),
    ("variant-type", lambda w: w.update(variant=3), "witness.variant", "object with a name"),
    ("refine", lambda w: w.update(refine=0), "witness.refine", ">= 1"),
    ("case-missing", lambda w: w.pop("case"), "witness.case", "is missing"),
    ("case-inf", lambda w: w["case"].update(min_margin=math.inf), "witness.case.min_margin", "finite"),
]


@pytest.mark.parametrize("name,edit,field,rule", INVARIANCE, ids=[g[0] for g in INVARIANCE])
def test_invariance_witness_rules(genuine, name, edit, field, rule):
    _refused(_forge(genuine, "thm3.invariance/P_a3", lambda d: edit(d["witness"])), field, rule)


# -- Theorem 1: premise (Remark 6) and domain ---------------------------------------------------

THM1 = [
    ("eta0-length", lambda i: i.update(eta0=i["eta0"][:2]), "witness.input.eta0", "3 entries"),
    ("eta0-far", lambda i: i["eta0"].__setitem__(0, i["eta0"][0] + 6.0), "witness.input.eta0", "Remark 6"),
    ("eta0-near-edge", lambda i: i["eta0"].__setitem__(0, i["eta0"][0] + 0.5), "witness.input.V0", "Remark 6"),
    ("V0-fast", lambda i: i["V0"].__setitem__(0, i["V0"][0] + 1.0), "witness.input.V0", "Remark 6"),
    ("t-final-beyond", lambda i: i.update(t_final=100.0), "witness.input.t_final", "(0, 15]"),
    ("dt-zero", lambda i: i.update(dt=0.0), "witness.input.dt", "(0, 0.0025]"),
    ("dt-coarse", lambda i: i.update(dt=0.01), "witness.input.dt", "(0, 0.0025]"),
    ("reference-key", lambda i: i["reference"].update(c2=[0, 0, 0]), "witness.input.reference.c2", "not a field"),
    ("negative-frequency", lambda i: i["reference"]["w"].__setitem__(0, -0.1), "witness.input.reference.w[0]",
     "must lie in"),
    ("design", lambda i: i["design"]["gains"].update(k_eta=0.5), "witness.input.design", "claim's design"),
    ("design-garbage", lambda i: i.update(design={"type": "nope"}), "witness.input.design", "written by the suite"),
    ("input-extra", lambda i: i.update(mode="human"), "witness.input.mode", "not a field"),
]


@pytest.mark.parametrize("name,edit,field,rule", THM1, ids=[g[0] for g in THM1])
def test_thm1_premise_and_domain(genuine, name, edit, field, rule):
    _refused(_forge(genuine, "thm1.autonomy", lambda d: edit(d["witness"]["input"])), field, rule)


FIG5 = [
    ("unknown-scenario", lambda i: i.update(scenario="paper-fig9"), "witness.input.scenario", "must be one of"),
    ("designs", lambda i: i.update(designs={}), "witness.input.designs", "must hold the designs"),
    ("t-final", lambda i: i.update(t_final=-1.0), "witness.input.t_final", "must lie in"),
]


@pytest.mark.parametrize("name,edit,field,rule", FIG5, ids=[g[0] for g in FIG5])
def test_fig5_domain(genuine, name, edit, field, rule):
    _refused(_forge(genuine, "fig5.ftppc", lambda d: edit(d["witness"]["input"])), field, rule)


def test_a_claim_hook_runs_after_the_generic_rules(genuine):
    from dataclasses import replace
    seen = []
    c = replace(get_claim("plant.energy-decay"), validate=lambda w: seen.append(w["input"]))
    validate_witness(genuine["plant.energy-decay"], c)
    assert seen == [genuine["plant.energy-decay"]["witness"]["input"]]
    c = replace(c, witness_shape=WitnessShape.of({"claim_id", "input", "extra"}))
    _refused_with(c, genuine["plant.energy-decay"], "witness.extra", "is missing")


def _refused_with(c, doc, field, rule):
    with pytest.raises(WitnessError) as info:
        validate_witness(doc, c)
    assert info.value.field == field and rule in info.value.rule


# -- the CLI: exit codes and one line -----------------------------------------------------------

CLI_FORGED = [
    ("thm1.autonomy", lambda d: d["witness"]["input"]["V0"].__setitem__(1, 2.0), "witness.input.V0"),
    ("thm1.autonomy", lambda d: d["witness"]["input"]["eta0"].__setitem__(0, 50.0), "witness.input.eta0"),
    ("thm3.invariance/P_a3", lambda d: d["witness"].update(scenario="paper-fig3-pa1"), "witness.scenario"),
    ("thm3.invariance/P_a3", lambda d: d["witness"]["variant"].update(name="global-clock"), "witness.variant.name"),
    ("fig5.ftppc", lambda d: d.update(claim_id="fig5.nope"), "claim_id"),
]


@pytest.mark.slow
@pytest.mark.parametrize("cid,edit,field", CLI_FORGED, ids=["V0", "eta0", "scenario", "variant", "claim-id"])
def test_cli_refuses_forged_witnesses_with_exit_2_and_one_line(genuine, tmp_path, cid, edit, field):
    out = _cli("replay", str(_write(tmp_path, _forge(genuine, cid, edit))))
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr and out.stdout == ""
    assert lines[0].startswith(f"usv-verify: error: witness field {field!r}: "), lines[0]


@pytest.mark.slow
def test_cli_a_well_formed_witness_that_does_not_reproduce_exits_1(genuine, tmp_path):
    doc = _forge(genuine, "plant.energy-decay", lambda d: d["witness"].update(input=[0.1, 0.0, 0.0]))
    out = _cli("replay", str(_write(tmp_path, doc)))
    assert out.returncode == 1, out.stdout + out.stderr
    assert out.stdout.startswith("plant.energy-decay: not-refuted [sampled]: replayed: the witness no longer fails")


def test_cli_not_json_exits_2(tmp_path):
    out = _cli("replay", str(_write(tmp_path, "{not json")))
    assert out.returncode == 2 and "is not JSON" in out.stderr and len(out.stderr.strip().splitlines()) == 1
