"""Killers for the mutants the 2026-12-15 re-measurement found alive (``python -m tools.mutate --sample 120
--seed 1 --jobs 2``; see docs/mutation.md): the barrier terms and eq. 31 checked against the module
docstring's formulas evaluated directly, and gains with ``l_eta != l_V``.

Each test names the mutants it kills; each fails on them and passes on the code.
"""

from __future__ import annotations

import numpy as np
import pytest

from usv_verify.model.controller import (FilterInit, FtppcDesign, FtppcGains, TermForm, barrier_terms)
from usv_verify.model.plant import body_to_earth, earth_to_body


def _direct(z, psi, psi_dot, k, l):
    """The docstring's per-DOF formulas, evaluated as printed (valid away from z = 0)."""
    theta = np.pi * z**2 / (2 * k**2)
    xi = np.pi * (1 + z**2) / (2 * psi)  # q = xi psi = pi (1 + z^2) / 2
    s, c, t = np.sin(theta), np.cos(theta), np.tan(theta)
    v = 1 / c**2 - k**2 / (xi * psi) * t
    return {
        "xi": xi, "v": v,
        "T1": l / (z * xi) * s * c,
        "T2": l * k**2 / (v * z * xi**2 * psi) * s**2,
        "T3a": k**2 * psi_dot / (2 * v * z * psi**2 * xi**2) * t,
        "T3b": k**2 * psi_dot * z / (2 * v * psi**2 * xi**2) * t,
    }


@pytest.mark.parametrize("form", list(TermForm))
def test_barrier_terms_are_the_docstring_formulas(form):
    """Kills ``controller.py:379:12:arith-Div-Mult`` (``xi = q * psi``: xi is returned, never used by the
    control law, so only a test of the term itself sees it) and any change to one of the terms."""
    rng = np.random.default_rng(7)
    k, l = 0.3, 2.0
    z = rng.uniform(0.05, 0.95, 200) * k * rng.choice([-1.0, 1.0], 200)
    psi = rng.uniform(0.02, 5.0, 200)
    psi_dot = -rng.uniform(0.0, 2.0, 200)
    bt = barrier_terms(z, psi, psi_dot, k, l, form, 1e-3)
    want = _direct(z, psi, psi_dot, k, l)
    for name, value in want.items():
        np.testing.assert_allclose(getattr(bt, name), value, rtol=1e-11, atol=0, err_msg=name)


def _state(design: FtppcDesign, eta, eta_d, eta_d_dot):
    B = eta.shape[0]
    return design.engage(design.initial_state(B), np.ones(B, dtype=bool), 0.0, eta, np.zeros((B, 3)), eta_d,
                         eta_d_dot, restart_clock=False, init=FilterInit.ALPHA)


@pytest.mark.parametrize("gains", [FtppcGains(), FtppcGains(l_eta=0.7, l_V=3.0, k_V=0.5)],
                         ids=["paper", "l_eta != l_V"])
def test_eq31_alpha_is_the_docstring_formula_while_the_envelope_shrinks(gains):
    """Eq. 31 at t = 1 s (psi_dot != 0) with |z| up to 0.8 k: ``alpha = J^T (eta_d_dot + psi_dot (2/pi)
    arctan z - v z - T1 - T2 - T3a - T3b)``. Kills ``controller.py:222:83:arith-Sub-Add`` (``+ T3b``: T3b
    is of order z^3 psi_dot, below what the closed-loop tests resolve) and, with ``l_eta != l_V``,
    ``controller.py:234:77:const-x2`` (``_l6`` repeated 6 times: a (12,) gain row)."""
    design = FtppcDesign(gains=gains)
    t = 1.0
    eta_d = np.array([[-1.75, -2.0, 1.3], [0.5, 0.2, -0.4], [1.0, -1.0, 0.1]])
    eta_d_dot = body_to_earth(eta_d[:, 2], np.tile([0.05, 0.0, 0.0], (3, 1)))
    psi_t = design.env_eta.value(t)
    # position errors of 0.2, 0.5 and 0.8 of the barrier (z = tan(pi e / (2 psi)) <= k)
    frac = np.array([[0.2, -0.5, 0.1], [0.8, 0.3, -0.6], [-0.7, 0.05, 0.4]])
    e = psi_t * (2 / np.pi) * np.arctan(frac * gains.k_eta)
    eta = eta_d + e
    state = _state(design, eta_d.copy(), eta_d, eta_d_dot)
    alpha, z, _e, psi, inside = design.virtual_control(t, eta, eta_d, eta_d_dot, state)
    assert inside.all()
    np.testing.assert_allclose(z, frac * gains.k_eta, rtol=1e-9)
    psi_dot = design.env_eta.rate(t)
    assert psi_dot < 0  # the envelope is still shrinking: T3a, T3b are not 0
    d = _direct(z, psi, psi_dot, gains.k_eta, gains.l_eta)
    J_alpha = (eta_d_dot + psi_dot * (2 / np.pi) * np.arctan(z) - d["v"] * z
               - d["T1"] - d["T2"] - d["T3a"] - d["T3b"])
    np.testing.assert_allclose(alpha, earth_to_body(eta[:, 2], J_alpha), rtol=1e-10, atol=1e-14)
    out = design.output(t, eta, state.alpha_c, eta_d, eta_d_dot, state)  # both levels, l_V on the second
    assert out.tau.shape == (3, 3) and np.all(np.isfinite(out.tau))
