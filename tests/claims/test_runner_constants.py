"""A property claim's draws depend on its seed alone, not on which local modules the process has loaded.

Hypothesis mixes into its draws constants read from the source of loaded "local" modules (not under
site-packages, not test files): an editable install of usv_verify, a user's plugin file. The runner takes
them away while a claim runs (:func:`usv_verify.claims.runner.without_local_constants`).
"""

from __future__ import annotations

import contextlib
import importlib
import sys

from hypothesis import strategies as st

from usv_verify.claims import runner
from usv_verify.profiles import get_budget


def _draws(claim_id: str = "test.constants") -> list:
    seen: list = []
    runner.property_check(claim_id, st.floats(-1e6, 1e6, allow_nan=False), seen.append, get_budget("quick"),
                          domain="floats", max_examples=300)
    return seen


def _load_a_local_module(tmp_path, name: str, base: float) -> None:
    """A module outside site-packages, full of distinctive constants, imported into this process."""
    consts = ", ".join(f"{base + 7.3 * i!r}" for i in range(300))
    (tmp_path / f"{name}.py").write_text(f"VALUES = ({consts})\nNAME = 'a distinctive string constant'\n")
    sys.path.insert(0, str(tmp_path))
    try:
        importlib.import_module(name)
    finally:
        sys.path.remove(str(tmp_path))


def test_loading_a_local_module_does_not_change_a_claims_draws(tmp_path):
    before = _draws()
    _load_a_local_module(tmp_path, "usv_local_constants_a", 1000.0)
    assert _draws() == before


def test_the_check_fails_without_the_guard(tmp_path, monkeypatch):
    """Planted fault: the runner without the guard. The draws then change with the loaded modules (the
    test above would fail)."""
    monkeypatch.setattr(runner, "without_local_constants", contextlib.nullcontext)
    before = _draws()
    _load_a_local_module(tmp_path, "usv_local_constants_b", 5000.0)
    assert _draws() != before


def test_the_guard_takes_the_local_constants_away_and_restores_them():
    from hypothesis.internal.conjecture import providers

    original = providers._get_local_constants
    with runner.without_local_constants() as active:
        assert active
        assert len(providers._get_local_constants()) == 0
    assert providers._get_local_constants is original
