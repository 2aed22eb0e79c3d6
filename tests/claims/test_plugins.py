"""Claim plugins (usv_verify.claims.plugins): a user's claims run through claims, check, replay and the gate,
from ``--plugin`` (a file or a module) and from an installed package's ``usv_verify.claims`` entry point;
bad plugins exit 2 with one line; worker processes load the parent's plugins."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from usv_verify.cli import check as check_cmd
from usv_verify.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "plugins" / "my_claims.py"
EXAMPLE_ID = "example.coast-down"

#: a claim of a plugin, ``{body}`` its check's return expression (``ctx`` in scope)
_PLUGIN = textwrap.dedent('''
    from usv_verify.claims.registry import Method, claim, register_group
    from usv_verify.verdicts import CheckResult, Strength, Verdict

    GROUP = register_group("tests", "Plugin claims of the tests")

    def outcome(claim_id, x):
        """Falsified when x is negative (a witness carrying x), else not-refuted."""
        if x < 0:
            return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, strength=Strength.SAMPLED,
                               summary=f"x = {{x}} < 0", witness={{"claim_id": claim_id, "input": [x]}})
        return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                           summary=f"x = {{x}} >= 0", evidence={{"n_cases": 1, "distribution": "one value"}})

    @claim(id="{cid}", group=GROUP, source="tests", statement="x >= 0", method=Method.SIMULATION,
           expected="not-refuted", gated=True, replay=lambda w: outcome("{cid}", w["input"][0]))
    def check(ctx):
        return outcome(ctx.claim_id, {x})
''')


def _plugin_file(folder: Path, name: str, cid: str, x: float = 1.0) -> Path:
    path = folder / f"{name}.py"
    path.write_text(_PLUGIN.format(cid=cid, x=x))
    return path


def _cli(*argv, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    full = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-m", "usv_verify.cli", *map(str, argv)], cwd=ROOT, env=full,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def clean_registry():
    """The registry, the report sections and the plugin record as they were before the test."""
    from usv_verify.claims import plugins
    from usv_verify.claims.registry import GROUPS, REGISTRY
    state = (list(REGISTRY._entries), dict(REGISTRY._claims), REGISTRY._pending)
    groups, loaded, modules = dict(GROUPS), dict(plugins._LOADED), dict(plugins._MODULES)
    mods = set(sys.modules)
    yield REGISTRY
    REGISTRY._entries, REGISTRY._claims, REGISTRY._pending = state
    GROUPS.clear()
    GROUPS.update(groups)
    for d, saved in ((plugins._LOADED, loaded), (plugins._MODULES, modules)):
        d.clear()
        d.update(saved)
    for m in set(sys.modules) - mods:
        if m.startswith(("usv_verify_plugin_", "tinyplug")):
            del sys.modules[m]


def _installed_package(site: Path) -> Path:
    """A package ``tinyplug`` with an entry point, as pip would leave it in ``site`` (a ``.dist-info``
    with ``entry_points.txt``, which is what importlib.metadata reads)."""
    pkg = site / "tinyplug"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "claims.py").write_text(textwrap.dedent('''
        import numpy as np
        from usv_verify.claims.registry import Method, claim
        from usv_verify.model.plant import rotation
        from usv_verify.verdicts import CheckResult, Verdict

        @claim(id="tiny.rotation-det", group="plant", source="tinyplug", method=Method.LINEARIZATION,
               statement="det J(phi) = 1 on a grid of headings", expected="not-refuted", gated=True)
        def check(ctx):
            phis = np.linspace(-np.pi, np.pi, 101)
            err = max(abs(np.linalg.det(rotation(p)) - 1.0) for p in phis)
            verdict = Verdict.NOT_REFUTED if err < 1e-12 else Verdict.FALSIFIED
            return CheckResult(claim_id=ctx.claim_id, verdict=verdict, summary=f"max |det J - 1| = {err:.2e}",
                               evidence={"n_cases": len(phis)}, witness=None if err < 1e-12 else {"err": err})
    '''))
    info = site / "tinyplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tinyplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[usv_verify.claims]\ntiny = tinyplug.claims\n")
    return site


# -- the example and an installed package, end to end ---------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("scheduler", [None, "processes"])
def test_the_example_claim_runs_through_claims(scheduler):
    extra = ["--scheduler", scheduler] if scheduler else []
    r = _cli("claims", "--plugin", "examples/plugins/my_claims.py", "--only", "example", "--profile", "quick",
             "--json", *extra)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    (c,) = doc["claims"]
    assert c["id"] == EXAMPLE_ID and c["gated"] and c["verdict"] == c["expected"] == "not-refuted", c
    assert doc["unexpected"] == [] and c["evidence"]["n_cases"] >= 200


def test_the_example_claim_is_falsified_on_a_weakly_damped_plant(monkeypatch, clean_registry):
    """Planted: with a fifth of CyberShip II's damping the vessel keeps more than half its energy after 60 s;
    the witness replays."""
    from usv_verify.claims.plugins import load_plugin
    from usv_verify.claims.registry import run_claim
    from usv_verify.model import plant
    assert load_plugin(str(EXAMPLE)) == [EXAMPLE_ID]
    assert run_claim(EXAMPLE_ID, "quick").result.verdict.value == "not-refuted"
    monkeypatch.setattr(plant, "CYBERSHIP2", plant.CYBERSHIP2.scaled(damping=0.2))
    result = run_claim(EXAMPLE_ID, "quick").result
    assert result.verdict.value == "falsified" and result.evidence["worst_energy_kept"] > 0.5, result.summary
    assert clean_registry[EXAMPLE_ID].replay(result.witness).verdict.value == "falsified"


@pytest.fixture(scope="module")
def full_gate(tmp_path_factory):
    """One ``check --profile quick`` (the whole gate, about 20 s) with the example plugin and the installed
    package on PYTHONPATH (loaded without being named)."""
    site = _installed_package(tmp_path_factory.mktemp("site"))
    r = _cli("check", "--plugin", EXAMPLE, "--profile", "quick", "--json",
             env={"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])})
    return r, json.loads(r.stdout) if r.stdout.strip() else None


@pytest.mark.slow
def test_check_gates_the_example_claim(full_gate):
    r, doc = full_gate
    assert r.returncode == (0 if doc["passed"] else 1), r.stderr
    rows = {c["id"]: c for c in doc["claims"]}
    assert rows[EXAMPLE_ID]["verdict"] == rows[EXAMPLE_ID]["expected"] == "not-refuted"
    assert EXAMPLE_ID not in {m["id"] for m in doc["mismatches"] + doc["undecided"]}
    assert doc["checked"] == len(doc["claims"]) and len(doc["claims"]) > 2  # the paper's gated claims too


@pytest.mark.slow
def test_check_loads_an_installed_package_by_its_entry_point(full_gate):
    r, doc = full_gate
    rows = {c["id"]: c for c in doc["claims"]}
    assert rows["tiny.rotation-det"]["verdict"] == "not-refuted", rows.get("tiny.rotation-det")
    assert "tiny.rotation-det" not in {m["id"] for m in doc["mismatches"]}
    assert list(rows).index("tiny.rotation-det") < list(rows).index(EXAMPLE_ID)  # entry points, then --plugin


@pytest.mark.slow
def test_an_installed_package_is_listed_without_plugin_and_gone_without_its_path(tmp_path):
    site = _installed_package(tmp_path / "site")
    r = _cli("claims", "--list", "--only", "tiny", env={"PYTHONPATH": str(site)})
    assert r.returncode == 0 and r.stdout.split()[0] == "tiny.rotation-det", r.stderr
    r = _cli("claims", "--list", "--only", "tiny")
    assert r.returncode == 2 and "matches no claim" in r.stderr


# -- the gate fails on a plugin claim; replay --------------------------------------------------------


def _only(prefix: str, monkeypatch):
    """``check`` on the gated claims whose id starts with ``prefix`` only (not the paper's 20 s)."""
    gated = check_cmd.gated_claims
    monkeypatch.setattr(check_cmd, "gated_claims", lambda configs: [c for c in gated(configs)
                                                                    if c.id.startswith(prefix)])


def test_a_plugin_claim_that_mismatches_its_expectation_fails_the_gate(tmp_path, capsys, monkeypatch,
                                                                       clean_registry):
    _only("fault.", monkeypatch)
    ok = _plugin_file(tmp_path, "holds", "fault.holds", x=1.0)
    bad = _plugin_file(tmp_path, "planted", "fault.planted", x=-1.0)  # falsified, expected not-refuted
    assert main(["check", "--plugin", str(ok), "--profile", "quick", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["passed"] and [c["id"] for c in doc["claims"]] == ["fault.holds"]
    assert main(["check", "--plugin", str(ok), "--plugin", str(bad), "--profile", "quick", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert [m["id"] for m in doc["mismatches"]] == ["fault.planted"]
    assert doc["mismatches"][0]["expected"] == "not-refuted" and doc["mismatches"][0]["verdict"] == "falsified"


@pytest.mark.slow
def test_a_plugin_claims_witness_replays_with_its_plugin(tmp_path, capsys, clean_registry):
    bad = _plugin_file(tmp_path, "planted", "fault.planted", x=-2.5)
    out = tmp_path / "w"
    assert main(["claims", "--plugin", str(bad), "--only", "fault", "--profile", "quick", "--witness-dir",
                 str(out)]) == 0
    (witness,) = out.glob("*.json")
    capsys.readouterr()
    r = _cli("replay", witness)  # without its plugin the claim is unknown
    assert r.returncode == 2 and "fault.planted" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert main(["replay", "--plugin", str(bad), str(witness)]) == 0
    assert capsys.readouterr().out.startswith("fault.planted: falsified")


# -- bad plugins: exit 2, one line naming the value, the registry unchanged ----------------------------------


BAD = {
    "missing-file": ("nope.py", None, "no such file"),
    "not-python": ("notes.txt", "x = 1\n", "is not a .py file"),
    "missing-module": ("no_such_plugin_module_xyz", None, "no module named 'no_such_plugin_module_xyz'"),
    "import-error": ("boom.py", "import math\nx = 1 / 0\n", "failed to import: ZeroDivisionError: division by zero "
                                                            "(boom.py, line 2)"),
    "syntax-error": ("syn.py", "def f(:\n", "failed to import: SyntaxError"),
    "duplicate-id": ("dup.py", _PLUGIN.format(cid="plant.J-orthogonal", x=1.0),
                     "claim id 'plant.J-orthogonal' is already registered (by usv_verify.claims.plant_claims)"),
    "bad-group": ("grp.py", _PLUGIN.format(cid="x.y", x=1.0).replace("group=GROUP", 'group="nope"'),
                  "group='nope' is invalid: must be one of ['definitions'"),
    "renamed-section": ("sec.py", 'from usv_verify.claims.registry import register_group\n'
                                  'register_group("plant", "My plant")\n',
                        "register_group(key)='plant' is invalid: is already the report section"),
    "no-claim": ("empty.py", "x = 1\n", "imported, but it registered no claim"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_plugin_exits_2_with_one_line_naming_it(case, tmp_path, capsys, clean_registry):
    from usv_verify.claims.registry import GROUPS
    name, text, expect = BAD[case]
    value = name
    if text is not None or name.endswith(".py"):
        value = str(tmp_path / name)
        if text is not None:
            Path(value).write_text(text)
    n, groups = len(clean_registry), dict(GROUPS)
    assert main(["claims", "--plugin", value, "--list"]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("usv-verify: error:") and "Traceback" not in cap.err, cap.err
    assert "--plugin" in lines[0] and repr(value) in lines[0] and expect in lines[0], lines[0]
    assert cap.out == ""
    assert len(clean_registry) == n and GROUPS == groups  # a refused plugin leaves nothing behind


def test_a_missing_plugin_file_is_refused_before_any_heavy_import(tmp_path):
    best = float("inf")
    for _ in range(3):  # a shared, noisy machine: the best of three
        t0 = time.perf_counter()
        r = _cli("check", "--plugin", tmp_path / "nope.py", "--profile", "quick")
        best = min(best, time.perf_counter() - t0)
        assert r.returncode == 2 and "nope.py" in r.stderr and "no such file" in r.stderr, r.stderr
        if best < 1.5:
            break
    assert best < 1.5, f"{best:.2f} s"


def test_every_command_that_reads_claims_takes_plugin(tmp_path, capsys):
    for cmd in (["claims"], ["check"], ["report"], ["replay", "w.json"], ["certify", "w.json"]):
        assert main([*cmd, "--plugin", str(tmp_path / "nope.py")]) == 2, cmd
        assert "argument --plugin" in capsys.readouterr().err, cmd


# -- the loader -------------------------------------------------------------------------------------------


def test_loading_is_idempotent_and_recorded(tmp_path, clean_registry):
    from usv_verify.claims import plugins
    path = _plugin_file(tmp_path, "once", "once.claim")
    n = len(clean_registry)
    assert plugins.load_plugin(str(path)) == ["once.claim"]
    assert plugins.load_plugin(str(tmp_path / "." / "once.py")) == ["once.claim"]  # the same file: not again
    assert len(clean_registry) == n + 1 and plugins.loaded()[-1] == str(path.resolve())
    assert clean_registry["once.claim"].group == "tests"
    from usv_verify.cli.common import PLUGIN_GROUP
    assert PLUGIN_GROUP == plugins.ENTRY_POINT_GROUP


def test_two_plugins_with_the_same_id_name_the_first(tmp_path, clean_registry):
    from usv_verify.claims.plugins import PluginError, load_plugin
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = _plugin_file(tmp_path / "a", "same", "same.id")
    load_plugin(str(first))
    with pytest.raises(PluginError, match=r"'same.id' is already registered \(by plugin '.*a/same.py'\)"):
        load_plugin(str(_plugin_file(tmp_path / "b", "same", "same.id")))


def test_register_group_validates_its_key_and_title(clean_registry):
    from usv_verify.claims.registry import GROUPS, register_group
    from usv_verify.errors import InvalidParameter
    assert register_group("mine", "My claims") == "mine" and list(GROUPS)[-1] == "mine"
    assert register_group("mine", "My claims") == "mine"  # again, same title: nothing changes
    assert register_group("plant", GROUPS["plant"]) == "plant"
    for key, title in (("mine", "Other title"), ("plant", "My plant"), ("Bad Key", "t"), ("other", "t"),
                       ("x" * 40, "t"), ("ok", ""), ("ok", "two\nlines"), (3, "t")):
        with pytest.raises(InvalidParameter):
            register_group(key, title)


def test_the_errors_survive_the_trip_from_a_worker_process():
    import pickle

    from usv_verify.claims.plugins import PluginError
    from usv_verify.claims.registry import DuplicateClaim
    err = pickle.loads(pickle.dumps(PluginError("--plugin 'x.py'", "no such file")))
    assert (err.where, err.problem, str(err)) == ("--plugin 'x.py'", "no such file", "--plugin 'x.py': no such file")
    assert pickle.loads(pickle.dumps(DuplicateClaim("a.b"))).claim_id == "a.b"


def test_an_entry_point_naming_an_attribute_is_refused():
    from importlib.metadata import EntryPoint

    from usv_verify.claims.plugins import PluginError, load_entry_points
    with pytest.raises(PluginError, match=r"entry point 'x = pkg.mod:setup' .*must name a module"):
        load_entry_points([EntryPoint(name="x", value="pkg.mod:setup", group="usv_verify.claims")])


# -- worker processes -----------------------------------------------------------------------------------

_WORKERS = textwrap.dedent('''
    import json, multiprocessing, sys
    from concurrent.futures import ProcessPoolExecutor
    from usv_verify.claims.parallel import run_claims_parallel
    from usv_verify.claims.plugins import load_plugins
    from usv_verify.claims.registry import claim_ids
    from usv_verify.sim.executor import make_pool, stop_pool

    load_plugins([sys.argv[1]], entry_points=False)
    ids = ["example.coast-down", "plant.C-skew"]
    out = {}
    spawn, fork = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")), make_pool(2)
    for name, pool in (("spawn", spawn), ("fork", fork)):
        runs, _ = run_claims_parallel(ids, "quick", pool=pool)
        out[name] = [[r.claim.id, r.result.verdict.value] for r in runs]
    for pool in (spawn, fork):
        stop_pool(pool, abandon=False)
    fresh = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    # planted: a spawned worker handed no plugins does not know the claim
    out["planted"] = "example.coast-down" in fresh.submit(claim_ids).result()
    stop_pool(fresh, abandon=False)
    print(json.dumps(out))
''')


@pytest.mark.slow
def test_worker_processes_load_the_parents_plugins():
    r = subprocess.run([sys.executable, "-c", _WORKERS, str(EXAMPLE)], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    expected = [["example.coast-down", "not-refuted"], ["plant.C-skew", "not-refuted"]]
    assert out["spawn"] == expected and out["fork"] == expected, out
    assert out["planted"] is False, out
