"""The package's architecture: layers with one-way imports, no import cycles, short functions.

Every import statement of ``usv_verify`` counts, deferred ones (inside functions) included. The
layers, lowest first (``LAYERS``): the flat base modules, the model of the paper, simulation,
scenarios, analyses, claims, output, and the CLI on top. A module may import its own layer (without
a cycle) and the layers below it, never one above; beyond the layers, ``FORBIDDEN`` names imports a
layer may not make although they go down (output draws the report from its results document alone, so
it imports neither claims nor analyses). The checkers are plain functions of ``{module: source}`` so
that the tests below can show them failing on planted faults.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "usv_verify"
MAX_FUNCTION_LINES = 150
MAX_FLAT_MODULES = 6  # beside cli.py and __init__.py

#: layer of each module, by the longest matching prefix (lowest first)
LAYERS: dict[str, int] = {
    "usv_verify": 0,  # the root __init__: __version__ only, imports nothing of the package
    "usv_verify.errors": 0,
    "usv_verify.verdicts": 0,
    "usv_verify.profiles": 0,
    "usv_verify._validate": 0,
    "usv_verify._fast": 0,
    "usv_verify._json": 0,
    "usv_verify.model": 1,
    "usv_verify.sim": 2,
    "usv_verify.scenarios": 3,
    "usv_verify.analyses": 4,
    "usv_verify.claims": 5,
    "usv_verify.output": 6,
    "usv_verify.cli": 7,
}
LAYER_NAMES = ("base", "model", "simulation", "scenarios", "analyses", "claims", "output", "cli")
#: (importing package, packages it must not import) beyond the layers (pyproject.toml's "forbidden"
#: import-linter contract): the report page is drawn from the results document alone
#: (usv_verify.claims.session makes it), so output reads no claim object and runs no analysis. Direct imports
#: suffice: every other package output may import is below analyses, which the layers keep from importing up.
FORBIDDEN: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("usv_verify.output", ("usv_verify.claims", "usv_verify.analyses")),
)


def package_sources(root: Path = PACKAGE_DIR) -> dict[str, str]:
    """``{dotted module name: source}`` of every module under ``root`` (packages as their __init__)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path.read_text(encoding="utf-8")
    return out


def _is_package(name: str, modules: dict[str, str]) -> bool:
    return any(m.startswith(name + ".") for m in modules)


def import_edges(modules: dict[str, str]) -> dict[str, set[str]]:
    """Every module of the package each module imports (all import statements, at any depth)."""
    edges: dict[str, set[str]] = {m: set() for m in modules}
    for mod, src in modules.items():
        pkg = mod if _is_package(mod, modules) else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(src)):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                subs = [f"{source}.{a.name}" for a in node.names]
                # names that are all submodules import those; any other name imports the module itself
                targets = subs if all(t in modules for t in subs) else [source] + subs
            for t in targets:
                if t in modules and t != mod:
                    edges[mod].add(t)
    return edges


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def layer_of(module: str) -> int:
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len, default=None)
    if best is None:
        raise KeyError(f"{module} is in no layer: add it to LAYERS")
    return LAYERS[best]


def upward_imports(edges: dict[str, set[str]]) -> list[str]:
    """``"a (layer) -> b (layer)"`` for every import of a higher layer."""
    bad = []
    for a, targets in sorted(edges.items()):
        for b in sorted(targets):
            la, lb = layer_of(a), layer_of(b)
            if lb > la:
                bad.append(f"{a} ({LAYER_NAMES[la]}) -> {b} ({LAYER_NAMES[lb]})")
    return bad


def _under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def forbidden_imports(edges: dict[str, set[str]], rules=FORBIDDEN) -> list[str]:
    """``"a -> b"`` for every import of a package that ``rules`` forbids ``a``'s package to import."""
    bad = []
    for a, targets in sorted(edges.items()):
        for source, banned in rules:
            if _under(a, source):
                bad += [f"{a} -> {b}" for b in sorted(targets) if any(_under(b, p) for p in banned)]
    return bad


def long_functions(modules: dict[str, str], limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``"module.qualname: N lines"`` of every function or method longer than ``limit`` lines."""
    out = []
    for mod, src in modules.items():
        def walk(node, prefix):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = child.end_lineno - child.lineno + 1
                    if n > limit:
                        out.append(f"{mod}.{prefix}{child.name}: {n} lines")
                    walk(child, f"{prefix}{child.name}.")
                elif isinstance(child, ast.ClassDef):
                    walk(child, f"{prefix}{child.name}.")
                else:
                    walk(child, prefix)
        walk(ast.parse(src), "")
    return out


# -- the package ------------------------------------------------------------------------------------
SOURCES = package_sources()
EDGES = import_edges(SOURCES)


def test_the_import_graph_is_read_from_every_module():
    assert len(SOURCES) > 40
    # deferred imports count: the CLI imports the report inside its command functions
    assert "usv_verify.output.report" in EDGES["usv_verify.cli.report"]
    assert "usv_verify.sim.compiled" in EDGES["usv_verify.sim.simulator"]


def test_no_import_cycles():
    assert find_cycles(EDGES) == []


def test_no_import_goes_up_a_layer():
    assert upward_imports(EDGES) == []


def test_output_imports_neither_claims_nor_analyses():
    assert forbidden_imports(EDGES) == []


def test_every_module_is_in_a_layer():
    for mod in SOURCES:
        layer_of(mod)


def test_the_root_package_imports_nothing_of_its_own():
    assert EDGES["usv_verify"] == set()


def test_at_least_four_subpackages_and_few_flat_modules():
    subpackages = [p.name for p in PACKAGE_DIR.iterdir() if (p / "__init__.py").is_file()]
    assert len(subpackages) >= 4, subpackages
    flat = sorted(p.name for p in PACKAGE_DIR.glob("*.py") if p.name not in ("__init__.py", "cli.py"))
    assert len(flat) <= MAX_FLAT_MODULES, flat


def test_no_function_over_150_lines():
    assert long_functions(SOURCES) == []


# -- the checkers fail on planted faults ------------------------------------------------------------
def test_a_planted_upward_import_is_caught():
    planted = dict(SOURCES)
    planted["usv_verify.model.plant"] += "\n\ndef _late():\n    from usv_verify.claims import registry\n"
    assert upward_imports(import_edges(planted)) == [
        "usv_verify.model.plant (model) -> usv_verify.claims.registry (claims)",
    ]


@pytest.mark.slow
def test_a_planted_import_of_claims_or_analyses_in_output_is_caught():
    planted = dict(SOURCES)
    planted["usv_verify.output.render"] += "\n\ndef _late():\n    from usv_verify.claims import session\n"
    planted["usv_verify.output.page"] += "\n\ndef _later():\n    from .. import analyses\n"
    assert forbidden_imports(import_edges(planted)) == [
        "usv_verify.output.page -> usv_verify.analyses",
        "usv_verify.output.render -> usv_verify.claims.session",
    ]
    assert upward_imports(import_edges(planted)) == []  # downward imports: the layers alone allow them


def test_a_planted_deferred_cycle_is_caught():
    planted = dict(SOURCES)
    planted["usv_verify.sim.compiled"] += "\n\ndef _late():\n    from . import simulator\n"
    cycles = find_cycles(import_edges(planted))
    assert ["usv_verify.sim.compiled", "usv_verify.sim.simulator"] in cycles


def test_relative_imports_resolve_from_packages_and_modules():
    mods = {"pkg": "from .a import x\n", "pkg.a": "from . import b\n", "pkg.b": "def f():\n    from .a import x\n",
            "pkg.sub": "", "pkg.sub.c": "from ..a import y\nfrom . import d, VERSION\n", "pkg.sub.d": ""}
    edges = import_edges(mods)
    assert edges["pkg"] == {"pkg.a"}
    assert edges["pkg.a"] == {"pkg.b"}
    assert edges["pkg.sub.c"] == {"pkg.a", "pkg.sub", "pkg.sub.d"}
    assert find_cycles(edges) == [["pkg.a", "pkg.b"]]


def test_a_planted_long_function_is_caught():
    src = "class K:\n    def f(self):\n" + "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    assert long_functions({"m": src}) == [f"m.K.f: {MAX_FUNCTION_LINES + 1} lines"]
    assert long_functions({"m": "def g():\n" + "    pass\n" * (MAX_FUNCTION_LINES - 1)}) == []


@pytest.mark.parametrize("name", ["usv_verify.model.performance.FixedTimeEnvelope", "usv_verify.errors.InvalidParameter"])
def test_former_public_paths_still_import(name):
    import importlib

    mod, attr = name.rsplit(".", 1)
    assert getattr(importlib.import_module(mod), attr) is not None
