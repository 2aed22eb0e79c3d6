"""The pytest edge: the one place the test run reads its environment.

``HYPOTHESIS_PROFILE`` (default ``standard``) selects the budget and the Hypothesis settings profile;
``USV_VERIFY_ENGINE`` (default ``auto``; a mutation run sets ``numpy``) the engine every simulation of the
session prefers. Both are read once, here, and checked; the package itself reads neither. Tests get them
as fixtures: ``budget`` (the session's :class:`~usv_verify.profiles.Budget`), ``run_context`` (a fresh
:class:`~usv_verify.claims.context.RunContext` per test) and ``numpy_engine`` (the numpy reference engine
forced inside one test, for a fault planted by monkeypatching a module function, which the compiled kernel
would not run).
"""

import contextlib
import os

import pytest
from hypothesis import settings

from usv_verify.profiles import get_budget, profile_from_environment, register_hypothesis_profiles
from usv_verify.sim.compiled import check_engine, preferred_engine

PROFILE = profile_from_environment()
ENGINE = check_engine("USV_VERIFY_ENGINE", os.environ.get("USV_VERIFY_ENGINE") or "auto")

register_hypothesis_profiles()
settings.load_profile(PROFILE)

_SESSION = contextlib.ExitStack()


#: the profiles in which tests marked ``long_study`` are left to the report and the gate
SHORT_PROFILES = ("standard", "ci", "quick")


def pytest_configure(config):
    _SESSION.enter_context(preferred_engine(ENGINE))
    config.addinivalue_line("markers", "long_study(reason): a study the standard and quick profiles leave to "
                                       "the report or the gate (run with HYPOTHESIS_PROFILE=dev)")


def pytest_report_header(config):
    b = get_budget(PROFILE)
    return (f"usv-verify profile: {b.name} (max_examples={b.max_examples}, sim_batch={b.sim_batch}, "
            f"sim_batches={b.sim_batches}, derandomize={b.derandomize}, seed={b.seed}); engine {ENGINE}")


def _mark_long(items) -> None:
    """Mark the long set (``tests/_marks.LONG``) ``slow`` and ``long``."""
    from _marks import long_reason
    reach = [it for it in items if it.nodeid.startswith(
        "tests/model/test_fault_reach.py::test_a_fault_planted_as_a_value_reaches_the_auto_engine[")]
    index = {it.nodeid: k for k, it in enumerate(sorted(reach, key=lambda it: it.nodeid))}
    for item in items:
        if long_reason(item.nodeid, index.get(item.nodeid)) is not None:
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.long)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    _mark_long(items)
    if PROFILE not in SHORT_PROFILES:
        return
    for item in items:
        mark = item.get_closest_marker("long_study")
        if mark is not None:
            item.add_marker(pytest.mark.skip(reason=f"{mark.args[0] if mark.args else 'long study'} "
                                                    f"(profile {PROFILE}; run with HYPOTHESIS_PROFILE=dev)"))


def pytest_unconfigure(config):
    _SESSION.close()


@pytest.fixture(scope="session")
def budget():
    """The session's budget (``HYPOTHESIS_PROFILE``)."""
    return get_budget(PROFILE)


@pytest.fixture(scope="session")
def shared_context(budget):
    """One run context for the whole session (per process): for the property runs, whose claims share
    campaigns as the CLI's do. Never for a planted fault (use ``run_context``)."""
    from usv_verify.claims.context import RunContext
    return RunContext(budget=budget, engine=None)  # the enclosing block's engine (the session's, or numpy_engine's)


@pytest.fixture
def run_context(budget):
    """A fresh run context for one test: the session's budget and engine, caches of its own."""
    from usv_verify.claims.context import RunContext
    return RunContext(budget=budget, engine=None)  # the enclosing block's engine (the session's, or numpy_engine's)


@pytest.fixture
def numpy_engine():
    """Inside the test, every simulation runs on the numpy reference engine."""
    with preferred_engine("numpy"):
        yield
