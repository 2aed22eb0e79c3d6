"""The compiled sampled holds and hand-over collection (sim/compiled_sampled.py, sim/compiled_snapshots.py)
against the numpy loops they replace (``_HoldLoop`` of analyses/handover/sampled.py, ``_SnapshotLoop`` of
analyses/handover/states.py).

Both run the compiled engine's phases in the numpy loop's order, so they must agree with it to rounding: every
hand-over state (time, state, reference, controller before and after, switch), every trajectory (status, margin,
holds), every hold outcome under every reading at the scenario's step and at the halved one. The comparison is
shown able to fail: a planted change of one hold's target, or of one state's velocity, is reported. The scenario
is P_a1 cut to 12 s (its own case hands over at 10.93 s and 11.30 s) with one family of sampled inputs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_verify.analyses import handover as H
from usv_verify.claims.handover_claims import HANDOVER_HORIZON, search_families
from usv_verify.model.handover_readings import PAPER_HANDOVER, READINGS
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.sim.compiled import preferred_engine
from _marks import slow
from _marks import slow


#: every check here compares against hand-over campaigns on the numpy engine (about 30 s of fixtures);
#: the compiled holds are checked in the fast set by tests/sim/test_compiled_holds.py
pytestmark = slow


@pytest.fixture(scope="module")
def pa1():
    return dataclasses.replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)


@pytest.fixture(scope="module")
def camps(pa1):
    fams = search_families(min(HANDOVER_HORIZON, float(pa1.t_final)))[:1]
    with preferred_engine("numpy"):
        old = H.collect_handovers(pa1, fams, 3, 7)
    return old, H.collect_handovers(pa1, fams, 3, 7)


def _close(a, b) -> bool:
    return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-9, atol=1e-12, equal_nan=True)


def state_mismatches(a: list, b: list) -> list[str]:
    if len(a) != len(b):
        return [f"{len(a)} != {len(b)} states"]
    out = []
    for n, (x, y) in enumerate(zip(a, b)):
        if (x.source, x.index, x.perturbation) != (y.source, y.index, y.perturbation) or not _close(x.t, y.t):
            out.append(f"{n}: which")
        out += [f"{n}: {k}" for k in ("eta", "V", "eta_d", "eta_d_dot") if not _close(getattr(x, k), getattr(y, k))]
        out += [f"{n}: {d}.{f}" for d in ("before", "after", "switch") for f in getattr(x, d)
                if not _close(getattr(x, d)[f], getattr(y, d)[f])]
    return out


def outcome_mismatches(a: list, b: list) -> list[str]:
    out = []
    for n, (x, y) in enumerate(zip(a, b)):
        dx, dy = x.to_json(), y.to_json()
        for k in dx:
            same = dx[k] == dy[k] if isinstance(dx[k], str) or dx[k] is None or dy[k] is None else _close(dx[k], dy[k])
            if not same:
                out.append(f"{n}: {k} {dx[k]} {dy[k]}")
    return out


def test_collection_is_the_numpy_loops(camps):
    old, new = camps
    assert old.n_handovers == new.n_handovers and len(new.states) >= 2
    assert state_mismatches(old.states, new.states) == []
    assert len(old.trajectories) == len(new.trajectories)
    for u, v in zip(old.trajectories, new.trajectories):
        assert (u.label, u.status, u.handovers) == (v.label, v.status, v.handovers)
        assert _close(u.min_margin, v.min_margin) and len(u.holds) == len(v.holds)
        assert all(_close(p[:2], q[:2]) and p[2] == q[2] for p, q in zip(u.holds, v.holds))


def test_planted_velocity_change_is_caught(camps):
    old, new = camps
    bad = [dataclasses.replace(new.states[0], V=new.states[0].V + 1e-6)] + new.states[1:]
    assert state_mismatches(old.states, bad) == ["0: V"]


@pytest.mark.parametrize("reading", ["paper", *READINGS])
@pytest.mark.parametrize("refine", [1, 2])
def test_sampled_holds_are_the_numpy_loops(pa1, camps, reading, refine):
    reading = PAPER_HANDOVER if reading == "paper" else READINGS[reading]
    states = camps[1].states
    design, cst, tg = H.engage_under(pa1, reading, states, H.actuator_limits(pa1)[0])
    old, _ = H.hold_sampled(pa1, reading, states, cst, tg, 5.0, refine=refine, design=design, engine="numpy")
    new, paths = H.hold_sampled(pa1, reading, states, cst, tg, 5.0, refine=refine, design=design)
    assert paths is None and outcome_mismatches(old, new) == []
    assert any(o.exits for o in old) or reading.target_shrink is not None


def test_planted_target_change_is_caught(pa1, camps):
    states = camps[1].states[:2]
    reading = READINGS["nearest-shrunken"]
    design, cst, tg = H.engage_under(pa1, reading, states, H.actuator_limits(pa1)[0])
    old, _ = H.hold_sampled(pa1, reading, states, cst, tg, 5.0, design=design, engine="numpy")
    moved = tg.copy()
    moved[0, 1] += 0.05  # planted: the compiled run holds a different point for the first state
    new, _ = H.hold_sampled(pa1, reading, states, cst, moved, 5.0, design=design)
    assert [m for m in outcome_mismatches(old, new) if m.startswith("0:")] and \
        not [m for m in outcome_mismatches(old, new) if m.startswith("1:")]


def test_forced_numpy_engine_and_kept_paths_run_the_numpy_loop(pa1, camps):
    states = camps[1].states[:1]
    design, cst, tg = H.engage_under(pa1, PAPER_HANDOVER, states, H.actuator_limits(pa1)[0])
    _, paths = H.hold_sampled(pa1, PAPER_HANDOVER, states, cst, tg, 0.5, design=design, keep_path=True)
    assert paths is not None and paths.shape[1] == 1
    with preferred_engine("numpy"):
        a, _ = H.hold_sampled(pa1, PAPER_HANDOVER, states, cst, tg, 0.5, design=design)
    b, _ = H.hold_sampled(pa1, PAPER_HANDOVER, states, cst, tg, 0.5, design=design)
    assert outcome_mismatches(a, b) == []
