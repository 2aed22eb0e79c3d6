"""Claims on a user's scenario file: every paper family, no silent key, expectations, ids.

The family list comes from the registry (never hard-coded): a family added to the paper's claims
without a scenario-file counterpart fails :func:`test_every_paper_family_has_a_user_counterpart`,
and is still reported (inconclusive) rather than dropped.
"""

from __future__ import annotations

import json

import pytest

from usv_verify.claims import REGISTRY
from usv_verify.claims.registry import Claim, ClaimRun, Method, execute
from usv_verify.claims.user_claims import (all_claims, builder_for, config_claims, family_of, paper_families,
                                           provided_families, unexpected, user_claims)
from usv_verify.profiles import get_budget
from usv_verify.scenarios.config import load_scenario
from usv_verify.scenarios.shipped import scenario_text
from usv_verify.verdicts import CheckResult, Strength, Verdict

QUICK = get_budget("quick")


def _text(name: str = "mine", **edits) -> str:
    """paper-fig3-pa1 under another name, horizon 10 s (> T = 9.18 s, cheap), with ``old=new`` edits."""
    text = scenario_text("paper-fig3-pa1").replace('name = "paper-fig3-pa1"', f'name = "{name}"')
    text = text.replace("t_final = 30.0   # s", "t_final = 10.0   # s")
    for old, new in edits.values():
        assert old in text, old
        text = text.replace(old, new)
    return text


def _cfg(name: str = "mine", **edits):
    return load_scenario(_text(name, **edits))


def _run(cfg, family: str) -> CheckResult:
    c = next(c for c in config_claims(cfg) if c.id == f"{family}/{cfg.scenario.name}")
    r = execute(c, QUICK)
    assert r.result.claim_id == c.id
    return r.result


def test_every_paper_family_has_a_user_counterpart():
    fams = paper_families()
    assert len(fams) >= 40  # the registry has many families; computed, not listed here
    cfg = _cfg()
    missing = [f for f in fams if builder_for(f) is None and f not in provided_families(cfg)]
    assert not missing, missing
    ids = [c.id for c in config_claims(_cfg())]
    assert len(ids) == len(set(ids))
    assert {i.split('/')[0] for i in ids} >= set(fams)
    assert all(i.endswith("/mine") for i in ids)


def test_a_family_without_a_counterpart_is_reported_not_dropped(monkeypatch):
    """Planted: a new registry family with no builder still appears, inconclusive with the reason."""
    fake = Claim(id="zz.new-family", source="test", statement="new", method=Method.PROPERTY,
                 check=lambda b: None, expected=Verdict.NOT_REFUTED)
    import usv_verify.claims.user_claims as uc
    monkeypatch.setattr(uc, "REGISTRY", {**REGISTRY, fake.id: fake})
    claims = {c.id: c for c in config_claims(_cfg())}
    c = claims["zz.new-family/mine"]
    r = execute(c, QUICK).result
    assert r.verdict is Verdict.INCONCLUSIVE and "no scenario-file counterpart" in r.summary


def test_all_claims_and_only_ids():
    cfg = _cfg()
    ids = [c.id for c in all_claims([cfg])]
    assert set(REGISTRY) <= set(ids)
    assert {c.id for c in user_claims([cfg])} <= set(ids)
    assert len(ids) == len(set(ids))


def test_claims_only_accepts_a_user_id(tmp_path, capsys):
    from usv_verify.cli import main
    f = tmp_path / "mine.toml"
    f.write_text(_text())
    assert main(["claims", "--config", str(f), "--only", "sec4.settling-time/mine", "--list"]) == 0
    assert "sec4.settling-time/mine" in capsys.readouterr().out


def test_gates_only_what_the_file_gates():
    cfg = _cfg()
    gated = {c.family: c.expected for c in config_claims(cfg) if c.gated}
    assert gated == {g.claim: Verdict(g.expected) for g in cfg.gates}
    claims = {c.family: c for c in config_claims(cfg)}
    assert claims["assumption1.nonempty"].expected is Verdict.PROVED
    assert claims["thm1.autonomy"].expected is Verdict.NOT_REFUTED
    assert claims["sym.eq27-28.printed-2k"].expected is Verdict.FALSIFIED  # a printed equation is wrong on any file


def test_unexpected_lists_every_differing_verdict():
    c = Claim(id="x", source="s", statement="s", method=Method.PROPERTY, check=lambda b: None,
              expected=Verdict.NOT_REFUTED)
    runs = [ClaimRun(c, CheckResult(claim_id="x", verdict=v, summary="", evidence={"n_cases": 1},
                                    strength=Strength.RIGOROUS if v is Verdict.PROVED else Strength.NUMERICAL,
                                    witness={} if v is Verdict.FALSIFIED else None), 0.0) for v in Verdict]
    got = unexpected(runs)
    assert [r.result.verdict for r in got] == [v for v in Verdict if v is not Verdict.NOT_REFUTED]
    assert unexpected(runs[:0]) == []


# -- families that do not apply are inconclusive with the reason ---------------------------------


def test_margins_on_a_curved_reference_are_inconclusive_with_the_reason():
    curved = 'c0 = [-1.5, -1.0, 1.3]\nc1 = [0.0, 0.02, 0.0]\nA = [0.05, 0.0, 0.0]\nw = [0.3, 0.0, 0.0]'
    cfg = _cfg(ref=("line = { start = [-1.75, -2.0], heading = 1.3, speed = 0.05 }   # m, rad, m/s", curved),
               init=("offset = [0.01, -0.01, 0.01]", "offset = [0.0, 0.0, 0.0]"))
    r = _run(cfg, "margins.settled")
    assert r.verdict is Verdict.INCONCLUSIVE and "straight line" in r.summary


def test_thm1_with_a_horizon_before_T_is_inconclusive():
    cfg = _cfg(t=("t_final = 10.0   # s", "t_final = 5.0   # s"))
    r = _run(cfg, "thm1.autonomy")
    assert r.verdict is Verdict.INCONCLUSIVE and "settling time" in r.summary


def test_a_reading_not_in_variants_is_reported_not_run():
    cfg = _cfg(v=('clock = ["restart", "global"]', 'clock = ["restart"]'),
               g=('[[gate]]\nclaim = "thm3.invariance.global-clock"\nexpected = "falsified"\n', ""))
    r = _run(cfg, "thm3.invariance.global-clock")
    assert r.verdict is Verdict.INCONCLUSIVE and "[variants]" in r.summary


# -- no silent keys: a file that changes a key changes what the claims run -------------------------

_SIM = 'dt = 0.0025      # s'

#: (edit old -> new, the family whose result must change with it)
KEY_EDITS = {
    "simulation.dt": ((_SIM, "dt = 0.00125      # s"), "thm3.switching"),
    "simulation.t_final": (("t_final = 10.0   # s", "t_final = 11.0   # s"), "thm3.switching"),
    "simulation.control_every": (("control_every = 1", "control_every = 2"), "thm3.switching"),
    "switch.b1": (("b1 = 0.3", "b1 = 0.25"), "thm3.transparency"),
    "switch.b2": (("b2 = 0.45", "b2 = 0.4"), "lemma1.near-b2"),
    "set.upper": (("upper = [-1.0, 0.5, 1.57]", "upper = [-1.05, 0.5, 1.57]"), "assumption1.nonempty"),
    "plant.d23": (("d23 = 7.25", "d23 = 6.0"), "plant.energy-decay"),
    "plant.m11": (("m11 = 25.8", "m11 = 27.0"), "fig5.ftppc"),
    "envelope.eta.lam": (("lam = 0.5\np = 5\nd = 6\n\n[envelope.V]", "lam = 0.6\np = 5\nd = 6\n\n[envelope.V]"),
                         "sec4.settling-time"),
    "controller.k_eta": (("k_eta = 0.3", "k_eta = 0.35"), "v.controller-positive"),
    "controller.l_eta": (("l_eta = 2.0", "l_eta = 2.5"), "fig5.ftppc"),
    "controller.filter.b_bar": (("b_bar = 7.0", "b_bar = 8.0"), "prop1.kappa-nonneg.euler"),
    "reference.line": (("heading = 1.3, speed = 0.05", "heading = 1.3, speed = 0.06"), "fig5.ftppc"),
    "initial.offset": (("offset = [0.01, -0.01, 0.01]", "offset = [0.02, -0.01, 0.01]"), "fig5.ftppc"),
    "human.level": (("level = [1.0, 0.0, 0.0]", "level = [0.5, 0.5, 0.0]"), "thm3.transparency.closed-loop"),
    "human.gain": (("gain = [1.0, 1.0, 0.3]", "gain = [0.8, 1.0, 0.3]"), "thm3.transparency.closed-loop"),
    "actuators.limits": (("[simulation]", "[actuators]\nlimits = [0.6, 0.6, 0.1]\n\n[simulation]"), "fig5.ftppc"),
    "disturbance.constant": (("[simulation]", "[disturbance]\nconstant = [0.2, 0.1, 0.0]\n\n[simulation]"),
                             "fig5.ftppc"),
    "disturbance.amplitude": (("[simulation]", "[disturbance]\namplitude = [0.2, 0.1, 0.0]\nomega = 0.5\n\n"
                                               "[simulation]"), "fig5.ftppc"),
    "controller.form": (('form = "limit-stable"', 'form = "sigma-guard"'), "rem7.finite"),
    "controller.model": (("[controller.filter]", "[controller.model]\nm11 = 27.0\n\n[controller.filter]"),
                         "fig5.ftppc"),
    "switch.dangerous_reading": (('dangerous_reading = "consistent"', 'dangerous_reading = "printed"'),
                                 "thm3.invariance"),
    "variants.blend": (('blend = ["consistent", "printed-eq46"]', 'blend = ["consistent"]'),
                       "thm3.invariance.printed-eq46"),
    "figure": (('figure = "Fig. 3"', 'figure = "Fig. 4"'), "fig5.ppc"),
    "initial.eta0+V0": (("offset = [0.01, -0.01, 0.01]",
                         "eta0 = [-1.74, -2.0, 1.3]\nV0 = [0.05, 0.0, 0.0]"), "fig5.ftppc"),
    "reference.c0+c1+A+w": (("line = { start = [-1.75, -2.0], heading = 1.3, speed = 0.05 }   # m, rad, m/s",
                             "c0 = [-1.75, -2.0, 1.3]\nc1 = [0.0, 0.05, 0.0]\nA = [0.02, 0.0, 0.0]\n"
                             "w = [0.2, 0.0, 0.0]"), "fig5.ftppc"),
    "human.kind": (('kind = "constant"\nlevel = [1.0, 0.0, 0.0]', 'kind = "step"\nlevel = [1.0, 0.0, 0.0]\n'
                    'level2 = [0.0, 1.0, 0.0]\nt_switch = 3.0'), "thm3.transparency.closed-loop"),
}


def _fingerprint(r: CheckResult) -> str:
    ev = {k: v for k, v in r.evidence.items() if k not in ("scenario_file", "seconds")}
    return json.dumps([r.verdict.value, r.summary, ev], sort_keys=True, default=str)


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(KEY_EDITS))
def test_a_changed_key_changes_what_the_claims_run(key):
    edit, family = KEY_EDITS[key]
    base, changed = _run(_cfg(), family), _run(_cfg(e=edit), family)
    assert _fingerprint(base) != _fingerprint(changed), f"{key} did not change {family}"


@pytest.mark.slow
def test_simulation_table_is_recorded_and_used():
    cfg = _cfg(a=(_SIM, "dt = 0.00125      # s"), b=("control_every = 1", "control_every = 2"))
    r = _run(cfg, "thm3.switching")
    assert r.evidence["scenario_file"]["simulation"] == {"t_final": 10.0, "dt": 0.00125, "control_every": 2,
                                                         "control_period": 0.0025}
    first = r.evidence["runs"][0]
    assert (first["dt"], first["control_every"], first["t_final"]) == (0.00125, 2, 10.0)
    inv = next(c for c in config_claims(cfg) if c.id == "thm3.invariance.human-only/mine")
    res = execute(inv, QUICK).result
    assert res.evidence["variant"]["dt"] == 0.00125 and res.evidence["variant"]["control_every"] == 2


@pytest.mark.slow
def test_margins_sample_at_the_files_controller_period():
    cfg = _cfg(a=(_SIM, "dt = 0.00125      # s"))
    r = _run(cfg, "margins.sampled")
    assert [row["h_ms"] for row in r.evidence["sampled"]] == pytest.approx([1.25, 2.5, 5.0])
    assert set(r.evidence["simulations"]) == {"1.25 ms", "2.5 ms", "5 ms"}


# -- planted faults: the file's values decide the verdict ------------------------------------------


@pytest.mark.slow
def test_a_fast_filter_at_the_files_period_makes_kappa_negative():
    """h b_bar = 0.0025 * 500 = 1.25 > 1: the Euler update of eq. 22 overshoots below 0 (found)."""
    assert _run(_cfg(), "prop1.kappa-nonneg.euler").verdict is Verdict.NOT_REFUTED
    r = _run(_cfg(b=("b_bar = 7.0", "b_bar = 500.0")), "prop1.kappa-nonneg.euler")
    assert r.verdict is Verdict.FALSIFIED and "kappa_hat" in r.summary


def test_energy_decay_follows_the_files_damping():
    """CyberShip II's D has an indefinite symmetric part (found); a symmetric positive D is not refuted."""
    assert _run(_cfg(), "plant.energy-decay").verdict is Verdict.FALSIFIED
    sym = _cfg(a=("d23 = 7.25", "d23 = 0.0"), b=("d32 = -0.0313", "d32 = 0.0"))
    assert _run(sym, "plant.energy-decay").verdict is Verdict.NOT_REFUTED


def test_a_file_whose_set_is_unbounded_is_found_not_compact():
    box = ("lower = [-2.0, -2.5, -1.57]", "lower = [-2.0, -2.5, -1.57]")
    cfg = _cfg(a=box, b=("upper = [-1.0, 0.5, 1.57]", "upper = [inf, 0.5, 1.57]"))
    r = _run(cfg, "assumption.compact")
    assert r.verdict is Verdict.FALSIFIED and r.witness["scenario_file"]["name"] == "mine"


# -- every numeric key of the plant, controller, filter and envelope tables (derived from the loader) --

def _derived_keys() -> list[tuple[str, str]]:
    from usv_verify.scenarios import config_tables as C
    keys = [("plant", k) for k in C._VESSEL_FLOATS if k not in ("m32",)]  # m23 = m32 is edited as one pair
    keys += [("controller", k) for k in C._GAIN_KEYS]
    keys += [("controller.filter", k) for k in C._FILTER_KEYS]
    keys += [(f"envelope.{lv}", k) for lv in ("eta", "V") for k in C._FIXED_TIME_KEYS]
    return keys


_PROBES = ("fig5.ftppc", "rem7.guarded-terms-vanish", "prop1.kappa-nonneg", "sec4.settling-time",
           "plant.energy-decay", "v.controller-positive")


def _edit_table_key(text: str, table: str, key: str) -> str:
    """``text`` with ``key`` of ``[table]`` changed to another valid value."""
    import re
    head = f"[{table}]\n"
    start = text.index(head) + len(head)
    end = text.find("\n[", start)
    end = len(text) if end < 0 else end
    body = text[start:end]
    m = re.search(rf"^{re.escape(key)} = ([-0-9.e]+)", body, re.M)
    assert m, (table, key)
    old = m.group(1)
    if key == "p":
        new = "3"
    elif key == "d":
        new = "7"
    elif float(old) == 0.0:
        new = "0.1"
    else:
        new = repr(float(old) * 1.1)
    body = body[:m.start(1)] + new + body[m.end(1):]
    if table == "plant" and key == "m23":
        body = re.sub(r"^m32 = [-0-9.e]+", f"m32 = {new}", body, flags=re.M)
    return text[:start] + body + text[end:]


def _probe(cfg) -> str:
    claims = {c.id: c for c in config_claims(cfg)}
    return json.dumps([_fingerprint(execute(claims[f"{p}/mine"], QUICK).result) for p in _PROBES])


@pytest.mark.slow
def test_every_design_and_vessel_key_changes_what_the_claims_run():
    base = _probe(_cfg())
    silent = []
    for table, key in _derived_keys():
        changed = load_scenario(_edit_table_key(_text(), table, key))
        if _probe(changed) == base:
            silent.append(f"{table}.{key}")
    assert not silent, f"keys that change no claim: {silent}"


def test_a_files_invariance_claims_can_certify_and_the_others_say_they_cannot():
    """``usv-verify certify`` reads ``Claim.certify`` (no side table by claim id): every invariance family of a
    file has one, which strips the embedded file before certifying; nothing else has one."""
    claims = {c.family: c for c in config_claims(_cfg())}
    inv = [f for f, c in claims.items() if "study:invariance" in c.tags]
    assert "thm3.invariance" in inv and "thm3.invariance.saturation" in inv
    assert all(claims[f].certify is not None for f in inv)
    assert all(c.certify is None for f, c in claims.items() if f not in inv)
