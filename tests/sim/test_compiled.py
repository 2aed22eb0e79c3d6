"""The compiled engine (usv_verify/sim/compiled.py) against the reference numpy loop.

Every summary, status and message of the compiled kernel must agree with
:func:`usv_verify.sim.simulator.simulate` on the numpy engine, across every reading
and option the kernel handles: the shipped scenarios in every mode, clock and
blend law (mixed in one batch, row by row), both term forms, both envelopes,
model mismatch, disturbance, saturation, a slower controller, per-row
adversarial joysticks, and runs that stop (precondition failed, barrier
breached). Any behavioural change to one engine and not the other fails here,
which also makes this file the mutation killer for both.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_verify.sim import compiled, compiled_marshal, simulator
from usv_verify.model.baselines import classic_ppc_design
from usv_verify.model.controller import FtppcGains, TermForm
from usv_verify.model.disturbance import Disturbance
from usv_verify.errors import InvalidParameter
from usv_verify.model.human import Joystick
from usv_verify.analyses.adversaries import PiecewiseFamily
from usv_verify.scenarios.shipped import get_scenario, scenario_names
from usv_verify.sim.simulator import SimOptions, Status, simulate
from _marks import first_fast, slow

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

INT_FIELDS = {"funnel_violations", "handovers"}


@pytest.fixture(autouse=True)
def _engines_as_asked():
    """These tests pick each engine themselves: the session's forced engine (a mutation run sets
    ``USV_VERIFY_ENGINE=numpy``) must not turn the comparison into numpy against numpy."""
    with compiled.preferred_engine("auto"):
        yield


RTOL, ATOL = 1e-9, 1e-9


def both(problem, mode, options, series=False, **kw):
    a = simulate(problem, mode, dataclasses.replace(options, keep_series=series, engine="numpy"), **kw)
    b = simulate(problem, mode, dataclasses.replace(options, keep_series=series, engine="compiled"), **kw)
    assert a.engine == "numpy" and b.engine == "compiled"
    return a, b


def assert_agree(a, b):
    assert a.status == b.status, (a.messages, b.messages)
    assert a.messages == b.messages
    np.testing.assert_array_equal(np.isnan(a.t_stop), np.isnan(b.t_stop))
    np.testing.assert_allclose(a.t_stop, b.t_stop, rtol=0, atol=1e-12)
    for f in dataclasses.fields(a.summary):
        x = np.asarray(getattr(a.summary, f.name), dtype=float)
        y = np.asarray(getattr(b.summary, f.name), dtype=float)
        if f.name in INT_FIELDS:
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            np.testing.assert_allclose(y, x, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=f.name)
    assert (a.series is None) == (b.series is None)
    if a.series is not None:
        for f in dataclasses.fields(a.series):
            x, y = getattr(a.series, f.name), getattr(b.series, f.name)
            assert x.shape == y.shape, (f.name, x.shape, y.shape)
            if f.name == "engaged":
                np.testing.assert_array_equal(x, y, err_msg=f.name)
            else:
                np.testing.assert_allclose(y, x, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=f.name)


def mixed_rows(n):
    """Every (mode, clock, blend) combination, cycled over ``n`` rows."""
    combos = [(m, c, bl) for m in ("auto", "human", "shared") for c in ("restart", "global")
              for bl in ("consistent", "printed-eq46")]
    rows = [combos[i % len(combos)] for i in range(n)]
    return [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows]


def adversarial(sc, n, seed, horizon=6.0):
    family = PiecewiseFamily(n_segments=5, horizon=horizon)
    cases = family.decode(sc, np.random.default_rng(seed).uniform(-1.0, 1.0, (n, family.dimension)))
    problem = sc.problem(eta0=cases.eta0, V0=cases.V0, joystick=cases.joystick,
                         names=tuple(f"{sc.name}#{i}" for i in range(n)))
    return problem, SimOptions(t_final=horizon, dt=sc.sim_options().dt)


@pytest.mark.parametrize("name", first_fast(scenario_names()))
def test_shipped_scenarios_every_mode_clock_and_blend(name):
    sc = get_scenario(name)
    problem, opts = adversarial(sc, 12, seed=1)
    modes, clocks, blends = mixed_rows(problem.batch)
    a, b = both(problem, modes, opts, clocks=clocks, blends=blends)
    assert_agree(a, b)


@slow
@pytest.mark.parametrize("name", scenario_names())
def test_paper_case_over_the_paper_horizon(name):
    sc = get_scenario(name)
    for mode in ("auto", "human", "shared"):
        assert_agree(*both(sc.problem(), mode, sc.sim_options()))


@slow
@pytest.mark.parametrize("mode", ["mixed", "human"])
def test_series_with_stopped_rows_and_decimation(mode):
    """Series as the numpy engine records them: masks of stopped rows, decimation, early end."""
    sc = get_scenario("paper-fig3-pa1")
    problem, opts = adversarial(sc, 6, seed=7, horizon=3.0)
    modes, clocks, blends = mixed_rows(problem.batch) if mode == "mixed" else ("human", None, None)
    for every, rec in ((1, 1), (2, 3)):
        o = dataclasses.replace(opts, control_every=every, record_every=rec)
        assert_agree(*both(problem, modes, o, series=True, clocks=clocks, blends=blends))
    # every row stops early (global clock fails at handover): the series end where numpy's loop ends
    a, b = both(sc.problem(), "shared", dataclasses.replace(sc.sim_options(), clock="global"), series=True)
    assert a.series.t[-1] < sc.sim_options().t_final
    assert_agree(a, b)


@pytest.mark.parametrize("variant", first_fast(["sigma-guard", "exponential", "mismatch", "disturbance", "saturation",
                                                "period", "settle"]))
def test_variants(variant):
    sc = get_scenario("paper-fig3-pa1")
    problem, opts = adversarial(sc, 6, seed=2)
    if variant == "sigma-guard":
        gains = dataclasses.replace(sc.controller.gains, form=TermForm.SIGMA_GUARD, sigma=0.05)
        problem = dataclasses.replace(problem, controller=dataclasses.replace(sc.controller, gains=gains))
    elif variant == "exponential":
        problem = dataclasses.replace(problem, controller=classic_ppc_design(base=sc.controller))
    elif variant == "mismatch":
        problem = dataclasses.replace(problem, plant=problem.plant.scaled(mass=1.3, damping=0.7))
    elif variant == "disturbance":
        problem = dataclasses.replace(problem, disturbance=Disturbance(constant=[0.3, -0.2, 0.05],
                                                                       amplitude=[0.1, 0.1, 0.0], omega=0.8))
    elif variant == "saturation":
        problem = dataclasses.replace(problem, actuator_limits=np.array([2.0, 1.5, 1.5]))
    elif variant == "period":
        opts = dataclasses.replace(opts, control_every=3)
    elif variant == "settle":
        opts = dataclasses.replace(opts, settle_after=1.0)
    modes, clocks, blends = mixed_rows(problem.batch)
    assert_agree(*both(problem, modes, opts, clocks=clocks, blends=blends))


@pytest.mark.slow
def test_unequal_gains_per_level():
    sc = get_scenario("paper-fig3-pa1")
    problem, opts = adversarial(sc, 6, seed=3)
    gains = FtppcGains(k_eta=0.35, k_V=0.3, l_eta=2.5, l_V=1.5, delta=6.0, rho=4.0)
    problem = dataclasses.replace(problem, controller=dataclasses.replace(sc.controller, gains=gains))
    modes, clocks, blends = mixed_rows(problem.batch)
    assert_agree(*both(problem, modes, opts, clocks=clocks, blends=blends))


@slow
def test_stopped_runs_agree_with_their_messages():
    """The global clock fails the precondition at handover; a coarse controller breaches the barrier."""
    sc = get_scenario("paper-fig3-pa1")
    a, b = both(sc.problem(), "shared", dataclasses.replace(sc.sim_options(), clock="global"))
    assert a.status[0] is Status.PRECONDITION_FAILED
    assert_agree(a, b)
    eta0 = sc.eta0 + np.random.default_rng(0).uniform(-0.02, 0.02, (8, 3))
    problem = sc.problem(eta0=eta0, V0=np.zeros((8, 3)), names=tuple(f"r{i}" for i in range(8)))
    a, b = both(problem, "auto", SimOptions(t_final=11.0))
    assert {Status.BARRIER_BREACHED, Status.PRECONDITION_FAILED} <= set(a.status), a.messages
    assert_agree(a, b)


def test_block_boundaries_do_not_matter(monkeypatch):
    sc = get_scenario("paper-fig3-pa1")
    problem, opts = adversarial(sc, 5, seed=5, horizon=2.0)
    opts = dataclasses.replace(opts, keep_series=False, engine="compiled", control_every=2)
    whole = simulate(problem, "shared", opts)
    monkeypatch.setattr(compiled_marshal, "_block_length", lambda problem: 7)
    pieces = simulate(problem, "shared", opts)
    for f in dataclasses.fields(whole.summary):
        np.testing.assert_array_equal(getattr(whole.summary, f.name), getattr(pieces.summary, f.name), f.name)


def test_rows_are_independent_of_the_batch():
    sc = get_scenario("paper-fig4-pa3")
    problem, opts = adversarial(sc, 6, seed=6)
    opts = dataclasses.replace(opts, keep_series=False, engine="compiled")
    full = simulate(problem, "shared", opts)
    one = simulate(dataclasses.replace(problem, eta0=problem.eta0[3:4], V0=problem.V0[3:4],
                                       joystick=problem.joystick.take([3]), names=problem.names[3:4]),
                   "shared", opts)
    assert one.summary.min_margin[0] == full.summary.min_margin[3]
    np.testing.assert_array_equal(one.summary.final_eta[0], full.summary.final_eta[3])


# -- engine choice ----------------------------------------------------------------------------------
def test_auto_uses_the_compiled_engine_for_the_ftppc_and_numpy_otherwise():
    from usv_verify.model.baselines import BacksteppingDesign

    sc = get_scenario("paper-fig3-pa1")
    opts = dataclasses.replace(sc.sim_options(), t_final=0.5)
    assert simulate(sc.problem(), "shared", dataclasses.replace(opts, keep_series=False)).engine == "compiled"
    assert simulate(sc.problem(), "shared", opts).engine == "compiled"
    other = dataclasses.replace(sc.problem(), controller=BacksteppingDesign())
    assert simulate(other, "auto", opts).engine == "numpy"


def test_a_fault_passed_as_a_value_sends_the_run_to_numpy():
    """A planted fault is a value (a subclass, or SimOptions.faults): the kernel runs only the exact
    types it knows, so the fault reaches the simulation (tests/model/test_fault_reach.py: every method)."""
    from usv_verify.model.controller import FtppcDesign

    class Subclassed(FtppcDesign):
        pass

    sc = get_scenario("paper-fig3-pa1")
    opts = SimOptions(t_final=0.5, keep_series=False)
    problem = dataclasses.replace(sc.problem(), controller=Subclassed(**{
        f.name: getattr(sc.controller, f.name) for f in dataclasses.fields(sc.controller) if f.init}))
    engine, why = compiled.choose_engine(problem, opts)
    assert engine == "numpy" and "Subclassed is not FtppcDesign" in why
    assert simulate(problem, "shared", opts).engine == "numpy"
    with pytest.raises(InvalidParameter, match="Subclassed"):
        simulate(problem, "shared", dataclasses.replace(opts, engine="compiled"))
    faulted = dataclasses.replace(opts, faults=simulator.Faults(blend=simulator.blend))
    assert compiled.choose_engine(sc.problem(), faulted)[0] == "numpy"
    assert simulate(sc.problem(), "shared", faulted).engine == "numpy"
    with pytest.raises(InvalidParameter, match="faults"):
        simulate(sc.problem(), "shared", dataclasses.replace(faulted, engine="compiled"))
    # nothing is fingerprinted: replacing a module function does not change the choice
    assert compiled.choose_engine(sc.problem(), opts) == ("compiled", "supported")


def test_a_preferred_engine_forces_the_reference_engine_and_is_scoped(monkeypatch):
    sc = get_scenario("paper-fig3-pa1")
    opts = SimOptions(t_final=0.2, keep_series=False)
    with compiled.preferred_engine("numpy"):
        assert simulate(sc.problem(), "shared", opts).engine == "numpy"
        with compiled.preferred_engine(None):  # None keeps the enclosing preference
            assert simulate(sc.problem(), "shared", opts).engine == "numpy"
        with compiled.preferred_engine("auto"):  # auto hands the choice back to the options
            assert simulate(sc.problem(), "shared", opts).engine == "compiled"
    assert simulate(sc.problem(), "shared", opts).engine == "compiled"
    # the package reads no environment: the variable has effect only through the edge (CLI, conftest)
    monkeypatch.setenv("USV_VERIFY_ENGINE", "numpy")
    assert simulate(sc.problem(), "shared", opts).engine == "compiled"
    with pytest.raises(InvalidParameter, match="engine"):
        with compiled.preferred_engine("fortran"):
            pass


def test_bad_engine_requests_are_clear_errors():
    with pytest.raises(InvalidParameter, match="engine"):
        SimOptions(t_final=1.0, engine="fast")
    sc = get_scenario("paper-fig3-pa1")
    from usv_verify.model.baselines import BacksteppingDesign
    other = dataclasses.replace(sc.problem(), controller=BacksteppingDesign())
    with pytest.raises(InvalidParameter, match="BacksteppingDesign"):
        simulate(other, "auto", SimOptions(t_final=0.2, engine="compiled"))


# -- the vectorized joystick the engine reads ------------------------------------------------------
@pytest.mark.parametrize("kind,kw", [
    ("constant", dict(level=[0.2, -0.3, 0.1])),
    ("step", dict(level=[0.2, 0.0, 0.1], level2=[-0.5, 0.4, 0.0], t_switch=1.0)),
    ("ramp", dict(level=[0.2, 0.0, 0.1], level2=[-0.5, 0.4, 0.0], t_start=0.5, t_switch=1.5)),
    ("sinusoid", dict(level=[[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]], amplitude=[0.9, 0.9, 0.5], omega=2.0, phase=0.3)),
    ("piecewise", dict(times=[0.0, 0.7, 1.4], values=np.random.default_rng(0).uniform(-1, 1, (4, 3, 3)))),
])
def test_joystick_evaluate_at_follows_the_signal_model(kind, kw):
    """``evaluate_at`` (what both engines read) against the signal model written out per time."""
    joy = Joystick(kind=kind, **kw)
    ts = np.arange(0, 900) * 0.0025
    many = joy.evaluate_at(ts)
    assert many.shape == (ts.size, joy.batch, 3)
    for i in (0, 1, 279, 280, 281, 400, 560, 899):
        t = ts[i]
        if kind == "constant":
            want = joy.level
        elif kind == "step":
            want = joy.level if t < joy.t_switch else joy.level2
        elif kind == "ramp":
            s = min(max((t - joy.t_start) / (joy.t_switch - joy.t_start), 0.0), 1.0)
            want = (1 - s) * joy.level + s * joy.level2
        elif kind == "sinusoid":
            want = joy.level + joy.amplitude * np.sin(joy.omega * t + joy.phase)
        else:
            want = joy.values[:, int(np.searchsorted(joy.times, t, side="right")) - 1]
        np.testing.assert_allclose(many[i], np.clip(want, -1, 1), rtol=0, atol=1e-15)
        np.testing.assert_array_equal(joy.evaluate(t), many[i])


def test_a_plant_that_overflows_stops_as_diverged_in_both_engines():
    sc = get_scenario("paper-fig3-pa1")
    problem = dataclasses.replace(sc.problem(), joystick_gain=np.full(3, 1e306))
    a, b = both(problem, "human", SimOptions(t_final=1.0), series=True)
    assert a.status[0] is Status.DIVERGED and "non-finite plant state" in a.messages[0], a.messages
    assert_agree(a, b)


# -- the closed-loop (policy) joystick --------------------------------------------------------------
def _policy_problem(name: str, B: int, seed: int):
    sc = get_scenario(name)
    P = np.random.default_rng(seed).uniform(-1.0, 1.0, (B, 7))
    return sc.problem(eta0=np.tile(sc.eta0, (B, 1)), V0=np.tile(sc.V0, (B, 1)),
                      joystick=Joystick(kind="policy", policy=P), names=tuple(f"p{i}" for i in range(B)))


@slow
@pytest.mark.parametrize("name", scenario_names())
def test_policy_joysticks_agree_in_every_mode_clock_and_blend(name):
    problem = _policy_problem(name, 24, seed=7)
    modes, clocks, blends = mixed_rows(24)
    a, b = both(problem, modes, SimOptions(t_final=12.0, record_every=8), series=True, clocks=clocks,
                blends=blends)
    assert_agree(a, b)
    assert np.any(a.summary.handovers > 0)  # the policies did meet the switch


@slow
def test_policy_joystick_agrees_on_a_stopping_global_clock_run():
    # the paper-literal clock fails Remark 6 at the first hand-over: the stopped rows' series
    # (the policy evaluated at their frozen state) must agree too
    problem = _policy_problem("paper-fig3-pa1", 12, seed=3)
    a, b = both(problem, "shared", SimOptions(t_final=15.0, clock="global", record_every=4), series=True)
    assert_agree(a, b)
    assert any(s is Status.PRECONDITION_FAILED for s in a.status)


# -- each phase of the loop, engine against engine -------------------------------------------------
def _phase_case(phase):
    """A run that exercises ``phase``, the outputs that phase writes, and a check that it acted."""
    sc = get_scenario("paper-fig4-pa3")  # hand-overs within 5 s
    B = 12
    eta0 = sc.eta0 + np.random.default_rng(11).uniform(-0.05, 0.05, (B, 3)) * [1.0, 1.0, 0.2]
    problem = sc.problem(eta0=eta0, V0=np.tile(sc.V0, (B, 1)), names=tuple(f"r{i}" for i in range(B)))
    opts = SimOptions(t_final=5.0, dt=sc.sim_options().dt)
    modes, clocks, blends = mixed_rows(B)
    kw = dict(clocks=clocks, blends=blends)
    if phase == "switch":
        modes, kw = "shared", {}
        fields, acted = ("k", "engaged", "handovers", "min_dwell", "last_switch_time"), \
            lambda r: r.summary.handovers.sum() > 0
    elif phase == "engage":
        fields, acted = ("psi_eta", "psi_V", "e_V", "engaged"), lambda r: r.series.engaged.any()
    elif phase == "control law":
        modes, kw = "auto", {}
        fields, acted = ("tau", "z_eta", "z_V", "max_abs_z_eta", "max_abs_z_V", "peak_tau"), \
            lambda r: np.nanmax(np.abs(r.series.tau)) > 0
    elif phase == "blend and saturate":
        # the yaw moment saturates, the forces do not: both the blend and the clip show in u_s
        problem = dataclasses.replace(problem, actuator_limits=np.array([1e3, 1e3, 0.3]))
        fields, acted = ("u_s", "peak_u_s"), lambda r: np.any(r.summary.peak_u_s[:, 2] >= 0.3)
    elif phase == "accumulate":
        opts = dataclasses.replace(opts, settle_after=0.5)
        fields, acted = ("max_abs_error_after_settling", "autonomy_time", "peak_tau", "peak_u_s",
                         "funnel_violations"), lambda r: np.isfinite(r.summary.max_abs_error_after_settling).any()
    elif phase == "record":
        opts = dataclasses.replace(opts, control_every=2, record_every=3)
        fields, acted = ("t", "eta", "eta_d", "u_h", "margin", "e_eta"), lambda r: r.series.t.size > 10
    else:  # RK4 step
        modes, kw = "human", {}
        problem = dataclasses.replace(problem, disturbance=Disturbance(constant=[0.3, -0.2, 0.05],
                                                                       amplitude=[0.1, 0.1, 0.0], omega=0.8))
        fields, acted = ("eta", "V", "final_eta", "final_V", "min_margin", "max_speed"), \
            lambda r: np.ptp(r.series.eta[:, :, 0]) > 0
    return problem, modes, opts, kw, fields, acted


@pytest.mark.parametrize("phase", first_fast(["switch", "engage", "control law", "blend and saturate",
                                              "accumulate", "record", "RK4 step"]))
def test_each_phase_agrees_between_the_engines(phase):
    problem, modes, opts, kw, fields, acted = _phase_case(phase)
    a, b = both(problem, modes, opts, series=True, **kw)
    assert acted(a) and acted(b), f"the {phase} phase did not act in this run"
    for name in fields:
        src = "series" if hasattr(a.series, name) else "summary"
        x = np.asarray(getattr(getattr(a, src), name), dtype=float)
        y = np.asarray(getattr(getattr(b, src), name), dtype=float)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(y, x, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=f"{phase}: {name}")
