"""The long set (``tests/_marks.LONG``) names tests that exist, and marking follows the list."""

import re
from pathlib import Path

import _marks

ROOT = Path(__file__).resolve().parents[1]


def test_every_long_entry_names_a_test_and_a_reason():
    for nodeid, why in _marks.LONG:
        path, name = nodeid.split("::", 1)
        func = re.match(r"[A-Za-z_0-9]+", name).group()
        assert f"def {func}(" in (ROOT / path).read_text(), nodeid
        assert re.match(r"\d+ s; \S", why), (nodeid, why)  # its time here and its CI sibling


def test_long_reason_matches_ids_prefixes_and_every_fourth_fault_site():
    first = _marks.LONG[0][0]
    assert _marks.long_reason(first) is not None
    assert _marks.long_reason(first + "[case]") is not None  # a parametrised case of a listed test
    assert _marks.long_reason(first + "_and_more") is None  # another test whose name starts alike
    assert _marks.long_reason("tests/x.py::test_y") is None
    kept = [k for k in range(41) if _marks.long_reason("tests/x.py::test_y", k) is None]
    assert kept == list(range(0, 41, _marks.FAULT_REACH_EVERY))
