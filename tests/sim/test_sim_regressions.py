"""Regressions of issue 16 in the simulation layer: chunked runs keep their engine, and the claim
runner accepts ``ids=None`` with a progress callback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_verify.claims import registry
from usv_verify.errors import InvalidParameter
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim import compiled
from usv_verify.sim.executor import SerialExecutor, merge_results, simulate_chunked
from usv_verify.sim.simulator import SimOptions, simulate
from usv_verify.sim.types import concatenate_results


def _batch(n=6):
    sc = get_scenario("paper-fig3-pa1")
    eta0 = np.tile(sc.eta0, (n, 1)) + np.linspace(0.0, 0.1, n)[:, None]
    return sc.problem(eta0=eta0, V0=np.zeros((n, 3)), names=tuple(f"r{i}" for i in range(n)))


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_merged_chunks_keep_the_engine_and_agree_with_one_batch(engine):
    if engine == "compiled" and not compiled.available():
        pytest.skip("numba is not installed")
    problem = _batch()
    opts = SimOptions(t_final=0.5, keep_series=False, engine=engine)
    whole = simulate(problem, "shared", opts)
    parts = [simulate(dataclasses.replace(problem, eta0=problem.eta0[r], V0=problem.V0[r],
                                          names=tuple(problem.names[i] for i in r)), "shared", opts)
             for r in ([0, 1], [2, 3, 4], [5])]
    merged = merge_results(parts)
    assert merged.engine == whole.engine == engine  # merge_results dropped it: chunked compiled said numpy
    assert merged.names == whole.names and merged.status == whole.status
    for f in dataclasses.fields(whole.summary):
        np.testing.assert_array_equal(getattr(merged.summary, f.name), getattr(whole.summary, f.name), f.name)


def test_chunked_simulation_reports_the_engine_it_ran():
    if not compiled.available():
        pytest.skip("numba is not installed")
    problem = _batch(5)
    res = simulate_chunked(problem, "shared", SimOptions(t_final=0.3, keep_series=False), chunk_size=2,
                           executor=SerialExecutor())
    assert res.engine == "compiled"


def test_parts_on_different_engines_say_so_and_no_parts_is_an_error():
    problem = _batch(2)
    a = simulate(problem, "human", SimOptions(t_final=0.1, keep_series=False, engine="numpy"))
    b = dataclasses.replace(a, engine="compiled")
    assert concatenate_results([a, b]).engine == "numpy+compiled"
    assert concatenate_results([a]) is a
    with pytest.raises(InvalidParameter, match="parts"):
        merge_results([])


def test_run_claims_with_no_ids_runs_every_claim_and_reports_progress(monkeypatch):
    """``run_claims(None, progress=cb)`` called ``len(None)`` (issue 16); the checks are stubbed
    (this is about the runner, not the claims)."""
    ran = []
    monkeypatch.setattr(registry, "execute", lambda c, budget=None: ran.append(c.id) or c.id)
    calls = []
    runs = registry.run_claims(None, progress=lambda *a: calls.append(a))
    ids = registry.claim_ids()
    assert ids and ran == ids and runs == ids
    seen = {a[2] for a in calls if len(a) > 2}
    assert set(ids) <= seen
    assert all(a[1] == len(ids) for a in calls)  # the total is the number of registered claims


# -- one enum coercion, one status vocabulary -------------------------------------------------------
def test_coerce_enum_takes_members_and_values_and_names_what_is_allowed():
    from usv_verify.errors import InvalidChoice, UnknownName, coerce_enum
    from usv_verify.sim.types import ClockMode

    assert coerce_enum(ClockMode, "clock", ClockMode.GLOBAL) is ClockMode.GLOBAL
    assert coerce_enum(ClockMode, "clock", "restart") is ClockMode.RESTART
    for bad in ("sometimes", None, ["restart"]):
        with pytest.raises(InvalidParameter) as err:
            coerce_enum(ClockMode, "clock", bad)
        e = err.value
        assert isinstance(e, InvalidChoice) and isinstance(e, UnknownName)  # callers of either still catch it
        assert e.name == "clock" and e.value == bad and e.valid == ["restart", "global"]
        assert "clock=" in str(e) and "restart, global" in str(e)


@pytest.mark.parametrize("make", [
    lambda: SimOptions(t_final=1.0, clock="sometimes"),
    lambda: SimOptions(t_final=1.0, blend="average"),
    lambda: simulate(_batch(1), "copilot", SimOptions(t_final=0.1)),
    lambda: __import__("usv_verify.model.human", fromlist=["Joystick"]).Joystick(kind="telepathic"),
    lambda: __import__("usv_verify.model.controller", fromlist=["FtppcGains"]).FtppcGains(form="other"),
    lambda: __import__("usv_verify.model.shared", fromlist=["blend"]).blend(np.ones((1, 1)), np.zeros(3),
                                                                           np.zeros(3), "average"),
], ids=["clock", "blend", "mode", "joystick-kind", "term-form", "blend-law"])
def test_every_enum_parameter_goes_through_the_one_coercion(make):
    from usv_verify.errors import InvalidChoice

    with pytest.raises(InvalidChoice):
        make()


def test_the_status_table_covers_every_stop_code_and_status():
    from usv_verify.sim import compiled as c
    from usv_verify.sim.types import STOP_CODES, Status, StopCode, stop_message

    assert set(STOP_CODES) == set(StopCode)
    assert {s for s, _ in STOP_CODES.values()} == set(Status) - {Status.SOLVER_FAILED}  # solve_ivp paths only
    # the kernel's integer constants are the table's codes
    assert [c.OK, c.DIVERGED, c.BREACHED, c.PRECONDITION, c.PLANT_DIVERGED] == [int(k) for k in StopCode]
    assert STOP_CODES[StopCode.OK][1] == "completed"
    assert stop_message(Status.DIVERGED, 1.23456, "why") == "diverged at t = 1.2346 s: why"
