"""Markers for the two test sets: the fast set (``pytest``) and the slow rest (``pytest -m slow``).

A parametrised check that repeats one comparison over several cases keeps its first case in the fast
set and moves the others to the slow set (:func:`first_fast`), so that every check still runs before
each commit on one case, and on every case in CI (``.ci/run`` runs both sets)."""

import pytest

slow = pytest.mark.slow


def first_fast(values):
    """``values`` for ``parametrize``: the first as given, the rest marked ``slow``."""
    values = list(values)
    return values[:1] + [pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=slow) for v in values[1:]]
