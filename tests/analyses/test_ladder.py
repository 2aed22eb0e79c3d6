"""Controller-period ladders (usv_verify/analyses/ladder.py): the finding each ladder supports."""

from __future__ import annotations

import math

import pytest

from usv_verify.analyses.ladder import LADDER_FACTORS, period_ladder
from usv_verify.errors import InvalidParameter


def fake(margin_of_period):
    seen = []

    def run(dt, control_every):
        seen.append((dt, control_every))
        m = margin_of_period(dt * control_every)
        return (m, "ok", "completed") if math.isfinite(m) else (-1.0, "barrier_breached", "breached")
    return run, seen


def test_rungs_divide_step_and_period_by_the_factors():
    run, seen = fake(lambda h: 1.0)
    ladder = period_ladder(run, dt=0.0025, control_every=2)
    assert [f for f in LADDER_FACTORS] == [r.factor for r in ladder.rungs] == [1, 2, 4, 10]
    assert seen == [(0.0025 / f, 2) for f in LADDER_FACTORS]
    assert ladder.rungs[-1].period == pytest.approx(0.0005)


def test_an_exit_proportional_to_the_period_vanishes_only_if_it_changes_sign():
    run, _ = fake(lambda h: 0.001 - h)  # out at 2.5 ms and 1.25 ms, inside from 0.625 ms
    ladder = period_ladder(run, dt=0.0025, control_every=1)
    assert ladder.finding == "vanishes"
    assert ladder.vanishes_at == pytest.approx(0.000625)
    assert "sampling effect" in ladder.describe()


def test_an_exit_that_stays_at_the_finest_period_persists():
    run, _ = fake(lambda h: -0.002 + 0.1 * h)  # shallower but still out at h/10
    ladder = period_ladder(run, dt=0.0025, control_every=1)
    assert ladder.finding == "persists" and ladder.vanishes_at is None
    assert "not a sampling effect" in ladder.describe()


def test_the_depth_slope_tells_proportional_from_constant_depths():
    proportional = period_ladder(fake(lambda h: -0.15 * h)[0], dt=0.0025, control_every=1)
    assert proportional.finding == "persists"
    assert proportional.depth_slope == pytest.approx(1.0)
    assert "shrinking with the period" in proportional.describe()
    constant = period_ladder(fake(lambda h: -0.002)[0], dt=0.0025, control_every=1)
    assert constant.depth_slope == pytest.approx(0.0, abs=1e-12)
    assert "shrinking" not in constant.describe()
    assert period_ladder(fake(lambda h: 0.01)[0], dt=0.0025, control_every=1).depth_slope is None


def test_a_broken_loop_counts_as_an_exit():
    run, _ = fake(lambda h: math.nan if h > 0.001 else 0.01)
    ladder = period_ladder(run, dt=0.0025, control_every=1)
    assert ladder.rungs[0].exits and ladder.rungs[0].depth == math.inf
    assert ladder.finding == "vanishes"


def test_none_and_appears():
    assert period_ladder(fake(lambda h: 0.01)[0], dt=0.0025, control_every=1).finding == "none"
    middle_only = fake(lambda h: -0.001 if abs(h - 0.00125) < 1e-12 else 0.01)[0]
    assert period_ladder(middle_only, dt=0.0025, control_every=1).finding == "appears"
    assert period_ladder(fake(lambda h: h - 0.001)[0], dt=0.0025, control_every=1).finding == "persists"


@pytest.mark.parametrize("factors", [(), (2, 1), (0, 1), (1.5,)])
def test_bad_factors_are_refused(factors):
    with pytest.raises(InvalidParameter, match="factors"):
        period_ladder(fake(lambda h: 1.0)[0], dt=0.0025, control_every=1, factors=factors)
