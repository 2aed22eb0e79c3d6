"""One status vocabulary (issue 16.6): every way a simulation path can end is a :class:`Status` member.

The paths: the numpy and compiled engines (their stop-code table), the ``solve_ivp`` reference, the
continuous-time loop of Theorem 1 (:func:`simulate_continuous`: ok, barrier breached, precondition failed,
solver failed, each produced here on the shipped P_a1 scenario), and the hand-over analysis (its
trajectories, sampled holds and continuous holds). The results that carry a status coerce it to a member,
so a made-up status is refused (planted), and JSON and text still read the plain strings. A source scan
shows no producing module spells a status as a string literal (with a planted snippet it flags).
"""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import usv_verify
from usv_verify.analyses import handover as H
from usv_verify.analyses.handover import continuous as handover_continuous
from usv_verify.errors import InvalidParameter
from usv_verify.model.handover_readings import PAPER_HANDOVER
from usv_verify.model.performance import FixedTimeEnvelope
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.sim import continuous
from usv_verify.sim.continuous import ContinuousResult, simulate_continuous
from usv_verify.sim.ivp_reference import simulate_reference
from usv_verify.sim.simulator import Mode, simulate
from usv_verify.sim.types import STOP_CODES, Status

#: the statuses only a ``solve_ivp`` path produces (the fixed-step engines' table does not have them)
SOLVER_ONLY = {Status.SOLVER_FAILED}


@pytest.fixture(scope="module")
def pa1():
    return PAPER_SCENARIOS["paper-fig3-pa1"]


def _is_member(status) -> bool:
    return type(status) is Status


def test_the_vocabulary_is_the_engines_table_plus_the_solver_paths():
    assert {s for s, _ in STOP_CODES.values()} | SOLVER_ONLY == set(Status)
    assert not SOLVER_ONLY & {s for s, _ in STOP_CODES.values()}


def test_a_member_reads_as_its_string_in_json_text_and_comparisons():
    for s in Status:
        assert s == s.value and f"{s}" == s.value and str(s) == s.value and hash(s) == hash(s.value)
        assert json.dumps({"status": s}) == json.dumps({"status": s.value})
    assert {"ok": 1}[Status.OK] == 1 and Status("solver_failed") is Status.SOLVER_FAILED


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_both_engines_end_with_members(pa1, engine):
    res = simulate(pa1.problem(eta0=np.tile(pa1.eta0, (3, 1)), V0=np.tile(pa1.V0, (3, 1)), names=("h", "s", "a")),
                   [Mode.HUMAN, Mode.SHARED, Mode.AUTO], pa1.sim_options(t_final=0.5, engine=engine))
    assert res.engine == engine
    assert len(res.status) == 3 and all(_is_member(s) for s in res.status), res.status
    assert all(res.scenario_summary(i)["status"] == res.status[i].value for i in range(3))


def test_the_ivp_reference_ends_with_a_member(pa1):
    run = simulate_reference(pa1.problem(), Mode.AUTO, pa1.sim_options(t_final=0.2), rtol=1e-8, atol=1e-10)
    assert _is_member(run.status) and run.status is Status.OK


def test_every_ending_of_the_continuous_loop_is_a_member(pa1):
    design = pa1.controller
    env = design.env_eta
    fast = FixedTimeEnvelope(psi0=env.psi0, psi_inf=1e-4, lam=20 * env.lam, p=env.p, d=env.d)
    off_funnel = pa1.eta0 + np.array([2.0 * float(np.max(env.psi0)), 0.0, 0.0])  # |e(0)| beyond psi(0)
    runs = {
        Status.OK: simulate_continuous(pa1.problem(), t_final=0.5),
        Status.SOLVER_FAILED: simulate_continuous(pa1.problem(), t_final=0.5, max_nfev=20),
        Status.PRECONDITION_FAILED: simulate_continuous(pa1.problem(eta0=off_funnel), t_final=0.5),
        Status.BARRIER_BREACHED: simulate_continuous(
            pa1.problem(controller=dataclasses.replace(design, env_eta=fast)), t_final=1.0),
    }
    for expected, r in runs.items():
        assert _is_member(r.status) and r.status is expected, (expected, r.status, r.message)
        assert r.ok is (expected is Status.OK)
    assert {r.status for r in runs.values()} == set(Status) - {Status.DIVERGED}  # the loop has no diverged end
    # the module's aliases (imported by claims.continuous_claims and the tests) are the members themselves
    assert continuous.OK is Status.OK and continuous.BARRIER_BREACHED is Status.BARRIER_BREACHED


def _result(status) -> ContinuousResult:
    return ContinuousResult(t_stop=0.0, status=status, message="", max_abs_z_eta=0.0, max_abs_z_V=0.0,
                            max_abs_error_after_T=0.0, k_eta=1.0, k_V=1.0, nfev=0, n_invalid_rhs=0)


def test_planted_made_up_status_is_refused():
    with pytest.raises(InvalidParameter) as err:
        _result("finished")
    assert err.value.name == "status" and err.value.value == "finished" and "solver_failed" in err.value.allowed
    with pytest.raises(InvalidParameter):
        _result(None)
    assert _result("barrier_breached").status is Status.BARRIER_BREACHED  # a value is coerced to its member


@pytest.fixture(scope="module")
def handover_states():
    sc = dataclasses.replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)  # its own case hands over twice
    camp = H.collect_handovers(sc, (), 0, 1)
    _, cst, tg = H.engage_under(sc, PAPER_HANDOVER, camp.states, H.actuator_limits(sc)[0])
    return sc, camp, cst, tg


def test_the_handover_analysis_ends_with_members(handover_states, monkeypatch):
    sc, camp, cst, tg = handover_states
    assert camp.trajectories and all(_is_member(t.status) for t in camp.trajectories)
    assert all(t.to_json()["status"] == t.status.value for t in camp.trajectories)
    outs, _ = H.hold_sampled(sc, PAPER_HANDOVER, camp.states, cst, tg, 0.5)
    assert outs and all(_is_member(o.status) for o in outs)
    assert all(type(o.to_json()["status"]) is str for o in outs)
    c = H.hold_continuous(sc, PAPER_HANDOVER, camp.states[0], cst[0], None, 0.5)
    assert _is_member(c.status) and type(c.to_json()["status"]) is str
    # this state leaves P_a 0.4 s after the hand-over: a 0.5 s hold must not be worded "inside P_a"
    assert c.exits and c.min_margin < 0 and "inside" not in c.message, c.message
    monkeypatch.setattr(handover_continuous, "MAX_NFEV", 10)  # where hold_continuous reads it, not the package
    c = H.hold_continuous(sc, PAPER_HANDOVER, camp.states[0], cst[0], None, 0.5)
    assert c.status is Status.SOLVER_FAILED, c.message


def test_planted_made_up_status_is_refused_by_the_handover_outcomes():
    kw = dict(min_margin=0.0, t_min=0.0, face_min="f", exit_time=None, exit_face=None, peak_speed=0.0,
              recovered_at=None)
    with pytest.raises(InvalidParameter):
        H.ContinuousOutcome(status="left", message="", t_end=0.0, nfev=0, **kw)
    with pytest.raises(InvalidParameter):
        H.HoldOutcome(status="left", message="", peak_tau=[], tau_at_handover=[], slack_at_min=0.0, **kw)
    with pytest.raises(InvalidParameter):
        H.Trajectory(label="a", family="b", x=None, horizon=1.0, handovers=0, status="left", min_margin=0.0,
                     holds=[])
    ok = H.ContinuousOutcome(status="ok", message="", t_end=0.0, nfev=0, **kw)
    assert ok.status is Status.OK and not ok.exits


# -- no producing module spells a status as a string ------------------------------------------------------

_PACKAGE = Path(usv_verify.__file__).parent
#: the modules that produce statuses (types.py defines the members; consumers elsewhere may compare strings)
PRODUCERS = sorted(p for p in (_PACKAGE / "sim").glob("*.py") if p.name != "types.py") + sorted(
    (_PACKAGE / "analyses" / "handover").glob("*.py"))


def _status_literals(source: str) -> list[tuple[int, str]]:
    values = {s.value for s in Status}
    return [(n.lineno, n.value) for n in ast.walk(ast.parse(source))
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in values]


def test_no_producer_spells_a_status_as_a_string():
    found = {p.relative_to(_PACKAGE).as_posix(): hits for p in PRODUCERS
             if (hits := _status_literals(p.read_text(encoding="utf-8")))}
    assert len(PRODUCERS) > 5 and not found, found


def test_planted_string_status_is_flagged_by_the_scan():
    assert _status_literals('status, msg = "solver_failed", "stopped"\n') == [(1, "solver_failed")]
    assert _status_literals('if self.status == "ok":\n    pass\n') == [(1, "ok")]
    assert _status_literals("status = Status.OK\n") == []


def test_certification_speaks_the_run_vocabulary_for_how_a_run_stopped():
    """The validated-numerics path stops with a :class:`Status` member and reports what it proved as a
    :class:`CertStatus`; a made-up stop status is refused (planted)."""
    from usv_verify.analyses.certify.enclosure import _Stop
    from usv_verify.analyses.certify.run import CertStatus
    from usv_verify.errors import InvalidParameter

    assert _Stop(Status.BARRIER_BREACHED, "x").status is Status.BARRIER_BREACHED
    with pytest.raises(InvalidParameter, match="status"):
        _Stop("barrier_breeched", "x")
    assert {s.value for s in CertStatus} == {"exit certified", "barrier", "inside certified", "undecided"}
    assert not {s.value for s in CertStatus} & {s.value for s in Status}
