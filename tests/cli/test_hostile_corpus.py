"""Hostile input through the command line (issue 15): a generated corpus of bad scenario files and bad
witnesses, fed to ``usv-verify`` in subprocesses.

For every input the assertions are the same: exit code 2 (an input problem) with exactly one line on
stderr (``usv-verify: error: ...`` naming the file and the key path or field), never an "unexpected
failure" or a traceback; exit 1 only where a well-formed witness's replay does not reproduce; the
process's peak memory (``os.wait4``'s ``ru_maxrss`` of that child) under 1 GB; an invalid scenario file
refused by ``validate`` within 1.5 s of the child's CPU time (and 10 s of wall time: no hang).

The corpus:

* scenario files: nesting thousands deep (arrays, inline tables, dotted keys), hundreds and thousands
  of constraint rows, special files (FIFO, a symbolic link to ``/dev/zero`` and ``/dev/urandom``, a
  directory, a character device), huge files (a sparse 200 MB file, one byte over the limit), non-UTF-8,
  names and descriptions with refused Unicode characters, and every key path of a shipped scenario
  file given a value of every other type, an extreme number, deleted, or joined by an unknown key;
* witnesses: one of every claim family (:data:`WITNESS_CLAIMS`) written by
  ``usv-verify claims --profile quick --witness-dir --only ...`` in this session, every field of each replaced by values of other types and extreme numbers or
  deleted (run through ``usv_verify.cli.main`` in a few driver subprocesses: ten thousand
  one-process-each runs would take an hour), plus the issue's cases and special files one per process;
* writes: ``simulate --out`` onto a FIFO, a device and a directory; the report pair replaced together
  (``write_pair_atomic`` with ENOSPC injected on the second write, and a failed rename).

Timing on a loaded machine: each "within 1.5 s" is the child's own CPU time (``ru_utime + ru_stime``
from ``os.wait4``), the minimum over up to three runs of the same command. Wall time on a CI machine
shared with the other test workers ran to 1.9 s for a run that costs 0.9 s of CPU here; CPU time is
what the validator spends, and a hang (a blocking read) is caught by the wall bound, ``HANG_S``.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import errno
import json
import math
import os
import re
import stat
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

import _toml
from usv_verify import _validate as lim

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "usv_verify" / "scenarios" / "files" / "paper-fig3-pa1.toml"
MAX_RSS_KB = 1024 * 1024  # 1 GB
FAST_S = 1.5  # CPU seconds of the child
HANG_S = 10.0  # wall seconds
POOL = cf.ThreadPoolExecutor(max_workers=2)
ERROR = "usv-verify: error: "


# --------------------------------------------------------------------------------------
# Running the CLI
# --------------------------------------------------------------------------------------


@dataclass
class Run:
    rc: int
    out: str
    err: str
    seconds: float
    maxrss_kb: int
    cpu_s: float = math.nan

    def assert_fast(self, label: str = "") -> None:
        """Refused fast: under FAST_S of its own CPU time, under HANG_S of wall time."""
        assert self.cpu_s < FAST_S, (label, "cpu", self.cpu_s)
        assert self.seconds < HANG_S, (label, "wall", self.seconds)

    @property
    def err_lines(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.strip()]


def _env(extra: dict | None = None) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env.pop("USV_VERIFY_DEBUG", None)
    env.pop("USV_VERIFY_ENGINE", None)
    env.update(extra or {})
    return env


def run_cli(*args, env: dict | None = None, timeout: float = 120.0, tmp: Path | None = None,
            code: str | None = None) -> Run:
    """One ``usv-verify`` process (or ``python -c code``): exit code, output, wall time, its own peak RSS."""
    import tempfile

    cmd = [sys.executable, "-c", code, *args] if code else [sys.executable, "-m", "usv_verify.cli", *args]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=_env(env), cwd=tmp)
        deadline = t0 + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                proc.returncode = -9
                raise AssertionError(f"{cmd[3:] if not code else 'driver'} ran past {timeout} s")
            time.sleep(0.005)
        seconds = time.monotonic() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Run(proc.returncode, out.read(), err.read(), seconds, usage.ru_maxrss,
                   usage.ru_utime + usage.ru_stime)


def assert_input_error(r: Run, *must: str) -> None:
    """Exit 2, one line on stderr, the error prefix, every string of ``must`` in it, bounded memory."""
    assert r.rc == 2, (r.rc, r.err[-2000:])
    lines = r.err_lines
    assert len(lines) == 1, r.err[-2000:]
    assert lines[0].startswith(ERROR), lines[0]
    assert "unexpected failure" not in r.err and "internal error" not in r.err and "Traceback" not in r.err
    assert len(lines[0]) < 1000, len(lines[0])
    for m in must:
        assert m in lines[0], (m, lines[0])
    assert r.maxrss_kb < MAX_RSS_KB, r.maxrss_kb


def fastest(*args, tries: int = 3, **kw) -> Run:
    """The least CPU of up to ``tries`` runs (stops at the first under FAST_S)."""
    best = None
    for _ in range(tries):
        r = run_cli(*args, **kw)
        if best is None or r.cpu_s < best.cpu_s:
            best = r
        if best.cpu_s < FAST_S:
            break
    return best


# --------------------------------------------------------------------------------------
# A minimal TOML writer (every table inline: tomllib reads back the same document)
# --------------------------------------------------------------------------------------


def toml_dumps(doc: dict) -> str:
    return _toml.dumps_inline(doc)


def test_the_toml_writer_round_trips_the_shipped_file():
    doc = tomllib.loads(SHIPPED.read_text())
    assert tomllib.loads(toml_dumps(doc)) == doc


# --------------------------------------------------------------------------------------
# Mutations of a document (scenario or witness)
# --------------------------------------------------------------------------------------


#: a witness's design objects are compared whole with the claim's design (one rule for every entry):
#: two of their tables stand for the others
_DESIGN_TABLES = ("gains", "model")


def _paths(x, p=()):
    yield p
    if isinstance(x, dict):
        in_design = len(p) >= 1 and (p[-1] == "design" or (len(p) >= 2 and p[-2] == "designs"))
        for k, v in x.items():
            if in_design and isinstance(v, dict) and k not in _DESIGN_TABLES:
                yield p + (k,)  # the table itself is still mutated, not its entries
                continue
            yield from _paths(v, p + (k,))
    elif isinstance(x, list):
        for i in (range(len(x)) if len(x) <= 4 else (0, len(x) - 1)):
            yield from _paths(x[i], p + (i,))


def _get(x, p):
    for k in p:
        x = x[k]
    return x


def _set(doc, p, val):
    d = copy.deepcopy(doc)
    _get(d, p[:-1])[p[-1]] = val
    return d


def _dotted(p) -> str:
    out = ""
    for k in p:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


#: a value of each type, and the numbers no parameter may take
OTHER_TYPES = {"str": "x", "bool": True, "int": 7, "float": 0.5, "list": [1.0], "table": {"a": 1}}
EXTREMES = [1e308, -1e308, 10**30, math.inf, -math.inf, math.nan]
EDGES = [0, -1, 5e-324, 0.5]
INF_ALLOWED = ("set.lower", "set.upper")


def _kind(v) -> str:
    return ("null" if v is None else "bool" if isinstance(v, bool) else "int" if isinstance(v, int)
            else "float" if isinstance(v, float) else "str" if isinstance(v, str) else "list" if isinstance(v, list)
            else "table")


def mutations(doc, *, toml: bool):
    """``(path, label, strict, mutated document)``: ``strict`` mutations must be refused naming the path."""
    for p in _paths(doc):
        if not p:
            continue
        v = _get(doc, p)
        kind = _kind(v)
        for other, val in (OTHER_TYPES if toml else {**OTHER_TYPES, "null": None}).items():
            same = other == kind or {other, kind} <= {"int", "float"}
            if not same:
                yield p, f"type {other}", True, _set(doc, p, val)
        if kind in ("int", "float"):
            for val in EXTREMES:
                if toml or not (isinstance(val, float) and not math.isfinite(val)):
                    # +-inf means "no bound" in set.lower / set.upper (one of the two is valid there)
                    legit = isinstance(val, float) and math.isinf(val) and _dotted(p[:2]) in INF_ALLOWED
                    yield p, f"value {val!r}", not legit, _set(doc, p, val)
            for val in EDGES:
                yield p, f"value {val!r}", False, _set(doc, p, val)
        if isinstance(_get(doc, p[:-1]), dict):
            d = copy.deepcopy(doc)
            del _get(d, p[:-1])[p[-1]]
            yield p, "deleted", False, d
        if kind == "table":
            yield p, "unknown key", True, _set(doc, p, {**v, "zz_unknown": 1})


# --------------------------------------------------------------------------------------
# Scenario files
# --------------------------------------------------------------------------------------

_SET_ROWS_TOML = """schema = "usv-verify.scenario/1"
name = "rows"
[set]
S = {S}
T = {T}
[reference]
c0 = [0.0, 0.0, 0.0]
[human]
kind = "constant"
level = [0.0, 0.0, 0.0]
"""


def _rows_file(path: Path, m: int) -> Path:
    import numpy as np
    rng = np.random.default_rng(m)
    S = rng.normal(size=(m, 3))
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    path.write_text(_SET_ROWS_TOML.format(S=json.dumps(S.round(6).tolist()), T=json.dumps([-1.0] * m)))
    return path


def _base_text() -> str:
    return SHIPPED.read_text()


@pytest.fixture(scope="module")
def special(tmp_path_factory):
    d = tmp_path_factory.mktemp("special")
    files = {}
    fifo = d / "fifo.toml"
    os.mkfifo(fifo)
    files["fifo"] = (fifo, "FIFO")
    for dev in ("zero", "urandom"):
        link = d / f"{dev}.toml"
        link.symlink_to(f"/dev/{dev}")
        files[f"/dev/{dev}"] = (link, "character device")
    (d / "dir.toml").mkdir()
    files["directory"] = (d / "dir.toml", "directory")
    files["/dev/null"] = (Path("/dev/null"), "character device")
    loop = d / "loop.toml"
    loop.symlink_to(loop)
    files["symlink loop"] = (loop, "cannot read")
    files["missing"] = (d / "absent.toml", "No such file")
    sparse = d / "sparse.toml"
    with open(sparse, "wb") as fh:
        fh.truncate(200 * 10**6)  # 200 MB, no disk used
    files["200 MB"] = (sparse, "at most 1000000")
    over = d / "over.toml"
    over.write_bytes(b"#" * (lim.MAX_FILE_BYTES + 1))
    files["1 MB + 1"] = (over, "at most 1000000")
    bad = d / "latin1.toml"
    bad.write_bytes(_base_text().replace("CyberShip II", "CyberShip \xe9").encode("latin-1"))
    files["not UTF-8"] = (bad, "not UTF-8")
    deep = 5000
    for name, text in (("deep array", "x = " + "[" * deep + "]" * deep),
                       ("deep inline table", "x = " + "{a = " * deep + "1" + "}" * deep),
                       ("deep dotted keys", "zz." + ".".join(["a"] * deep) + " = 1"),
                       ("deep quoted dotted keys", "zz." + ".".join(['"a"'] * deep) + " = 1")):
        f = d / (name.replace(" ", "-") + ".toml")
        f.write_text(text + "\n" + _base_text())  # top-level keys come before the tables
        files[name] = (f, "nested")
    f = d / "deep-array-in-a-known-key.toml"
    f.write_text(_base_text().replace('name = "P_a1"', "S = " + "[" * deep + "]" * deep, 1))
    files["deep array in a known key"] = (f, "nested")
    for m in (300, 3000):
        files[f"{m} rows"] = (_rows_file(d / f"rows{m}.toml", m), "at most 24 constraint rows")
    f = d / "huge-key.toml"
    f.write_text(_base_text().replace("[plant]\n", "[plant]\n" + "m" * 900_000 + " = 1\n", 1))
    files["900 KB key"] = (f, "...")
    f = d / "control-key.toml"
    f.write_text(_base_text().replace("[plant]\n", '[plant]\n"m\\u202e\\u0085x" = 1\n', 1))
    files["control characters in a key"] = (f, "plant.m\\u202e\\u0085x = 1: unknown key")
    f = d / "huge-name.toml"
    f.write_text(_base_text().replace('name = "paper-fig3-pa1"', 'name = "' + "x" * 900_000 + '"', 1))
    files["900 KB name"] = (f, "at most 100 characters")
    for n, rule in ((150_000, f"at most {lim.MAX_TOML_VALUES}"),  # refused before the parser
                    (lim.MAX_TOML_VALUES - 100, "set.T")):  # parsed, refused by the schema
        f = d / f"long-T-{n}.toml"
        f.write_text(_base_text().replace("lower = [-2.0, -2.5, -1.57]\nupper = [-1.0, 0.5, 1.57]",
                                          "S = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0], [0, -1.0, 0], "
                                          "[0, 0, -1.0]]\nT = [" + ", ".join(["-1.0"] * n) + "]", 1))
        assert f.stat().st_size < lim.MAX_FILE_BYTES
        files[f"{n:,} offsets"] = (f, rule)
    return files


@pytest.mark.slow
def test_special_and_huge_scenario_files_are_refused_fast(special):
    def one(item):
        label, (path, rule) = item
        return label, rule, fastest("validate", str(path))

    for label, rule, r in POOL.map(one, special.items()):
        assert_input_error(r, rule)
        r.assert_fast(label)
    # the FIFO is still a FIFO: nothing opened it for writing or replaced it
    assert stat.S_ISFIFO(os.stat(special["fifo"][0]).st_mode)


@pytest.mark.slow
def test_other_commands_refuse_them_the_same_way(special):
    def one(item):
        label, (path, rule) = item
        return label, rule, run_cli("check", "--profile", "quick", "--config", str(path))

    picked = {k: special[k] for k in ("fifo", "/dev/zero", "200 MB", "deep array", "3000 rows")}
    for label, rule, r in POOL.map(one, picked.items()):
        assert_input_error(r, rule)


def test_a_constraint_row_count_below_the_limit_is_accepted(tmp_path):
    r = run_cli("validate", str(_rows_file(tmp_path / "rows24.toml", lim.MAX_CONSTRAINT_ROWS)))
    # 24 unit normals with T = -1 bound a nonempty set around the origin; accepted, or refused only for a
    # reason other than the row count (e.g. Remark 6 at the chosen start)
    assert r.rc in (0, 2) and "constraint rows" not in r.err, r.err


UNICODE = ["\u0085", "\u009b", "\u2028", "\u2029", "\u202e", "\x07", "\u200b"]


@pytest.mark.parametrize("ch", UNICODE, ids=[f"U+{ord(c):04X}" for c in UNICODE])
@pytest.mark.parametrize("key", ["name", "description", "figure", "plant.name", "set.name"])
def test_refused_characters_in_names_are_named_by_code_point(tmp_path, key, ch):
    doc = tomllib.loads(_base_text())
    p = tuple(key.split("."))
    doc = _set(doc, p, "case" + ch + "x")
    f = tmp_path / "u.toml"
    f.write_text(toml_dumps(doc))
    r = run_cli("validate", str(f))
    assert_input_error(r, f"{key} = ", f"U+{ord(ch):04X}")
    assert ch not in r.err  # printed escaped, never raw


@pytest.mark.slow
@pytest.mark.parametrize("key, value", [("plant.m11", 1e308), ("envelope.eta.psi0", 1e308),
                                        ("controller.k_eta", 1e308), ("simulation.dt", 1e308),
                                        ("simulation.t_final", 5e-324), ("human.gain", [1e308, 1.0, 0.3]),
                                        ("controller.model", {"m11": 1e308})])
def test_the_issues_nonsense_values_name_the_key_written(tmp_path, key, value):
    doc = tomllib.loads(_base_text())
    p = tuple(key.split("."))
    if p[0] == "controller" and p[-1] == "model":
        doc["controller"]["model"] = value
        key = "controller.model.m11"
    else:
        doc = _set(doc, p, value)
    f = tmp_path / "v.toml"
    f.write_text(toml_dumps(doc))
    r = fastest("validate", str(f))
    assert_input_error(r, key)
    assert "initial" not in r.err_lines[0].split(": ")[1]  # not blamed on the initial state
    r.assert_fast(key)


@pytest.mark.slow
def test_every_key_path_of_a_shipped_file_with_a_wrong_value(tmp_path):
    """Every key path of paper-fig3-pa1.toml given every other type, extreme and edge numbers, deleted, or
    joined by an unknown key: ``validate`` gives one line per file; a strict mutation is refused naming
    the path (or, for an unknown key, the key added under it)."""
    base = tomllib.loads(_base_text())
    cases = []
    for i, (p, label, strict, doc) in enumerate(mutations(base, toml=True)):
        f = tmp_path / f"m{i}.toml"
        f.write_text(toml_dumps(doc))
        cases.append((f, p, label, strict))
    assert len(cases) > 500
    chunks = [cases[i:i + 150] for i in range(0, len(cases), 150)]
    runs = list(POOL.map(lambda ch: run_cli("validate", *[str(c[0]) for c in ch]), chunks))
    checked = 0
    for ch, r in zip(chunks, runs):
        assert r.rc in (0, 2) and "unexpected failure" not in r.err and "Traceback" not in r.err, r.err[-2000:]
        assert r.maxrss_kb < MAX_RSS_KB
        by_file = {}
        for line in r.out.splitlines() + r.err_lines:
            m = re.match(rf"(?:ok |{re.escape(ERROR)})(\S+?\.toml)", line)
            assert m, line
            assert m.group(1) not in by_file, line
            by_file[m.group(1)] = line
        for f, p, label, strict in ch:
            line = by_file.pop(str(f))
            if strict:
                where = _dotted(p) + (".zz_unknown" if label == "unknown key" else "")
                assert line.startswith(ERROR), (where, label, line)
                named = line[len(ERROR) + len(str(f)) + 2:]
                assert named.startswith(where) or any(named.startswith(_dotted(p[:k]) + " ") or
                                                      named.startswith(_dotted(p[:k]) + ":")
                                                      for k in range(1, len(p))), (where, label, line)
                checked += 1
        assert not by_file, by_file
    assert checked > 300


# --------------------------------------------------------------------------------------
# Witnesses
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def witness_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("witnesses")
    r = run_cli("claims", "--profile", "quick", "--witness-dir", str(d), "--only", ",".join(WITNESS_CLAIMS),
                timeout=900)
    assert r.rc == 0, r.err[-2000:]
    assert sorted(f.stem for f in d.glob("*.json")) == sorted(c.replace("/", "_") for c in WITNESS_CLAIMS)
    return d


#: one falsified claim of every family that writes a witness (the quick profile finds each within seconds)
WITNESS_CLAIMS = ("thm1.autonomy", "fig5.ftppc", "margins.settled", "plant.energy-decay", "sym.eq27-28.printed-2k",
                  "assumption.compact/P_a2", "thm3.switching", "thm3.invariance/P_a3", "thm3.invariance.human-only/P_a1")


_DRIVER = """
import contextlib, io, json, os, sys, time
from usv_verify.cli import main
for argv in json.load(open(sys.argv[1])):
    err, out = io.StringIO(), io.StringIO()
    t = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
        except BaseException as e:
            rc = f"escaped {type(e).__name__}: {e}"
    print(json.dumps({"argv": argv, "rc": rc, "err": err.getvalue()[-3000:], "out": out.getvalue()[-500:],
                      "s": time.perf_counter() - t}), flush=True)
"""


@pytest.mark.slow
def test_every_field_of_every_witness_family_mutated(witness_dir, tmp_path):
    """Every field of every witness written in this session, replaced by other types and extreme numbers or
    deleted, replayed through ``usv_verify.cli.main``: exit 2 with one line, or a replay verdict (0 / 1)
    with one line on stdout; never an unexpected failure; no case over 20 s; each driver under 1 GB."""
    cases, meta = [], {}
    for w in sorted(witness_dir.glob("*.json")):
        doc = json.loads(w.read_text())
        for i, (p, label, strict, mutated) in enumerate(mutations(doc, toml=False)):
            f = tmp_path / f"{w.stem}.{i}.json"
            f.write_text(json.dumps(mutated))
            cases.append(["replay", str(f)])
            meta[str(f)] = (w.stem, _dotted(p), label)
    assert len(cases) > 2000
    n = POOL._max_workers
    parts = [cases[i::n] for i in range(n)]
    for k, part in enumerate(parts):
        (tmp_path / f"cases{k}.json").write_text(json.dumps(part))
    runs = list(POOL.map(lambda k: run_cli(str(tmp_path / f"cases{k}.json"), code=_DRIVER, timeout=900), range(n)))
    seen = 0
    for r in runs:
        assert r.rc == 0, r.err[-3000:]
        assert r.maxrss_kb < MAX_RSS_KB, r.maxrss_kb
        for line in r.out.splitlines():
            if not line.startswith('{"argv"'):  # a solver's banner written to the file descriptor itself
                continue
            d = json.loads(line)
            what = meta[d["argv"][1]]
            seen += 1
            err = [ln for ln in d["err"].splitlines() if ln.strip()]
            assert d["rc"] in (0, 1, 2), (what, d["rc"], d["err"])
            assert "unexpected failure" not in d["err"] and "Traceback" not in d["err"], (what, d["err"])
            assert d["s"] < 20.0, (what, d["s"])
            if d["rc"] == 2:
                assert len(err) == 1 and err[0].startswith(ERROR) and len(err[0]) < 1000, (what, d["err"])
            else:
                assert not err, (what, d["err"])
                assert d["out"].strip(), what
    assert seen == len(cases)


def _genuine(witness_dir: Path, stem: str) -> dict:
    return json.loads((witness_dir / f"{stem}.json").read_text())


def _forged(tmp_path: Path, doc, name="w.json") -> Path:
    f = tmp_path / name
    f.write_text(json.dumps(doc) if not isinstance(doc, (str, bytes)) else doc) if not isinstance(doc, bytes) \
        else f.write_bytes(doc)
    return f


@pytest.mark.slow
def test_the_issues_witness_cases(witness_dir, tmp_path):
    thm1 = _genuine(witness_dir, "thm1.autonomy")
    inv = _genuine(witness_dir, "thm3.invariance_P_a3")
    cases = {}
    cases["non-UTF-8"] = (_forged(tmp_path, json.dumps(thm1).replace("quick", "qu\xe9ck").encode("latin-1"),
                                  "latin1.json"), "not UTF-8")
    for kind, val in (("list", ["thm1.autonomy"]), ("table", {"id": "thm1.autonomy"})):
        cases[f"claim_id {kind}"] = (_forged(tmp_path, {**thm1, "claim_id": val}, f"cid-{kind}.json"), "claim_id")
    d = copy.deepcopy(inv)
    d["witness"]["refine"] = 0
    cases["refine 0"] = (_forged(tmp_path, d, "refine.json"), "witness.refine")
    d = copy.deepcopy(thm1)
    d["witness"]["input"]["eta0"] = [0.0, 0.0]
    cases["eta0 length"] = (_forged(tmp_path, d, "eta0.json"), "witness.input.eta0")
    d = copy.deepcopy(thm1)
    d["witness"]["input"]["dt"] = 1e-6
    cases["dt 1e-6"] = (_forged(tmp_path, d, "dt.json"), "witness.input.dt")
    d = copy.deepcopy(inv)
    fam = d["witness"]["case"]["family"]
    fam["n_segments"] = 10**9
    cases["n_segments 1e9"] = (_forged(tmp_path, d, "nseg.json"), "witness.case")
    deep = '{"claim_id": "thm1.autonomy", "witness": ' + "[" * 100000 + "]" * 100000 + "}"
    cases["deep JSON"] = (_forged(tmp_path, deep, "deep.json"), "deep")
    cases["2 MB"] = (_forged(tmp_path, json.dumps({**thm1, "pad": "x" * 2_000_000}), "big.json"), "at most 1000000")
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    cases["FIFO"] = (fifo, "FIFO")
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    cases["/dev/zero"] = (link, "character device")
    cases["NaN literal"] = (_forged(tmp_path, json.dumps(thm1).replace('"dt": 0.0025', '"dt": NaN'), "nan.json"),
                            "NaN")

    # refused while reading (no claim imported): one process each, timed
    at_read = ("non-UTF-8", "deep JSON", "2 MB", "FIFO", "/dev/zero", "NaN literal")

    def one(item):
        label, (path, rule) = item
        return label, rule, run_cli("replay", str(path), timeout=60)

    for label, rule, r in POOL.map(one, [(k, cases[k]) for k in at_read]):
        assert_input_error(r, rule)
        assert r.seconds < 10, (label, r.seconds)
    # refused by the validators: through usv_verify.cli.main in one driver process (the claims registry
    # is imported once)
    rest = [k for k in cases if k not in at_read]
    (tmp_path / "cases.json").write_text(json.dumps([["replay", str(cases[k][0])] for k in rest]))
    r = run_cli(str(tmp_path / "cases.json"), code=_DRIVER, timeout=300)
    assert r.rc == 0 and r.maxrss_kb < MAX_RSS_KB, r.err[-2000:]
    results = [json.loads(ln) for ln in r.out.splitlines() if ln.startswith('{"argv"')]
    assert len(results) == len(rest)
    for label, d in zip(rest, results):
        err = [ln for ln in d["err"].splitlines() if ln.strip()]
        assert d["rc"] == 2 and len(err) == 1 and err[0].startswith(ERROR), (label, d)
        assert cases[label][1] in err[0], (label, err[0])
        assert d["s"] < 10, (label, d["s"])


@pytest.mark.slow
def test_a_continuous_witness_with_zero_tolerances_is_refused(witness_dir, tmp_path):
    thm1 = _genuine(witness_dir, "thm1.autonomy")
    w = copy.deepcopy(thm1["witness"])
    w["claim_id"] = "thm1.autonomy.continuous"
    doc = {"claim_id": "thm1.autonomy.continuous",
           "witness": {"claim_id": w["claim_id"], "input": w["input"],
                       "integrator": {"method": "DOP853", "rtol": 0.0, "atol": 0.0}}}
    assert_input_error(run_cli("replay", str(_forged(tmp_path, doc))), "witness.integrator.rtol")


# --------------------------------------------------------------------------------------
# Options and the environment
# --------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("args, must", [
    (("--control-every", "9" * 20), "--control-every"),
    (("--t-final", "1", "--control-every", "1000"), "longer than the horizon"),
    (("--dt", "1e308"), "--dt"),
    (("--t-final", "5e-324"), "no step"),
    (("--t-final", "1e5", "--dt", "0.0001"), "exceeds the limit"),
    (("--t-final", "nan"), "--t-final"),
    (("--record-every", "0"), "--record-every"),
], ids=["20-digit-control-every", "period-beyond-horizon", "dt-1e308", "t-final-tiny", "too-many-steps", "nan",
        "record-every-0"])
def test_numeric_options_exit_2(args, must):
    assert_input_error(run_cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", *args), must)


def test_engine_variable_is_validated():
    r = run_cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", env={"USV_VERIFY_ENGINE": "bogus"})
    assert_input_error(r, "USV_VERIFY_ENGINE")


def test_the_worker_count_is_bounded():
    assert_input_error(run_cli("check", "--profile", "quick", "--scheduler", "processes:" + "9" * 20),
                       "processes:N")


# --------------------------------------------------------------------------------------
# Writes
# --------------------------------------------------------------------------------------


def test_out_refuses_special_files(tmp_path):
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    (tmp_path / "adir").mkdir()
    for target, kind in ((fifo, "special file"), (Path("/dev/null"), "special file"), (tmp_path / "adir", "directory")):
        r = run_cli("simulate", "--scenario", "paper-fig3-pa1", "--mode", "auto", "--t-final", "1",
                    "--out", str(target), timeout=60)
        assert_input_error(r, "--out", kind)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_write_pair_atomic_replaces_both_or_neither(tmp_path, monkeypatch):
    from usv_verify.output import atomic

    html, js = tmp_path / "safety-report.html", tmp_path / "results.json"
    atomic.write_pair_atomic({html: "<p>old</p>", js: '{"v": "old"}'})
    assert html.read_text() == "<p>old</p>" and js.read_text() == '{"v": "old"}'

    real_write = atomic._write_all
    calls = {"n": 0}

    def full_disk_on_second(fd, data):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_write(fd, data)

    monkeypatch.setattr(atomic, "_write_all", full_disk_on_second)
    with pytest.raises(OSError) as info:
        atomic.write_pair_atomic({html: "<p>new</p>", js: '{"v": "new"}'})
    assert info.value.errno == errno.ENOSPC
    assert html.read_text() == "<p>old</p>" and js.read_text() == '{"v": "old"}'  # the old pair, intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json", "safety-report.html"]  # no temporaries

    # a failed second rename: the first is rolled back
    monkeypatch.setattr(atomic, "_write_all", real_write)
    real_replace = os.replace
    seen = {"n": 0}

    def failing_second_rename(src, dst):
        if str(src).endswith(".tmp"):
            seen["n"] += 1
            if seen["n"] == 2:
                raise OSError(errno.EIO, "injected")
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", failing_second_rename)
    with pytest.raises(OSError, match="injected"):
        atomic.write_pair_atomic({html: "<p>new</p>", js: '{"v": "new"}'})
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    assert html.read_text() == "<p>old</p>" and js.read_text() == '{"v": "old"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json", "safety-report.html"]

    atomic.write_pair_atomic({html: "<p>new</p>", js: '{"v": "new"}'})
    assert html.read_text() == "<p>new</p>" and js.read_text() == '{"v": "new"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json", "safety-report.html"]


def test_the_planted_fault_a_plain_two_step_write_leaves_a_mismatched_pair(tmp_path, monkeypatch):
    """What the pair write protects against: two write_atomic calls with ENOSPC on the second leave a new
    JSON beside the old HTML (the issue's mismatched pair)."""
    from usv_verify.output import atomic

    html, js = tmp_path / "safety-report.html", tmp_path / "results.json"
    atomic.write_pair_atomic({html: "<p>old</p>", js: '{"v": "old"}'})
    real_write = atomic._write_all
    calls = {"n": 0}

    def full_disk_on_second(fd, data):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, "no space")
        real_write(fd, data)

    monkeypatch.setattr(atomic, "_write_all", full_disk_on_second)
    atomic.write_atomic(js, '{"v": "new"}')
    with pytest.raises(OSError):
        atomic.write_atomic(html, "<p>new</p>")
    assert js.read_text() == '{"v": "new"}' and html.read_text() == "<p>old</p>"


# --------------------------------------------------------------------------------------
# The library side of the limits (planted faults: each check can fail)
# --------------------------------------------------------------------------------------


def test_read_bounded_refuses_what_it_must_and_reads_what_it_may(tmp_path):
    ok = tmp_path / "ok.txt"
    ok.write_bytes(b"abc")
    assert lim.read_bounded(ok, 3) == b"abc"
    with pytest.raises(lim.FileRefused, match="at most 2"):
        lim.read_bounded(ok, 2)
    link = tmp_path / "link.txt"
    link.symlink_to(ok)
    assert lim.read_bounded(link, 10) == b"abc"  # a link to a regular file is fine
    with pytest.raises(lim.FileRefused, match="more than 100"):
        lim.read_bounded("/proc/self/maps", 100)  # reports size 0; the read itself is bounded


def test_nesting_is_measured_outside_strings():
    assert lim.text_nesting(b'x = "[[[[[[" # [[[[\ny = [[1]]', "toml") == 2
    assert lim.text_nesting(b"a.b.c = 1\nx = [1.5, 2.5]", "toml") == 3
    assert lim.text_nesting(b"x = [1.5, 2.5]", "toml") == 2  # a float reads as one dot, as before
    assert lim.toml_value_count(b'x = [1, 2, 3] # a, b = c\ny = "a,b=c"\n[t]\nz = {p = 1, q = 2}') == 8
    assert lim.text_nesting(b'{"a": "[[[[\\"[[", "b": [[[]]]}', "json") == 4
    assert lim.tree_too_deep({"a": [[[1]]]}, 3) == "a[0][0]"
    assert lim.tree_too_deep({"a": [[[1]]]}, 4) is None
    assert lim.tree_too_deep({"a": [1.0, {"b": [[2]]}]}, 3) == "a[1].b"  # a mixed list is walked


def test_a_joystick_at_the_segment_limit_is_within_the_value_limit():
    n = lim.MAX_SEGMENTS
    text = ("[human]\nkind = \"piecewise\"\ntimes = [" + ", ".join(f"{0.001 * i:.3f}" for i in range(n))
            + "]\nvalues = [" + ", ".join("[0.5, -0.25, 1.0]" for _ in range(n)) + "]\n").encode()
    assert len(text) < lim.MAX_FILE_BYTES
    assert 4 * n - 2 <= lim.toml_value_count(text) < lim.MAX_TOML_VALUES


def test_the_memory_estimate_check_can_refuse(tmp_path, monkeypatch):
    from usv_verify.scenarios.config import load_scenario
    from usv_verify.scenarios.config_errors import ConfigError

    monkeypatch.setattr(lim, "MAX_RUN_BYTES", 1000)
    with pytest.raises(ConfigError, match="MiB"):
        load_scenario(SHIPPED)


def test_constraint_groups_refuse_many_rows_before_enumerating():
    import numpy as np
    from usv_verify.errors import InvalidParameter
    from usv_verify.model.constraints import Polytope, constraint_groups

    m = 3000
    rng = np.random.default_rng(0)
    P = Polytope(S=rng.normal(size=(m, 3)), T=-np.ones(m))
    t0 = time.monotonic()
    with pytest.raises(InvalidParameter, match="at most 24 constraint rows"):
        constraint_groups(P)
    assert time.monotonic() - t0 < 0.5
