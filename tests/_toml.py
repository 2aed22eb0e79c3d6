"""A minimal TOML writer for the tests (the subset the scenario files use, plus nan and inf), shared by the
config fuzzer (tests/scenarios/test_config.py, tables as headers) and the hostile corpus (tests/cli/test_hostile_corpus.py,
every table inline); tomllib reads back the same document."""

from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def key(k: str) -> str:
    return k if _BARE.fullmatch(k) else json.dumps(k)


def value(v) -> str:
    """An inline TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # \uXXXX escapes are TOML escapes too
    if isinstance(v, list):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot serialise {type(v).__name__}")


def dumps_inline(doc: dict) -> str:
    """The document with every table inline."""
    return "\n".join(f"{key(k)} = {value(v)}" for k, v in doc.items()) + "\n"
