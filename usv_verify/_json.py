"""The package's one JSON encoding of analysis values (numpy arrays and scalars, dataclasses, enums).

Non-finite numbers are the strings ``"nan"``, ``"inf"`` and ``"-inf"`` (as ``docs/results.schema.json``
documents), so every document made from :func:`jsonable` is strict JSON (``allow_nan=False``); a value
that does not exist stays ``None`` (null). A base module, so that an analysis (layer ``analyses``) and the
claims and session above it encode alike.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["jsonable"]


def jsonable(x: Any) -> Any:
    """A JSON-serialisable copy of ``x`` (numpy arrays and scalars to lists and floats): the package's one
    JSON encoding, with non-finite numbers as the strings ``"nan"``, ``"inf"``, ``"-inf"`` (documented in
    ``docs/results.schema.json``), so every document it makes is strict JSON."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if np.isfinite(f) else repr(f)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (complex, np.complexfloating)):
        return [jsonable(float(x.real)), jsonable(float(x.imag))]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if hasattr(x, "value") and isinstance(getattr(x, "value"), str):
        return x.value
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        doc = {f.name: jsonable(getattr(x, f.name)) for f in dataclasses.fields(x) if f.init}
        return {"__type__": type(x).__name__, **doc}
    return x
