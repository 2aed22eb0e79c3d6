"""Reductions over a short last axis, written as elementwise chains.

numpy's ``a.max(axis=-1)``/``all``/``any`` take a slow path when the reduced
axis is short and the batch is long: for a (1000, 3) array ``max(axis=1)`` is
about 20x slower than two ``np.maximum`` calls on the columns (measured:
39 us vs 1.9 us; (1000, 8, 3) ``all(axis=-1)``: 126 us vs 12 us). The
simulator reduces over 3 degrees of freedom, 6 rows or 8 groups every step, so
these helpers matter. Results are identical (NaN handling as ``np.maximum``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["lastmax", "lastmin", "lastall", "lastany"]


def _chain(op, a):
    out = a[..., 0]
    for j in range(1, a.shape[-1]):
        out = op(out, a[..., j])
    return out


def lastmax(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=-1)`` (NaN-propagating like ``np.maximum``)."""
    return _chain(np.maximum, a)


def lastmin(a: np.ndarray) -> np.ndarray:
    """``a.min(axis=-1)``."""
    return _chain(np.minimum, a)


def lastall(a: np.ndarray) -> np.ndarray:
    """``a.all(axis=-1)`` for boolean ``a``."""
    return _chain(np.logical_and, a)


def lastany(a: np.ndarray) -> np.ndarray:
    """``a.any(axis=-1)`` for boolean ``a``."""
    return _chain(np.logical_or, a)
