"""What the compiled kernels are given: namedtuples of arrays (numba passes each as one struct).

:class:`Params` (read only), :class:`State` (what the loop advances, row-major: one row per scenario),
:class:`Record` (the series), :class:`Exogenous` (one block of the signals, evaluated by their own classes),
:class:`Work` (one row's work arrays, for the phases). The drivers allocate every array; the kernels
allocate nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Params", "State", "Record", "Exogenous", "Work", "N_REC3"]

#: series recorded per row and sample (3-vectors), in the order of :class:`usv_verify.sim.simulator.Series`
#: series recorded per row and sample (3-vectors), in the order of :class:`usv_verify.sim.simulator.Series`
(R_ETA, R_V, R_ED, R_TAU, R_UH, R_US, R_PE, R_PV, R_EE, R_EV, R_ZE, R_ZV, N_REC3) = range(13)


# -- what the kernel is given: namedtuples of arrays (numba passes them as one struct) -------------
class Params(NamedTuple):
    """What a run reads and never writes: the options, the per-row readings (``mode``, ``restart``,
    ``printed``), the joystick, the controller scalars ``g`` and matrices (``Cm``: m11, m22, m23 of
    the controller's model, ``CM``, ``CD`` its M and D), the plant (``Pm``, ``PD``, ``PMinv``), the
    thruster limits, the set (``S``, ``T``, ``norms``, ``groups``) and the switch (``b1``, ``b2``)."""

    n_steps: int
    dt: float
    ce: int
    h: float
    settle_after: float
    mode: np.ndarray
    restart: np.ndarray
    printed: np.ndarray
    per_ref: bool
    per_joy: bool
    has_policy: bool
    pol: np.ndarray
    jgain: np.ndarray
    g: np.ndarray
    Cm: np.ndarray
    CM: np.ndarray
    CD: np.ndarray
    Pm: np.ndarray
    PD: np.ndarray
    PMinv: np.ndarray
    lim: np.ndarray
    has_lim: bool
    S: np.ndarray
    T: np.ndarray
    norms: np.ndarray
    groups: np.ndarray
    b1: float
    b2: float
    printed_band: bool
    rec: bool
    rec_every: int
    all_human: bool


class State(NamedTuple):
    """What the loop advances, per row: plant, controller state, switch, status (a :class:`StopCode`),
    the held input ``u_s`` and ``n_last``, the step at which the numpy loop would stop for the row."""

    eta: np.ndarray
    V: np.ndarray
    alpha_c: np.ndarray
    kappa: np.ndarray
    Mhat: np.ndarray
    t0: np.ndarray
    psi0e: np.ndarray
    psi0v: np.ndarray
    alive: np.ndarray
    status: np.ndarray
    t_stop: np.ndarray
    engaged: np.ndarray
    kg: np.ndarray
    kagg: np.ndarray
    u_s: np.ndarray
    n_last: np.ndarray


class Record(NamedTuple):
    """The series: ``Rf`` (samples, B, N_REC3, 3) the 3-vectors, ``Rs`` (samples, B, 2) ``k`` and the
    margin, ``Rb`` (samples, B) ``engaged``."""

    Rf: np.ndarray
    Rs: np.ndarray
    Rb: np.ndarray


class Exogenous(NamedTuple):
    """One block of the signals evaluated by their own classes: reference ``ed``, ``edd`` and joystick
    force ``uh`` per step, disturbance ``d`` at ``t``, ``t + dt/2``, ``t + dt``."""

    ed: np.ndarray
    edd: np.ndarray
    uh: np.ndarray
    d: np.ndarray


class Work(NamedTuple):
    """Per-row work arrays (separate allocations, so that the compiler sees that they do not alias):
    the control law's levels and rates, the regressor, tau, u, e_V, the policy's force, the RK4
    stages, the envelope starts (see :func:`~.compiled_scalar._envelope`) and the switch's per-row
    conditions."""

    ee: np.ndarray
    pse: np.ndarray
    ze: np.ndarray
    ve: np.ndarray
    ce: np.ndarray
    tmp: np.ndarray
    psv: np.ndarray
    zv: np.ndarray
    vv: np.ndarray
    cv: np.ndarray
    acd: np.ndarray
    kd: np.ndarray
    w: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    ev: np.ndarray
    uhp: np.ndarray
    k1e: np.ndarray
    k1v: np.ndarray
    k2e: np.ndarray
    k2v: np.ndarray
    k3e: np.ndarray
    k3v: np.ndarray
    k4e: np.ndarray
    k4v: np.ndarray
    se: np.ndarray
    sv: np.ndarray
    p0e: np.ndarray
    p0v: np.ndarray
    rsafe: np.ndarray
    rdang: np.ndarray


def _work(m: int) -> Work:
    n3 = len(Work._fields) - 2
    return Work(*(np.empty(3) for _ in range(n3)), np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.bool_))

