"""Small validators shared by the frozen parameter classes."""

from __future__ import annotations

import math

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
