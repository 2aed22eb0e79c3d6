"""Markers for the three test sets: fast (``pytest``), slow (``pytest -m "slow and not long"``, run by CI
with the fast set: ``pytest -m "not long"``) and long (``pytest -m long``: slow tests that CI leaves out,
listed in :data:`LONG`; a long test is marked ``slow`` too).

A parametrised check that repeats one comparison over several cases keeps its first case in the fast
set and moves the others to the slow set (:func:`first_fast`), so that every check still runs before
each commit on one case, and on every case in CI (or, for a listed case, in the long set).

The long set keeps CI within its 15 minutes: the slow set took 1,812 s on the 2-core machine (2026-12-22,
``pytest -m slow --durations=0``), CI with it 27 minutes. Every entry of :data:`LONG` took 14 s or more
there and has a sibling that CI runs (named in its reason); ``pytest -m "slow or not slow"`` runs all
three sets (about 35 minutes here), before a release or after a change to what a long test covers."""

import pytest

slow = pytest.mark.slow


def first_fast(values):
    """``values`` for ``parametrize``: the first as given, the rest marked ``slow``."""
    values = list(values)
    return values[:1] + [pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=slow) for v in values[1:]]


long = pytest.mark.long

#: node ids (a prefix names every case of a parametrised test) of the long set: (id, the CI sibling)
LONG: tuple[tuple[str, str], ...] = (
    ("tests/claims/test_planted_faults_switch.py::test_switch_ignoring_the_dangerous_set_is_caught_within_the_ci_budget",
     "351 s; the never-hands-over switch fault caught at the search (fast, test_invariance_claims)"),
    ("tests/claims/test_invariance_claims.py::test_a_switch_that_never_hands_over_is_falsified",
     "88 s; the same fault caught within 64 trajectories at the search (fast)"),
    ("tests/test_determinism.py::test_same_seed_gives_byte_identical_results_apart_from_timings",
     "224 s; two quick reports with one seed give the same verdicts and figures (test_report_page)"),
    ("tests/claims/test_witness_replay.py::test_every_printed_replay_command_runs",
     "118 s; every witness replays through the CLI in-process (test_every_witness_replays)"),
    ("tests/cli/test_hostile_corpus.py::test_every_field_of_every_witness_family_mutated",
     "115 s; the issue's hostile witness cases and the scenario-file corpus"),
    ("tests/sim/test_compiled.py::test_paper_case_over_the_paper_horizon[paper-fig3-pa2]", "48 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_paper_case_over_the_paper_horizon[paper-fig4-pa3]", "43 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_paper_case_over_the_paper_horizon[paper-fig4-pa4]", "58 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_policy_joysticks_agree_in_every_mode_clock_and_blend[paper-fig3-pa2]",
     "14 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_policy_joysticks_agree_in_every_mode_clock_and_blend[paper-fig4-pa3]",
     "13 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_policy_joysticks_agree_in_every_mode_clock_and_blend[paper-fig4-pa4]",
     "9 s; paper-fig3-pa1 runs"),
    ("tests/sim/test_compiled.py::test_series_with_stopped_rows_and_decimation[human]", "15 s; [mixed] runs"),
    ("properties/test_prop_invariance.py::test_claim[thm3.invariance.printed-eq46/P_a1]",
     "62 s; printed-eq46/P_a4 runs, the report decides all four"),
    ("properties/test_prop_invariance.py::test_claim[thm3.invariance.printed-eq46/P_a2]", "45 s; as P_a1"),
    ("properties/test_prop_invariance.py::test_claim[thm3.invariance.printed-eq46/P_a3]", "34 s; as P_a1"),
    ("properties/test_prop_closed_loop.py::test_claim[fig5.no-ppc]", "28 s; the report decides it; fig5's other claims run"),
    ("properties/test_prop_margins.py::test_claim[margins.frozen-time]", "19 s; margins.crosscheck runs"),
    ("tests/sim/test_simulator.py::test_batch_simulator_agrees_with_solve_ivp_reference[human]", "33 s; [shared] runs"),
    ("tests/sim/test_simulator.py::test_batch_simulator_agrees_with_solve_ivp_reference[auto]", "31 s; [shared] runs"),
    ("tests/output/test_render.py::test_render_of_a_fresh_report_is_byte_identical",
     "52 s; render from the committed fixture equals the page (fast)"),
    ("tests/claims/test_invariance_claims.py::test_the_certify_command",
     "31 s; test_certification_proves_the_p_a3_exit certifies through the claim"),
    ("tests/model/test_policy.py::test_a_policy_reaches_the_simulation[numpy]", "24 s; the compiled case (fast)"),
    ("tests/analyses/test_planted_targets.py::test_a_faults_memory_lives_for_one_simulation",
     "23 s; the planted targets' intended counterexamples exit"),
    ("tests/claims/test_plugins.py::test_an_installed_package_is_listed_without_plugin_and_gone_without_its_path",
     "18 s; an installed plugin package gated through check (test_check_gates_the_example_claim)"),
)

#: of the 41 fault sites of tests/model/test_fault_reach.py (about 9 s each), CI runs every fourth in
#: sorted order (a fixed choice, not a sample), the long set the rest
FAULT_REACH_EVERY = 4


def long_reason(nodeid: str, index_in_fault_reach: int | None = None) -> str | None:
    """Why the test ``nodeid`` is in the long set, or None (it is not)."""
    for prefix, why in LONG:
        if nodeid == prefix or nodeid.startswith(prefix + "["):
            return why
    if index_in_fault_reach is not None and index_in_fault_reach % FAULT_REACH_EVERY:
        return f"about 9 s; every {FAULT_REACH_EVERY}th fault site of the sorted list runs in CI"
    return None
