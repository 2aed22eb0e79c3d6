"""Checks added for the mutants of ``tools/mutate.py`` that the suite let survive (see docs/mutation.md).

Each test names the mutant ids it kills; every one fails on its mutants and passes on the code.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from usv_verify.model.constraints import PA1, constraint_groups
from usv_verify.model.controller import (
    PAPER_GAINS,
    ControllerState,
    FilterInit,
    FtppcDesign,
    FtppcGains,
    tracking_error,
)
from usv_verify.errors import InvalidParameter
from usv_verify.model.filter import PAPER_FILTER, TANH_BOUND, FilterParams, filter_derivatives
from usv_verify.model.performance import ExponentialEnvelope, FixedTimeEnvelope
from usv_verify.model.plant import CYBERSHIP2, body_to_earth
from usv_verify.model.shared import (
    DangerousReading,
    SwitchParams,
    classify,
    row_conditions,
    switch_update_rows,
    update_switch,
)

DESIGN = FtppcDesign()


def _reference(batch: int) -> tuple[np.ndarray, np.ndarray]:
    """A straight-line reference point (heading 1.3 rad, 0.05 m/s surge) repeated ``batch`` times."""
    eta_d = np.tile([-1.75, -2.0, 1.3], (batch, 1))
    return eta_d, body_to_earth(eta_d[:, 2], np.tile([0.05, 0.0, 0.0], (batch, 1)))


def _engage(design: FtppcDesign, state: ControllerState, rows, t: float, eta: np.ndarray, restart) -> ControllerState:
    """Engage ``rows`` at ``t`` with the bumpless filter start (``alpha_c = V = 0``)."""
    eta_d, eta_d_dot = _reference(eta.shape[0])
    return design.engage(state, np.asarray(rows), t, eta, np.zeros_like(eta), eta_d, eta_d_dot,
                         restart_clock=restart, init=FilterInit.VELOCITY)


@pytest.mark.parametrize(
    "env",
    [ExponentialEnvelope(psi0=2.0, psi_inf=0.1, rate_l=0.5), FixedTimeEnvelope(psi0=2.0, psi_inf=0.1, lam=0.5, p=5, d=6)],
    ids=["exponential", "fixed-time"],
)
def test_initial_psi0_for_gives_the_requested_initial_width(env):
    """Kills performance.py:179:47:arith-Sub-Add (``width - psi_inf`` -> ``width + psi_inf``)."""
    widths = np.array([0.5, 3.0])
    np.testing.assert_allclose(env.value(0.0, psi0=env.initial_psi0_for(widths)), widths, rtol=1e-14)


def test_default_gains_and_filter_are_the_section_iv_values():
    """Kills controller.py:94:18:const-x2 (``l_V = 2.0`` -> 4.0) and its siblings on the other defaults."""
    g = PAPER_GAINS
    assert (g.k_eta, g.k_V, g.l_eta, g.l_V, g.delta, g.rho) == (0.3, 0.3, 2.0, 2.0, 7.0, 5.0)
    f = PAPER_FILTER
    assert (f.tau_f, f.m, f.b, f.b_bar, f.kappa0) == (5.0, 3.0, 5.0, 7.0, 0.0)


@pytest.mark.parametrize("level", ["k_eta", "k_V"])
def test_v_positive_condition_is_k_squared_below_pi_at_each_level(level):
    """Kills controller.py:116:26:arith-Pow-Mult and controller.py:116:28:const-x2 (``k**2`` -> ``k*2``, ``k**4``).

    k = 1.7 separates them: k^2 = 2.89 < pi, but 2k = 3.4 and k^4 = 8.35 are not.
    """
    assert FtppcGains(**{level: 1.7}).v_positive_guaranteed
    assert not FtppcGains(**{level: 1.8}).v_positive_guaranteed  # k^2 = 3.24 > pi


def test_an_explicit_Mhat0_is_the_initial_estimate_and_must_be_3x3():
    """Kills controller.py:142:94:const-x2 and controller.py:142:97:const-x2 (the (3, 3) shape check)."""
    M0 = 2.0 * CYBERSHIP2.Minv
    design = FtppcDesign(Mhat0=M0)
    np.testing.assert_array_equal(design.initial_state(2).Mhat, [M0, M0])
    with pytest.raises(InvalidParameter) as info:
        FtppcDesign(Mhat0=np.eye(2))
    assert info.value.name == "Mhat0"


def test_engage_without_restart_puts_the_rows_back_on_the_global_clock():
    """Kills controller.py:187:35:where-swap: engaged rows get ``t0 = 0``, the others keep theirs."""
    eta_d, _ = _reference(2)
    state = _engage(DESIGN, DESIGN.initial_state(2), [True, True], 3.0, eta_d, restart=True)
    np.testing.assert_array_equal(state.t0, [3.0, 3.0])
    state = _engage(DESIGN, state, [True, False], 4.0, eta_d, restart=False)
    np.testing.assert_array_equal(state.t0, [0.0, 3.0])


def test_engage_with_restart_resets_the_velocity_envelope_only_on_restarted_rows():
    """Kills controller.py:195:22:where-swap (``psi0_V`` reset on the rows that do not restart)."""
    eta_d, _ = _reference(2)
    state = replace(DESIGN.initial_state(2), psi0_V=np.full((2, 3), 1.0))
    state = _engage(DESIGN, state, [True, True], 2.0, eta_d, restart=np.array([True, False]))
    np.testing.assert_array_equal(state.psi0_V, [[DESIGN.env_V.psi0] * 3, [1.0] * 3])


def test_virtual_control_returns_the_position_level_only():
    """Kills controller.py:252:41:const-x2 (``e6[:, :3]`` -> ``e6[:, :6]``)."""
    eta_d, eta_d_dot = _reference(2)
    eta = eta_d + np.array([[0.01, -0.02, 0.005], [-0.03, 0.0, 0.01]])
    state = _engage(DESIGN, DESIGN.initial_state(2), [True, True], 0.0, eta, restart=False)
    alpha, z, e, psi, inside = DESIGN.virtual_control(0.0, eta, eta_d, eta_d_dot, state)
    for arr in (alpha, z, e, psi, inside):
        assert arr.shape == (2, 3)
    np.testing.assert_array_equal(e, tracking_error(eta, eta_d))
    out = DESIGN.output(0.0, eta, np.zeros((2, 3)), eta_d, eta_d_dot, state)
    np.testing.assert_array_equal(z, out.z_eta)
    np.testing.assert_array_equal(alpha, out.alpha)


def test_the_barrier_is_open_z_equal_to_k_is_invalid():
    """Kills controller.py:268:56:compare-Lt-LtE and controller.py:270:28:logic-BitAnd-BitOr.

    ``|z| < k`` (Remark 6) is strict: with k set to the error's own ``|z|`` the output is
    finite but not valid, and tau is zeroed; a k one part in 1e9 larger is valid.
    """
    eta_d, eta_d_dot = _reference(1)
    e = np.array([[DESIGN.env_eta.initial_value * (2 / np.pi) * np.arctan(0.2), 0.0, 0.0]])
    probe = _engage(DESIGN, DESIGN.initial_state(1), [True], 0.0, eta_d + e, restart=False)
    z = float(DESIGN.output(0.0, eta_d + e, np.zeros((1, 3)), eta_d, eta_d_dot, probe).z_eta[0, 0])
    assert z == pytest.approx(0.2)
    for k, valid in ((z, False), (z * (1 + 1e-9), True)):
        design = FtppcDesign(gains=FtppcGains(k_eta=k, k_V=k))
        state = _engage(design, design.initial_state(1), [True], 0.0, eta_d + e, restart=False)
        out = design.output(0.0, eta_d + e, np.zeros((1, 3)), eta_d, eta_d_dot, state)
        assert out.z_eta[0, 0] == z
        assert bool(out.barrier_ok[0]) is valid and bool(out.valid[0]) is valid
        assert np.all(np.isfinite(out.tau))
        assert bool(np.any(out.tau != 0.0)) is valid


def test_filter_derivatives_are_eq21_and_eq22():
    """Eq. 21-22 at three points.

    filter.py:58:42:arith-Sub-Add (``- b_bar kappa_hat`` -> ``+``) keeps kappa_hat >= 0, so the
    Proposition 1 claims pass on it; the suite kills it only through a closed-loop claim. This kills
    it without a simulation.
    """
    p = FilterParams(tau_f=5.0, m=3.0, b=5.0, b_bar=7.0)
    omega = np.array([-0.4, 0.0, 0.25])
    kappa = np.array([0.0, 0.3, 1.2])
    alpha_c_dot, kappa_dot = filter_derivatives(omega, kappa, p)
    np.testing.assert_allclose(alpha_c_dot, -0.7 * omega - kappa * np.tanh(kappa * omega / 3.0), rtol=1e-15)
    np.testing.assert_allclose(kappa_dot, [2.0, -2.1, 1.25 - 8.4], rtol=1e-14)


def test_tanh_bound_is_the_maximum_of_abs_x_minus_x_tanh_x():
    """Kills filter.py:27:14:const-x2: TANH_BOUND bounds ``|y| - y tanh(y)`` and is its maximum to 1e-4 (I-17)."""
    y = np.linspace(0.0, 10.0, 200_001)
    peak = float(np.max(np.abs(y) - y * np.tanh(y)))
    assert peak <= TANH_BOUND < peak + 1e-4


@pytest.mark.parametrize("reading", list(DangerousReading), ids=[r.value for r in DangerousReading])
def test_the_simulators_switch_update_is_classify_then_update_switch(reading):
    """``row_conditions`` + ``switch_update_rows`` (the simulator's hot path) equal eq. 20 and 47-48
    evaluated per group by ``classify`` + ``update_switch``, on random states around P_a1.

    The suite reaches ``switch_update_rows`` only through closed-loop runs: shared.py:227:32:const-0-1
    (dangerous -> k = 1, the autonomy never engages) survives every unit test and dies in a 26 s
    simulation. This kills it, and the other mutants of the function, in well under a second.
    """
    params = SwitchParams(b1=0.3, b2=0.45, dangerous_reading=reading)
    groups = constraint_groups(PA1)
    rng = np.random.default_rng(11)
    n = 4000
    eta = rng.uniform([-2.3, -2.8, -1.9], [-0.7, 0.8, 1.9], (n, 3))
    V = rng.uniform(-0.6, 0.6, (n, 3))
    k_prev = rng.integers(0, 2, (n, groups.n_groups)).astype(float)
    cls = classify(groups.x(eta), groups.x_dot(eta[:, 2], V), params)
    for region in (cls.safe, cls.dangerous, cls.hysteresis):
        assert 100 < region.sum() < region.size - 100  # every branch of eq. 47-48 is exercised
    row_safe, row_dangerous = row_conditions(PA1.values(eta), body_to_earth(eta[:, 2], V) @ PA1.S.T, params)
    np.testing.assert_array_equal(
        switch_update_rows(k_prev, row_safe, row_dangerous, groups.rows), update_switch(k_prev, cls)
    )
