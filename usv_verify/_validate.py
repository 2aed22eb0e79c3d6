"""Small validators shared by the frozen parameter classes, the limits on input and work, and the
bounded reader of input files.

The limits (``MAX_*``) are in one place so that every layer enforces the same numbers before any
work: the scenario loader, the witness validators, the command line and the model's constraint
groups read them from here. ``docs/limits.md`` lists them with their reasons. :func:`read_bounded`
is the one function that opens an input file (a scenario file or a witness): regular files only,
symbolic links resolved and checked, at most :data:`MAX_FILE_BYTES` read.
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

import numpy as np

from usv_verify.errors import InvalidParameter


def finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise InvalidParameter(name, value, "must be a real number") from err
    if not math.isfinite(v):
        raise InvalidParameter(name, value, "must be finite")
    return v


def positive(name: str, value: float) -> float:
    v = finite(name, value)
    if not v > 0.0:
        raise InvalidParameter(name, value, "must be > 0")
    return v


def nonnegative(name: str, value: float) -> float:
    v = finite(name, value)
    if not v >= 0.0:
        raise InvalidParameter(name, value, "must be >= 0")
    return v


def finite_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidParameter(name, value, "must be an array of real numbers") from err
    if shape is not None and arr.shape != shape:
        raise InvalidParameter(name, value, f"must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter(name, value, "all entries must be finite")
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def positive_vector3(name: str, value) -> np.ndarray:
    arr = finite_array(name, np.broadcast_to(np.asarray(value, dtype=float), (3,)), (3,))
    if not np.all(arr > 0):
        raise InvalidParameter(name, value, "every entry must be > 0")
    return arr


# --------------------------------------------------------------------------------------
# Limits on input and work (docs/limits.md lists them with their reasons)
# --------------------------------------------------------------------------------------

#: largest scenario file or witness file read (bytes)
MAX_FILE_BYTES = 1_000_000
#: deepest nesting of tables/arrays (TOML) or objects/arrays (JSON); the files need at most 6
MAX_NESTING = 32
#: most value separators (``,`` and ``=`` outside strings and comments) of a TOML file, counted before
#: the parser: tomllib spends about 7 us per array entry here, so 150,000 entries (a 900 KB file) cost
#: over a second; a piecewise joystick at the MAX_SEGMENTS limit writes 40,000 (times, three per value)
MAX_TOML_VALUES = 60_000
#: most constraint rows of a set: the groups of Remark 4 are every 3-row subset (C(m, 3)), which the
#: simulator evaluates at every step; C(24, 3) = 2,024 groups
MAX_CONSTRAINT_ROWS = 24
#: most entries of a piecewise joystick (``human.times``) and lever segments of a witness's family
MAX_SEGMENTS = 10_000
#: most plant steps ``t_final/dt`` of one run read from a file (scenario, witness) or the command line
MAX_RUN_STEPS = 1_000_000
#: the plant step and horizon a file or the command line may ask for (s)
DT_RANGE = (1e-6, 1.0)
MAX_T_FINAL = 1e5
#: most samples kept per run in a time series (``simulate --out``: ``n_steps / (control_every * record_every)``);
#: each costs about 3 KB while the JSON is written (45 floats as arrays, Python floats and text)
MAX_SERIES_SAMPLES = 200_000
#: most memory one run's arrays may need by the estimate of :func:`run_memory_estimate` (bytes)
MAX_RUN_BYTES = 512 * 2**20
#: the batch the loader's memory estimate assumes (the invariance campaigns' largest batch of one task)
MEMORY_CHECK_BATCH = 512
#: largest magnitude of a number under a witness's replay inputs (``input``, ``case``, ``domain``,
#: ``integrator``): the claims' domains stay within 1e12 (the widest strategy, eps of Remark 2), and
#: squares of it stay finite
MAX_WITNESS_MAGNITUDE = 1e12
#: most entries of one array of a witness's replay inputs
MAX_WITNESS_ARRAY = 10_000
#: longest ``name`` / ``figure`` and ``description`` of a scenario (characters)
MAX_NAME_CHARS = 100
MAX_DESCRIPTION_CHARS = 2_000

#: Unicode categories refused in names and descriptions: control, format (bidirectional overrides,
#: zero-width characters), line and paragraph separators
REFUSED_CATEGORIES = {"Cc": "a control character", "Cf": "a format character",
                      "Zl": "a line separator", "Zp": "a paragraph separator"}


def run_memory_estimate(batch: int, n_groups: int, n_series_samples: int = 0) -> int:
    """Bytes one simulation's arrays need, estimated (an upper bound of the leading terms).

    Per scenario of the batch: about 60 state-sized arrays of 3 floats, 8 arrays of the group
    coordinates (``n_groups`` x 3) during a step, and 45 floats per kept series sample (15 signals
    of 3 entries).
    """
    per_row = 8 * (60 * 3 + 8 * 3 * n_groups + 45 * n_series_samples)
    return int(batch) * per_row


def refused_character(text: str) -> str | None:
    """The first character of ``text`` in :data:`REFUSED_CATEGORIES`, described with its code point."""
    import unicodedata

    for i, ch in enumerate(text):
        cat = unicodedata.category(ch)
        if cat in REFUSED_CATEGORIES:
            return f"U+{ord(ch):04X} ({REFUSED_CATEGORIES[cat]}, category {cat}) at position {i}"
    return None


def printable(text: object, limit: int = 200) -> str:
    """``text`` safe for a terminal line: refused characters written as ``\\u202e``, bounded length."""
    import unicodedata

    s = str(text)
    if len(s) > limit:
        s = s[: limit - 3] + "..."
    return "".join(f"\\u{ord(c):04x}" if unicodedata.category(c) in REFUSED_CATEGORIES else c for c in s)


# --------------------------------------------------------------------------------------
# Bounded reads of regular files
# --------------------------------------------------------------------------------------


class FileRefused(InvalidParameter):
    """A file that is not read: not a regular file, too large, unreadable. ``reason`` says which."""

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(path, None, reason)
        self.reason = reason
        self.args = (f"{printable(path)}: {reason}",)

    def __str__(self) -> str:
        return self.args[0]


def _kind(mode: int) -> str:
    import stat

    for test, word in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return word
    return "not a regular file"


def read_bounded(path, limit: int = MAX_FILE_BYTES, what: str = "file") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them; else :class:`FileRefused`.

    Symbolic links are resolved and their target checked; a FIFO, device, socket or directory is
    refused before it is opened (and the file is opened non-blocking, so one swapped in between
    cannot hang the read); the size is checked before and during the read (``/proc`` files report 0).
    """
    import stat

    p = os.fspath(path)
    name = p if isinstance(p, str) else os.fsdecode(p)
    try:
        real = os.path.realpath(p, strict=True)
        st = os.stat(real)
    except (OSError, RuntimeError) as err:
        raise FileRefused(name, f"cannot read the {what}: {getattr(err, 'strerror', None) or err}") from None
    link = f" (a symbolic link to {printable(real)})" if os.path.islink(p) else ""
    if not stat.S_ISREG(st.st_mode):
        raise FileRefused(name, f"the {what} is {_kind(st.st_mode)}{link}; it must be a regular file")
    if st.st_size > limit:
        raise FileRefused(name, f"the {what} has {st.st_size} bytes{link}; at most {limit} are read")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(real, flags)
    except OSError as err:
        raise FileRefused(name, f"cannot read the {what}: {err.strerror or err}") from None
    try:
        st2 = os.fstat(fd)
        if not stat.S_ISREG(st2.st_mode) or (st2.st_dev, st2.st_ino) != (st.st_dev, st.st_ino):
            raise FileRefused(name, f"the {what} changed while it was opened; it must be a regular file")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as err:
        raise FileRefused(name, f"cannot read the {what}: {err.strerror or err}") from None
    finally:
        os.close(fd)
    if total > limit:
        raise FileRefused(name, f"the {what} has more than {limit} bytes; at most {limit} are read")
    return b"".join(chunks)


# --------------------------------------------------------------------------------------
# Nesting depth, before and after parsing
# --------------------------------------------------------------------------------------

_JSON_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)
_TOML_SKIP = re.compile(rb'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*')


#: a run of dotted-key parts (``a.b."c".d``, the strings already removed); floats give runs of one dot
_TOML_DOTS = re.compile(rb"(?<![A-Za-z0-9_-])(?:[A-Za-z0-9_-]*+[ \t]*+\.[ \t]*+)++")
#: the same runs with at least two dots (a float has one): the only ones whose count is read
_TOML_DOTS2 = re.compile(rb"(?<![A-Za-z0-9_-])(?:[A-Za-z0-9_-]*+[ \t]*+\.[ \t]*+){2,}+")


def text_nesting(data: bytes, kind: str) -> int:
    """The deepest nesting of a JSON or TOML text (``kind``), strings and comments left out: brackets,
    and for TOML also dotted keys (``a.b.c = 1`` is three tables deep; tomllib needs quadratic time
    for thousands of parts).

    A linear scan (regular expressions and numpy), run before the parser so that a file nested
    thousands deep never reaches its recursion.
    """
    stripped = (_JSON_STRINGS if kind == "json" else _TOML_SKIP).sub(b"", data)
    b = np.frombuffer(stripped, dtype=np.uint8)
    if b.size == 0:
        return 0
    step = ((b == ord("[")) | (b == ord("{"))).astype(np.int32) - ((b == ord("]")) | (b == ord("}")))
    depth = int(max(0, np.cumsum(step).max()))
    if kind != "json":
        dots = max((m.group().count(b".") + 1 for m in _TOML_DOTS2.finditer(stripped)), default=0)
        if not dots and _TOML_DOTS.search(stripped):
            dots = 2
        depth = max(depth, dots)
    return depth


def toml_value_count(data: bytes) -> int:
    """The value separators of a TOML text (``,`` and ``=``, strings and comments left out): an upper
    bound on its key/value pairs plus array entries, the parser's work, counted in linear time."""
    stripped = _TOML_SKIP.sub(b"", data)
    return stripped.count(b",") + stripped.count(b"=")


def tree_too_deep(obj: Any, limit: int = MAX_NESTING) -> str | None:
    """The key path of the first container of ``obj`` nested deeper than ``limit`` (iterative), or None."""
    stack = [(obj, "", 0)]
    while stack:
        x, path, depth = stack.pop()
        if isinstance(x, (dict, list)):
            if depth >= limit:
                return path or "(top level)"
            if isinstance(x, list) and not {dict, list} & set(map(type, x)):
                continue  # a list of scalars (the common case, tested in C)
            items = x.items() if isinstance(x, dict) else enumerate(x)
            for k, val in items:
                if isinstance(val, (dict, list)):
                    sub = f"{path}.{k}" if isinstance(x, dict) and path else (str(k) if isinstance(x, dict)
                                                                               else f"{path}[{k}]")
                    stack.append((val, sub, depth + 1))
    return None


def read_json(path, what: str = "file") -> Any:
    """The JSON document in the file ``path``: :func:`read_bounded`, UTF-8, nesting at most
    :data:`MAX_NESTING` (checked on the text before the parser), no ``NaN``/``Infinity`` literals.
    Every problem is a :class:`FileRefused` naming the file."""
    import json

    name = os.fsdecode(os.fspath(path))
    raw = read_bounded(path, MAX_FILE_BYTES, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileRefused(name, f"the {what} is not UTF-8 ({err.reason} at byte {err.start})") from None
    depth = text_nesting(raw, "json")
    if depth > MAX_NESTING:
        raise FileRefused(name, f"the {what} nests objects or arrays {depth} deep; at most {MAX_NESTING} levels "
                                "(docs/limits.md)")

    def constant(word: str):
        raise ValueError(f"{word} is not a finite number")

    try:
        return json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as err:
        raise FileRefused(name, f"the {what} is not JSON: {err.msg} at line {err.lineno} column {err.colno}") from None
    except ValueError as err:  # NaN / Infinity literals, integers of more than 4300 digits
        raise FileRefused(name, f"the {what} is not valid JSON here: {printable(err, 200)}") from None
    except RecursionError:
        raise FileRefused(name, f"the {what} is nested too deep for the JSON parser; at most {MAX_NESTING} "
                                "levels") from None
