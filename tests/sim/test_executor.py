"""Splitting a batch or a claim run across processes must not change any result."""

import numpy as np

from usv_verify.claims.registry import run_claims
from usv_verify.claims.parallel import group_claims, run_claims_parallel
from usv_verify.sim.executor import simulate_split
from usv_verify.model.human import Joystick
from usv_verify.profiles import get_budget
from usv_verify.scenarios.shipped import get_scenario
from usv_verify.sim.simulator import SimOptions, simulate


def test_split_simulation_equals_one_batch():
    sc = get_scenario("paper-fig3-pa1")
    rng = np.random.default_rng(3)
    B = 9
    p = sc.problem(eta0=sc.eta0 + rng.normal(0, 0.002, (B, 3)), V0=np.tile(sc.V0, (B, 1)),
                   joystick=Joystick(kind="constant", level=rng.uniform(-1, 1, (B, 3))),
                   names=tuple(f"r{i}" for i in range(B)))
    o = SimOptions(t_final=1.5, keep_series=False)
    one, split = simulate(p, "shared", o), simulate_split(p, "shared", o, workers=2)
    assert one.names == split.names and one.status == split.status
    for f in one.summary.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(one.summary, f), getattr(split.summary, f), err_msg=f)


def test_invariance_readings_of_one_scenario_stay_together():
    ids = ["thm3.invariance/P_a1", "sym.eq26-ev", "thm3.invariance.human-only/P_a1", "thm3.invariance/P_a2"]
    groups = group_claims(ids)
    assert ["thm3.invariance/P_a1", "thm3.invariance.human-only/P_a1"] in groups
    assert sorted(sum(groups, [])) == sorted(ids)


def test_parallel_claims_give_the_serial_verdicts():
    ids = ["sym.eq26-ev", "sym.eq26-ev.printed-z-over-pi", "def2.etf", "lemma1.literal/P_a1"]
    b = get_budget("quick")
    serial = run_claims(ids, b)
    parallel, _ = run_claims_parallel(ids, b, workers=2)
    assert [r.claim.id for r in parallel] == ids
    assert [(r.result.verdict, r.result.summary) for r in serial] == \
           [(r.result.verdict, r.result.summary) for r in parallel]


def test_parallel_progress_reports_every_claim_once_with_its_run():
    """Regression: on a pool, progress was called once per group without the run, so the CLI's totals line
    read 'done: 125 claims in 11 s ()'."""
    ids = ["sym.eq26-ev", "sym.eq26-ev.printed-z-over-pi", "def2.etf", "lemma1.literal/P_a1"]
    seen = []
    runs, _ = run_claims_parallel(ids, get_budget("quick"), workers=2,
                                  progress=lambda k, n, cid, run: seen.append((k, n, cid, run)))
    assert sorted(c for _, _, c, _ in seen) == sorted(ids)
    assert [k for k, *_ in seen] == [1, 2, 3, 4] and {n for _, n, _, _ in seen} == {4}
    assert all(run.claim.id == cid and run.result.verdict is not None for _, _, cid, run in seen)
