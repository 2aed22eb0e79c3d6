"""A deterministic AST mutation harness for the plant, envelope, controller, filter and switch.

Each mutant is one change at one source location of a target module
(``usv_verify/model/{plant,performance,controller,filter,shared}.py``). It is applied
to a copy of the repository (``usv_verify/``, ``tests/``, ``properties/``, ``conftest.py``,
``pyproject.toml``) in a temporary directory, and a fast killer selection of
tests (:data:`KILLERS`, with ``tests/test_mutation_killers*.py`` in front)
runs against the copy with ``python -m pytest -p no:cacheprovider -x -q -n 0``
(``PYTHONPATH`` = the copy, so the copy's package is imported and not the
editable install, checked once per copy; ``USV_VERIFY_ENGINE=numpy``, so the
simulations run the mutated code and not the numba mirror of
``usv_verify/sim/compiled.py``). A failing selection kills the mutant, including a
crash at import or collection time; a passing one lets it survive; one that
runs past its timeout counts as killed by timeout (reported separately).

Usage, from the repository root (see ``docs/mutation.md``)::

    python -m tools.mutate --list
    nice -n 10 python -m tools.mutate --sample 120 --seed 1 --no-extra-killers --out mutation/results-before.json
    nice -n 10 python -m tools.mutate --rerun mutation/results-before.json --out mutation/results.json

Operators (ids are ``FILE:LINE:COL:OPERATOR``, COL 1-based, of the changed token):

* ``arith-A-B``: ``+ <-> -``, ``* <-> /``, ``** -> *``;
* ``compare-A-B``: ``< <-> <=``, ``> <-> >=``, ``== <-> !=``;
* ``const-0-1`` (a literal 0 becomes 1) and ``const-x2`` (any other numeric literal doubles);
* ``unary-USub``, ``unary-Not``, ``unary-Invert``: the unary operator removed;
* ``logic-And-Or`` / ``logic-Or-And`` (``and <-> or``), ``logic-BitAnd-BitOr`` / ``logic-BitOr-BitAnd``;
* ``call-A-B``: ``maximum <-> minimum``, ``max <-> min``, ``all <-> any``, ``lastall <-> lastany``, ...;
* ``where-swap``: ``np.where(c, a, b) -> np.where(c, b, a)``.

Not mutated: docstrings and other strings, annotations, f-strings, ``__all__``,
module-level type unions, ``raise`` statements, input guards (an ``if``
without ``else`` whose block ends in ``raise``) and the functions listed in
:data:`VALIDATION_ONLY`.
"""

from __future__ import annotations

import argparse
import ast
import builtins
import difflib
import json
import math
import os
import queue
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "usv_verify"
COPIED = (PACKAGE, "tests", "properties", "pyproject.toml", "conftest.py")
#: new killer tests, put in front of every selection when present in the copy's tests/
KILLER_GLOB = "test_mutation_killers*.py"
PYTEST_ARGS = ("-p", "no:cacheprovider", "-x", "-q", "-n", "0")

_SIM = "tests/sim/test_simulator.py::"
#: closed-loop tests of the simulator with absolute expectations (the solve_ivp agreement tests are left
#: out: both of their sides run the same mutated model)
SIM_SUBSET = tuple(
    _SIM + name
    for name in (
        "test_rk4_is_fourth_order_on_the_open_loop_plant",
        "test_auto_mode_tracks_inside_the_funnel",
        "test_human_mode_leaves_the_set",
        "test_shared_mode_with_global_clock_reports_failed_precondition",
        "test_reference_reproduces_a_sampled_data_barrier_breach",
    )
)
_INV = "properties/test_prop_invariance.py::test_claim"
#: the switch's claims that run in seconds with the numpy engine (the P_a1, P_a2, P_a4 campaigns and
#: thm3.switching take 20-25 s each and are left out)
INVARIANCE_SUBSET = tuple(
    f"{_INV}[{claim}]"
    for claim in ("eq48.latch", "thm3.transparency", "thm3.invariance/P_a3", "thm3.transparency.closed-loop")
)

#: target module (under usv_verify/) -> the killer selection, fastest first
KILLERS: dict[str, tuple[str, ...]] = {
    # the compiled kernel mirrors the numpy engine; the agreement tests hold it to it (they choose their
    # engines themselves, whatever USV_VERIFY_ENGINE says)
    "sim/compiled.py": ("tests/sim/test_compiled.py",),
    "model/plant.py": ("tests/model/test_plant.py", "tests/model/test_controller.py", "properties/test_prop_plant.py", *SIM_SUBSET),
    "model/performance.py": (
        "tests/model/test_performance.py", "tests/model/test_controller.py", "properties/test_prop_envelope.py", *SIM_SUBSET,
    ),
    "model/controller.py": ("tests/model/test_controller.py", "properties/test_prop_controller.py", *SIM_SUBSET),
    "model/filter.py": ("tests/model/test_controller.py", "properties/test_prop_controller.py", *SIM_SUBSET),
    "model/shared.py": ("tests/model/test_shared.py", *INVARIANCE_SUBSET, *SIM_SUBSET),
}
#: every module that can be mutated (``--only``); the default run leaves out the compiled kernel, whose
#: mutants each cost a numba compile plus the agreement tests (about 2 min)
ALL_TARGETS = tuple(KILLERS)
TARGETS = tuple(f for f in ALL_TARGETS if f != "sim/compiled.py")

#: functions whose whole body is input validation (a mutant changes which error is raised, not the model)
VALIDATION_ONLY: dict[str, frozenset[str]] = {"model/shared.py": frozenset({"Classification.__post_init__"})}

_BINOPS: dict[type[ast.operator], tuple[str, type[ast.operator], str, str]] = {
    # op: (category, replacement, token, replacement token)
    ast.Add: ("arith", ast.Sub, "+", "-"),
    ast.Sub: ("arith", ast.Add, "-", "+"),
    ast.Mult: ("arith", ast.Div, "*", "/"),
    ast.Div: ("arith", ast.Mult, "/", "*"),
    ast.Pow: ("arith", ast.Mult, "**", "*"),
    ast.BitAnd: ("logic", ast.BitOr, "&", "|"),
    ast.BitOr: ("logic", ast.BitAnd, "|", "&"),
}
_COMPARES: dict[type[ast.cmpop], tuple[type[ast.cmpop], str, str]] = {
    ast.Lt: (ast.LtE, "<", "<="),
    ast.LtE: (ast.Lt, "<=", "<"),
    ast.Gt: (ast.GtE, ">", ">="),
    ast.GtE: (ast.Gt, ">=", ">"),
    ast.Eq: (ast.NotEq, "==", "!="),
    ast.NotEq: (ast.Eq, "!=", "=="),
}
_BOOLOPS: dict[type[ast.boolop], tuple[type[ast.boolop], str, str]] = {
    ast.And: (ast.Or, "and", "or"),
    ast.Or: (ast.And, "or", "and"),
}
_UNARY: dict[type[ast.unaryop], str] = {ast.USub: "-", ast.Not: "not", ast.Invert: "~"}
#: callee names swapped by the ``call`` operator (attribute calls like np.maximum or a.all, and plain names)
_CALL_SWAP = {
    "maximum": "minimum", "minimum": "maximum", "max": "min", "min": "max", "all": "any", "any": "all",
    "logical_and": "logical_or", "logical_or": "logical_and",
    "lastall": "lastany", "lastany": "lastall", "lastmin": "lastmax", "lastmax": "lastmin",
}
_COMMENT = re.compile(rb"#[^\n]*")

Edit = tuple[int, int, bytes]


@dataclass(frozen=True)
class Mutant:
    """One change at one location: byte-offset edits of the target's source."""

    file: str
    line: int
    col: int
    operator: str
    edits: tuple[Edit, ...]

    @property
    def id(self) -> str:
        """``FILE:LINE:COL:OPERATOR``."""
        return f"{self.file}:{self.line}:{self.col}:{self.operator}"

    def apply(self, source: bytes) -> bytes:
        """The mutated source (edits applied from the end, so offsets stay valid)."""
        out = source
        for start, end, text in sorted(self.edits, reverse=True):
            out = out[:start] + text + out[end:]
        return out

    def diff(self, source: bytes) -> list[str]:
        """The changed lines, ``-`` original and ``+`` mutated."""
        old = source.decode().splitlines()
        new = self.apply(source).decode().splitlines()
        return [
            f"{d[0]} {d[1:].strip()}"
            for d in difflib.unified_diff(old, new, n=0, lineterm="")
            if d[:1] in "+-" and not d.startswith(("+++", "---"))
        ]


class _Source:
    """Byte offsets of AST positions (``col_offset`` counts UTF-8 bytes)."""

    def __init__(self, text: bytes) -> None:
        self.text = text
        self._starts = [0] + [i + 1 for i, b in enumerate(text) if b == 0x0A]

    def offset(self, line: int, col: int) -> int:
        return self._starts[line - 1] + col

    def start(self, node: ast.AST) -> int:
        return self.offset(node.lineno, node.col_offset)

    def end(self, node: ast.AST) -> int:
        return self.offset(node.end_lineno, node.end_col_offset)

    def position(self, offset: int) -> tuple[int, int]:
        """1-based line and character column of a byte offset."""
        line = max(i for i, s in enumerate(self._starts) if s <= offset)
        return line + 1, len(self.text[self._starts[line]:offset].decode()) + 1

    def token(self, start: int, end: int, token: str) -> int:
        """Offset of the one operator ``token`` in the gap ``[start, end)`` between two operands."""
        gap = _COMMENT.sub(lambda m: b" " * len(m.group()), self.text[start:end])
        tok = token.encode()
        found = [m.start() for m in re.finditer(re.escape(tok), gap)]
        if len(found) != 1:
            raise RuntimeError(f"expected one {token!r} in {gap!r}")
        return start + found[0]


def _is_guard(node: ast.If) -> bool:
    """An input check: ``if cond: ... raise`` without ``else``."""
    return not node.orelse and isinstance(node.body[-1], ast.Raise)


def _is_type_union(node: ast.expr) -> bool:
    """``A | B | ...`` of names or attributes (a type alias, not a computation)."""
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
        return _is_type_union(node.left) and _is_type_union(node.right)
    return isinstance(node, (ast.Name, ast.Attribute))


def _bound_names(tree: ast.Module) -> set[str]:
    """Names a swapped plain call may refer to: builtins and the module's own top-level bindings."""
    names = set(dir(builtins))
    for stmt in tree.body:
        if isinstance(stmt, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in stmt.names)
        elif isinstance(stmt, (ast.FunctionDef, ast.ClassDef)):
            names.add(stmt.name)
        elif isinstance(stmt, ast.Assign):
            names.update(t.id for t in stmt.targets if isinstance(t, ast.Name))
    return names


class _Collector(ast.NodeVisitor):
    """Walks one module and records every mutant outside the skipped regions."""

    def __init__(self, file: str, source: bytes) -> None:
        self.file = file
        self.src = _Source(source)
        self.tree = ast.parse(source)
        self.bound = _bound_names(self.tree)
        self.qual: list[str] = []
        self.mutants: list[Mutant] = []

    def collect(self) -> list[Mutant]:
        self.visit(self.tree)
        return self.mutants

    def _emit(self, anchor: int, operator: str, edits: Sequence[Edit]) -> None:
        line, col = self.src.position(anchor)
        self.mutants.append(Mutant(self.file, line, col, operator, tuple(edits)))

    def _wrapped(self, node: ast.AST, edits: list[Edit]) -> list[Edit]:
        """``edits`` plus parentheses around ``node`` (an operator change may change precedence)."""
        return [(self.src.start(node), self.src.start(node), b"("), *edits, (self.src.end(node), self.src.end(node), b")")]

    # -- skipped regions -------------------------------------------------------
    def visit_Raise(self, node: ast.Raise) -> None:
        return

    def visit_JoinedStr(self, node: ast.JoinedStr) -> None:
        return

    def visit_arg(self, node: ast.arg) -> None:
        return

    def visit_If(self, node: ast.If) -> None:
        if not _is_guard(node):
            self.generic_visit(node)

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self.qual.append(node.name)
        for stmt in node.body:
            self.visit(stmt)
        self.qual.pop()

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self.qual.append(node.name)
        if ".".join(self.qual) not in VALIDATION_ONLY.get(self.file, frozenset()):
            for default in [*node.args.defaults, *(d for d in node.args.kw_defaults if d is not None)]:
                self.visit(default)
            for stmt in node.body:
                self.visit(stmt)
        self.qual.pop()

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        if node.value is not None:
            self.visit(node.value)

    def visit_Assign(self, node: ast.Assign) -> None:
        names = {t.id for t in node.targets if isinstance(t, ast.Name)}
        if "__all__" in names or (not self.qual and _is_type_union(node.value)):
            return
        self.generic_visit(node)

    # -- mutation sites --------------------------------------------------------
    def visit_BinOp(self, node: ast.BinOp) -> None:
        spec = _BINOPS.get(type(node.op))
        if spec is not None:
            category, repl, tok, new_tok = spec
            at = self.src.token(self.src.end(node.left), self.src.start(node.right), tok)
            edit = (at, at + len(tok), new_tok.encode())
            self._emit(at, f"{category}-{type(node.op).__name__}-{repl.__name__}", self._wrapped(node, [edit]))
        self.generic_visit(node)

    def visit_Compare(self, node: ast.Compare) -> None:
        left = node.left
        for op, right in zip(node.ops, node.comparators):
            spec = _COMPARES.get(type(op))
            if spec is not None:
                repl, tok, new_tok = spec
                at = self.src.token(self.src.end(left), self.src.start(right), tok)
                self._emit(at, f"compare-{type(op).__name__}-{repl.__name__}", [(at, at + len(tok), new_tok.encode())])
            left = right
        self.generic_visit(node)

    def visit_BoolOp(self, node: ast.BoolOp) -> None:
        repl, tok, new_tok = _BOOLOPS[type(node.op)]
        edits = []
        for a, b in zip(node.values, node.values[1:]):
            at = self.src.token(self.src.end(a), self.src.start(b), tok)
            edits.append((at, at + len(tok), new_tok.encode()))
        self._emit(edits[0][0], f"logic-{type(node.op).__name__}-{repl.__name__}", self._wrapped(node, edits))
        self.generic_visit(node)

    def visit_UnaryOp(self, node: ast.UnaryOp) -> None:
        tok = _UNARY.get(type(node.op))
        if tok is not None:
            at = self.src.start(node)
            if not self.src.text.startswith(tok.encode(), at):
                raise RuntimeError(f"{self.file}: no {tok!r} at offset {at}")
            self._emit(at, f"unary-{type(node.op).__name__}", self._wrapped(node, [(at, at + len(tok), b"")]))
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return
        new = type(value)(1) if value == 0 else 2 * value
        self._emit(
            self.src.start(node), "const-0-1" if value == 0 else "const-x2",
            [(self.src.start(node), self.src.end(node), repr(new).encode())],
        )

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
        new = _CALL_SWAP.get(name or "")
        if new is not None and (isinstance(func, ast.Attribute) or new in self.bound):
            end = self.src.end(func)
            at = end - len(name)
            self._emit(at, f"call-{name}-{new}", [(at, end, new.encode())])
        if name == "where" and isinstance(func, ast.Attribute) and len(node.args) == 3 and not node.keywords:
            _, a, b = node.args
            text = self.src.text
            sa, ea, sb, eb = self.src.start(a), self.src.end(a), self.src.start(b), self.src.end(b)
            self._emit(self.src.start(node), "where-swap", [(sa, ea, text[sb:eb]), (sb, eb, text[sa:ea])])
        self.generic_visit(node)


def _same_tree(a: bytes, b: bytes) -> bool:
    return ast.dump(ast.parse(a)) == ast.dump(ast.parse(b))


def list_mutants(files: Sequence[str] = TARGETS, root: Path = REPO) -> list[Mutant]:
    """Every mutant of ``files`` (names under usv_verify/), in file and source order."""
    out: list[Mutant] = []
    for file in files:
        source = (root / PACKAGE / file).read_bytes()
        for m in _Collector(file, source).collect():
            mutated = m.apply(source)
            if _same_tree(source, mutated):  # compiles (ast.parse) and changes the program
                raise RuntimeError(f"mutant {m.id} does not change the program")
            out.append(m)
    ids = [m.id for m in out]
    if len(set(ids)) != len(ids):
        raise RuntimeError("duplicate mutant ids")
    return sorted(out, key=lambda m: (ALL_TARGETS.index(m.file), m.line, m.col, m.operator))


def sample_mutants(mutants: Sequence[Mutant], n: int, seed: int) -> list[Mutant]:
    """A deterministic sample of ``n``: quotas proportional to each file's count (at least 1), then
    a seeded draw per file (``random.Random(f"{seed}:{file}")``), returned in source order."""
    by_file: dict[str, list[Mutant]] = {}
    for m in mutants:
        by_file.setdefault(m.file, []).append(m)
    if n >= len(mutants):
        return list(mutants)
    total = len(mutants)
    quota = {f: n * len(ms) / total for f, ms in by_file.items()}
    alloc = {f: min(len(by_file[f]), max(1, math.floor(q))) for f, q in quota.items()}
    for f in sorted(by_file, key=lambda f: (-(quota[f] - math.floor(quota[f])), f)):
        if sum(alloc.values()) >= n:
            break
        if alloc[f] < len(by_file[f]):
            alloc[f] += 1
    picked = {m.id for f, ms in by_file.items() for m in random.Random(f"{seed}:{f}").sample(ms, alloc[f])}
    return [m for m in mutants if m.id in picked]


# --- running ----------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """The result of one selection run."""

    status: str  # passed / failed / timeout / error (a run); killed / survived / timeout / error (a mutant)
    killer: str | None
    seconds: float
    tail: str


class _Live:
    """The pytest processes running now, so an interrupt can end them (by process group id)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._procs: set[subprocess.Popen[bytes]] = set()

    def add(self, p: subprocess.Popen[bytes]) -> None:
        with self._lock:
            self._procs.add(p)

    def discard(self, p: subprocess.Popen[bytes]) -> None:
        with self._lock:
            self._procs.discard(p)

    def kill_all(self) -> None:
        with self._lock:
            for p in self._procs:
                _kill_group(p)


def _kill_group(p: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


LIVE = _Live()
_FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.MULTILINE)
_ERROR_LINE = re.compile(r"^E +(\S.*)$", re.MULTILINE)


class Workspace:
    """A copy of the package, tests and pytest configuration in a temporary directory."""

    def __init__(self, root: Path, profile: str, extra_killers: bool) -> None:
        self.root = root
        junk = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis", ".pytest_cache")
        for name in COPIED:
            src = REPO / name
            if src.is_dir():
                shutil.copytree(src, root / name, ignore=junk)
            else:
                shutil.copy2(src, root / name)
        self.env = {
            **os.environ,
            "PYTHONPATH": str(root),
            "HYPOTHESIS_PROFILE": profile,
            "PYTHONDONTWRITEBYTECODE": "1",  # a same-size mutant written in the same second must not hit a stale .pyc
            # the numba engine (usv_verify/sim/compiled.py) mirrors the targets in its own code: a mutant reaches the
            # simulations only through the numpy reference engine
            "USV_VERIFY_ENGINE": "numpy",
        }
        found = sorted(f"tests/{p.name}" for p in (root / "tests").glob(KILLER_GLOB))
        self.killer_files = tuple(found) if extra_killers else ()

    def check_import(self) -> str:
        """Fail unless ``python`` started in the copy imports the copy's package (not the editable install)."""
        out = subprocess.run(
            [sys.executable, "-c", "import usv_verify; print(usv_verify.__file__)"],
            cwd=self.root, env=self.env, capture_output=True, text=True, check=True,
        ).stdout.strip()
        if not Path(out).resolve().is_relative_to(self.root.resolve()):
            raise RuntimeError(f"the copy imports {out}, not its own package under {self.root}")
        return out

    def selection(self, file: str, override: Sequence[str] | None) -> tuple[str, ...]:
        """The killer selection for ``file``: new killer tests first, then :data:`KILLERS`."""
        return tuple(override) if override else (*self.killer_files, *KILLERS[file])

    @contextmanager
    def mutated(self, mutant: Mutant) -> Iterator[None]:
        """The copy with ``mutant`` applied, restored on exit."""
        path = self.root / PACKAGE / mutant.file
        original = path.read_bytes()
        path.write_bytes(mutant.apply(original))
        try:
            yield
        finally:
            path.write_bytes(original)

    def pytest(self, selection: Sequence[str], timeout: float) -> Outcome:
        """Run the selection; ``failed`` names the first failing test."""
        t0 = time.monotonic()
        p = subprocess.Popen(
            [sys.executable, "-m", "pytest", *PYTEST_ARGS, *selection],
            cwd=self.root, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
        )
        LIVE.add(p)
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(p)
            p.communicate()
            return Outcome("timeout", None, time.monotonic() - t0, "")
        finally:
            LIVE.discard(p)
        text = out.decode(errors="replace")
        seconds = time.monotonic() - t0
        tail = "\n".join(text.strip().splitlines()[-3:])
        if p.returncode == 0:
            return Outcome("passed", None, seconds, tail)
        if p.returncode == 1:
            m = _FAILED.search(text)
            return Outcome("failed", m.group(1) if m else "test failure", seconds, tail)
        if p.returncode in (2, 3, 4):
            # collection error, internal error, or a conftest that cannot be imported: the mutant crashes the
            # suite at import time (the same selection passed on the unmutated copy, so it is not a usage error)
            errors = _ERROR_LINE.findall(text)
            return Outcome("failed", f"import-time crash: {errors[-1] if errors else tail}", seconds, tail)
        return Outcome("error", None, seconds, tail)


_MUTANT_STATUS = {"passed": "survived", "failed": "killed", "timeout": "timeout", "error": "error"}


def run_mutants(
    mutants: Sequence[Mutant],
    *,
    jobs: int,
    profile: str,
    tests: Sequence[str] | None,
    extra_killers: bool,
    timeout_factor: float,
    min_timeout: float,
    on_record: Callable[[dict], None],
) -> dict[str, dict[str, float]]:
    """Baseline each needed selection on the unmutated copy, then run every mutant; returns the baselines."""
    sources = {f: (REPO / PACKAGE / f).read_bytes() for f in {m.file for m in mutants}}
    with tempfile.TemporaryDirectory(prefix="usv-mutate-") as tmp:
        spaces = [Workspace(Path(tmp) / f"copy{i}", profile, extra_killers) for i in range(jobs)]
        print(f"imports from the copy: {spaces[0].check_import()}", flush=True)
        for w in spaces[1:]:
            w.check_import()
        for file, source in sources.items():
            if (spaces[0].root / PACKAGE / file).read_bytes() != source:
                raise SystemExit(f"{PACKAGE}/{file} changed while the copy was made; run again")
        baselines: dict[str, dict[str, float]] = {}
        for file in sorted(sources, key=ALL_TARGETS.index):
            sel = spaces[0].selection(file, tests)
            base = spaces[0].pytest(sel, timeout=1800.0)
            if base.status != "passed":
                raise SystemExit(f"baseline of {file} does not pass on the unmutated copy ({base.status}):\n{base.tail}")
            limit = max(min_timeout, timeout_factor * base.seconds)
            baselines[file] = {"seconds": round(base.seconds, 1), "timeout": round(limit, 1)}
            print(f"baseline {file}: {base.seconds:.1f} s ({len(sel)} selection items), timeout {limit:.0f} s", flush=True)
        free: queue.Queue[Workspace] = queue.Queue()
        for w in spaces:
            free.put(w)
        counter = iter(range(1, len(mutants) + 1))
        lock = threading.Lock()

        def one(m: Mutant) -> None:
            w = free.get()
            try:
                with w.mutated(m):
                    o = w.pytest(w.selection(m.file, tests), baselines[m.file]["timeout"])
            finally:
                free.put(w)
            record = {
                "id": m.id, "file": m.file, "line": m.line, "col": m.col, "operator": m.operator,
                "diff": m.diff(sources[m.file]), "status": _MUTANT_STATUS[o.status], "killer": o.killer,
                "seconds": round(o.seconds, 1),
            }
            if o.status == "error":
                record["output_tail"] = o.tail
            with lock:
                i = next(counter)
                print(f"[{i}/{len(mutants)}] {record['status']:8s} {o.seconds:5.1f} s  {m.id}"
                      + (f"  <- {o.killer}" if o.killer else ""), flush=True)
                on_record(record)

        pool = ThreadPoolExecutor(max_workers=jobs)
        try:
            for f in [pool.submit(one, m) for m in mutants]:
                f.result()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            LIVE.kill_all()
            raise
        pool.shutdown()
        return baselines


# --- results ----------------------------------------------------------------------

STATUSES = ("killed", "timeout", "survived", "error")


def category(operator: str) -> str:
    """The operator family of a mutant (``arith``, ``compare``, ``const``, ``unary``, ``logic``, ``call``, ``where``)."""
    return operator.split("-")[0]


def summarize(records: Sequence[dict], by: str = "file") -> dict[str, dict[str, float | int | None]]:
    """Counts per file (``by="file"``) or operator family (``by="operator"``) and overall;
    ``score = (killed + timeout) / (killed + timeout + survived)``."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(r["file"] if by == "file" else category(r["operator"]), []).append(r)
    order = (lambda k: ALL_TARGETS.index(k)) if by == "file" else (lambda k: k)
    groups = {k: groups[k] for k in sorted(groups, key=order)}
    groups["overall"] = list(records)
    out: dict[str, dict[str, float | int | None]] = {}
    for name, rs in groups.items():
        row: dict[str, float | int | None] = {s: sum(r["status"] == s for r in rs) for s in STATUSES}
        detected = row["killed"] + row["timeout"]
        denom = detected + row["survived"]
        row["total"] = len(rs)
        row["score"] = round(detected / denom, 4) if denom else None
        out[name] = row
    return out


def print_summary(summary: dict[str, dict[str, float | int | None]], label: str = "file") -> None:
    print(f"\n{label:16s} {'total':>5s} {'killed':>6s} {'timeout':>7s} {'survived':>8s} {'error':>5s} {'score':>7s}")
    for name, row in summary.items():
        detected = row["killed"] + row["timeout"]
        denom = detected + row["survived"]
        score = f"{100 * detected / denom:.1f} %" if denom else "-"
        print(f"{name:16s} {row['total']:5d} {row['killed']:6d} {row['timeout']:7d} {row['survived']:8d} "
              f"{row['error']:5d} {score:>7s}")


def _write(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    tmp.replace(path)


def _normalize_only(names: Sequence[str]) -> list[str]:
    out = []
    for n in names:  # a path under usv_verify/ ("sim/compiled.py") or a target's file name ("compiled.py")
        rel = n.removeprefix(f"{PACKAGE}/")
        hits = [t for t in KILLERS if t == rel or Path(t).name == Path(rel).name]
        if len(hits) != 1:
            raise SystemExit(f"--only {n}: not a target (one of {', '.join(ALL_TARGETS)})")
        out.append(hits[0])
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m tools.mutate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="print the selected mutants and exit")
    ap.add_argument("--only", action="append", default=[], metavar="FILE", help="restrict to a target (repeatable)")
    ap.add_argument("--sample", type=int, metavar="N", help="a deterministic sample of N mutants across the files")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    ap.add_argument("--ids", nargs="+", metavar="ID", help="run exactly these mutant ids")
    ap.add_argument("--rerun", type=Path, metavar="RESULTS",
                    help="re-run the survived/error mutants of a results file and merge the new statuses into it")
    ap.add_argument("--rerun-statuses", nargs="+", default=["survived", "error"], choices=STATUSES,
                    metavar="STATUS", help="which statuses --rerun re-runs (default: survived error)")
    ap.add_argument("--tests", nargs="+", metavar="NODE", help="replace the killer selection (e.g. to verify a new killer)")
    ap.add_argument("--no-extra-killers", action="store_true",
                    help=f"leave tests/{KILLER_GLOB} out of the selections (the score before they were written)")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run in parallel, one repository copy each (default 1)")
    ap.add_argument("--profile", default="ci", help="HYPOTHESIS_PROFILE of the runs (default ci)")
    ap.add_argument("--timeout-factor", type=float, default=3.0, help="timeout = factor x baseline time (default 3)")
    ap.add_argument("--min-timeout", type=float, default=60.0, help="lower bound of the timeout, s (default 60)")
    ap.add_argument("--out", type=Path, default=REPO / "mutation" / "results.json", help="results file")
    args = ap.parse_args(argv)

    files = _normalize_only(args.only) if args.only else list(TARGETS)
    mutants = list_mutants(files)
    previous: dict | None = None
    if args.rerun:
        previous = json.loads(args.rerun.read_text())
        args.ids = [r["id"] for r in previous["mutants"] if r["status"] in args.rerun_statuses]
    if args.ids is not None:
        known = {m.id: m for m in mutants}
        missing = [i for i in args.ids if i not in known]
        if missing:
            raise SystemExit(f"unknown mutant ids (source changed? list them with --list): {missing}")
        mutants = [known[i] for i in args.ids]
    elif args.sample is not None:
        mutants = sample_mutants(mutants, args.sample, args.seed)

    if args.list:
        sources = {f: (REPO / PACKAGE / f).read_bytes() for f in files}
        for m in mutants:
            print(m.id, " | ".join(m.diff(sources[m.file])))
        counts = {f: sum(m.file == f for m in mutants) for f in files}
        print(f"{len(mutants)} mutants: " + ", ".join(f"{f} {n}" for f, n in counts.items()))
        return 0

    t0 = time.monotonic()
    records: list[dict] = []
    meta = {
        "schema": "usv-verify.mutation/1",
        "command": "python -m tools.mutate " + " ".join(sys.argv[1:] if argv is None else argv),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "profile": args.profile,
        "pytest_args": list(PYTEST_ARGS),
        "killers": {f: list(KILLERS[f]) for f in files},
        "extra_killers": [] if args.no_extra_killers else sorted(f"tests/{k.name}" for k in (REPO / "tests").glob(KILLER_GLOB)),
        "engine": "numpy (USV_VERIFY_ENGINE)",
        "tests_override": args.tests,
        "sample": args.sample,
        "seed": args.seed,
        "jobs": args.jobs,
    }

    order = {m.id: i for i, m in enumerate(mutants)}

    def merged() -> list[dict]:
        """This run's records in listing order (``--jobs`` finishes them out of order), merged into ``--rerun``'s."""
        if previous is None:
            return sorted(records, key=lambda r: order[r["id"]])
        new = {r["id"]: r for r in records}
        return [{**new[r["id"]], "previous_status": r["status"]} if r["id"] in new else r for r in previous["mutants"]]

    def save(final_baselines: dict | None = None) -> None:
        payload = {**meta, "wall_seconds": round(time.monotonic() - t0, 1)}
        if final_baselines is not None:
            payload["baseline"] = final_baselines
        if previous is not None:
            payload["rerun_of"] = str(args.rerun)
            payload["previous_runs"] = [
                *previous.get("previous_runs", []),
                {k: previous.get(k) for k in ("command", "started", "wall_seconds", "baseline")},
            ]
            payload["summary_before"] = previous["summary"]
        all_records = merged()
        payload["summary"] = summarize(all_records)
        payload["summary_by_operator"] = summarize(all_records, by="operator")
        payload["mutants"] = all_records
        _write(args.out, payload)

    def on_record(r: dict) -> None:
        records.append(r)
        save()

    baselines = run_mutants(
        mutants, jobs=args.jobs, profile=args.profile, tests=args.tests, extra_killers=not args.no_extra_killers,
        timeout_factor=args.timeout_factor, min_timeout=args.min_timeout, on_record=on_record,
    )
    save(baselines)
    if previous is not None:
        print("\nbefore:")
        print_summary(previous["summary"])
        print("\nafter:")
    print_summary(summarize(merged()))
    print_summary(summarize(merged(), by="operator"), label="operator")
    survivors = [r["id"] for r in merged() if r["status"] == "survived"]
    print(f"\nsurvivors ({len(survivors)}):" + "".join(f"\n  {s}" for s in survivors))
    print(f"wall time {time.monotonic() - t0:.0f} s; results in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
