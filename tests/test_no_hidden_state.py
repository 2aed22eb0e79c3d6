"""Issue 16.4: import does no work beyond importing code, the CLI sets no global, and the package reads no
environment variable (the edge does: the CLI and the repository's conftest.py).

Each check is shown able to fail: the same probe reports the planted case (a registry read at import, a
global rebound by a command, an environment read inside the package).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from _marks import slow

PACKAGE = Path(__file__).resolve().parents[1] / "usv_verify"

#: the opens the interpreter makes to import code are left out; everything else is recorded (numba's
#: cache-folder probe, which njit(cache=True) made some 40 times per import, included)
_PROBE = textwrap.dedent("""
    import json, sys
    opened = []
    def hook(event, args):
        if event == "open" and isinstance(args[0], str):
            path, mode = args[0], args[1]
            if path.endswith((".py", ".pyc", ".so", ".pth", ".zip")):
                return
            if path.startswith(("/proc/", "/sys/", "/dev/")) or "site-packages" in path or "/lib/python" in path:
                return
            opened.append(path)
    sys.addaudithook(hook)
    import usv_verify.claims, usv_verify.cli, usv_verify.output.report  # noqa: E401
    PLANT
    from usv_verify.claims.registry import REGISTRY
    print(json.dumps({"opened": opened, "pending": REGISTRY._pending,
                      "pyplot": "matplotlib.pyplot" in sys.modules}))
""")


def _probe(plant: str = "") -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE.replace("PLANT", plant)], capture_output=True, text=True,
                         timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_reads_no_data_file_and_builds_no_claim_from_data():
    got = _probe()
    ours = [p for p in got["opened"] if str(PACKAGE) in p]
    assert ours == [], ours  # no scenario file read, no temporary file made in sim/__pycache__
    assert got["pending"] > 0  # the shipped scenarios' claims are built when the registry is first read
    assert not got["pyplot"]  # python-control (which imports pyplot) is imported on first use


@slow
def test_the_probe_sees_pyplot_imported_at_import():
    assert _probe("import control")["pyplot"]  # planted: the module-level `import control` margins had


@slow
def test_the_probe_sees_numbas_cache_probe_at_decoration():
    # planted: what njit(cache=True) did for every kernel function at import
    got = _probe("import usv_verify.sim.compiled as c; c._enable_disk_cache()")
    assert any("__pycache__" in p for p in got["opened"]), got["opened"]


@slow
def test_the_probe_sees_a_registry_read_at_import():
    got = _probe("len(usv_verify.claims.REGISTRY)")  # planted: what a module-level loop over the files did
    assert any(p.endswith("paper-fig3-pa1.toml") for p in got["opened"]) and got["pending"] == 0


def _module_globals() -> dict[str, dict[str, int]]:
    import importlib
    import pkgutil

    import usv_verify
    out = {}
    for info in pkgutil.walk_packages(usv_verify.__path__, "usv_verify."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        out[info.name] = {k: id(v) for k, v in vars(mod).items() if not k.startswith("__")}
    return out


def _rebound(before: dict, after: dict) -> list[str]:
    return [f"{m}.{k}" for m, names in after.items() for k, i in names.items() if before.get(m, {}).get(k, i) != i]


def test_a_cli_run_rebinds_no_module_global(tmp_path, capsys):
    from usv_verify.claims import REGISTRY
    from usv_verify.cli import main
    from usv_verify.sim import compiled

    len(REGISTRY)
    before = _module_globals()
    assert main(["claims", "--profile", "quick", "--only", "sym.eq26-ev", "--only", "lemma1.literal/P_a1",
                 "--scheduler", "serial", "--witness-dir", str(tmp_path)]) == 0
    capsys.readouterr()
    assert _rebound(before, _module_globals()) == []
    assert compiled.current_preference() is None
    # the probe catches a rebinding (planted: a module-level name rebound at run time)
    from usv_verify.scenarios import safe_set
    saved = safe_set.in_safe_set
    try:
        safe_set.in_safe_set = lambda *a: None
        assert _rebound(before, _module_globals()) == ["usv_verify.scenarios.safe_set.in_safe_set"]
    finally:
        safe_set.in_safe_set = saved


def _environment_reads(tree: ast.AST) -> list[int]:
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in ("environ", "getenv") and \
                isinstance(node.value, ast.Name) and node.value.id == "os":
            lines.append(node.lineno)
    return lines


def test_the_package_reads_the_environment_only_at_the_cli_edge():
    """``os.environ``/``os.getenv`` appear only in ``usv_verify/cli`` (the edge) and in ``profiles``'s
    explicitly-called :func:`profile_from_environment` (for the pytest edge)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("cli/"):
            continue
        lines = _environment_reads(ast.parse(path.read_text(encoding="utf-8")))
        if lines:
            found[rel] = lines
    assert set(found) <= {"profiles.py"}, found
    src = (PACKAGE / "profiles.py").read_text(encoding="utf-8")
    fn = next(n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.FunctionDef)
              and n.name == "profile_from_environment")
    assert all(fn.lineno <= ln <= fn.end_lineno for ln in found.get("profiles.py", [])), found
    # the scan catches a read (planted)
    assert _environment_reads(ast.parse("import os\nx = os.environ.get('USV_VERIFY_ENGINE')\n")) == [2]


def _engine_in_worker(budget, engine) -> str:
    from usv_verify.claims.context import RunContext
    from usv_verify.sim.compiled import requested_engine
    with RunContext(budget=budget, engine=engine).simulating():
        return requested_engine()


@slow
def test_a_worker_process_prefers_the_engine_of_its_parent():
    """The engine reaches a worker process as a value (a worker does not inherit the parent's block)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from usv_verify.claims.context import RunContext
    from usv_verify.profiles import get_budget
    from usv_verify.sim.compiled import preferred_engine

    ctx = RunContext(budget=get_budget("quick"))  # engine None: whatever the enclosing block prefers
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        with preferred_engine("numpy"):
            assert pool.submit(_engine_in_worker, *ctx.worker_args()).result() == "numpy"
            # planted: a worker handed no engine runs whatever its options say
            assert pool.submit(_engine_in_worker, ctx.budget, None).result() == "auto"
