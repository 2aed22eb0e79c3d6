"""The compiled engine's kernel: the numpy loop's body, row by row, step by step (:func:`_run_block`).

For each row of the batch, every step in the numpy loop's order (:class:`usv_verify.sim.simulator._NumpyLoop`):
the phases of :mod:`.compiled_phases` on that row's 3-vectors, inlined into the row loop. A batch-innermost
kernel (every phase a vectorised loop over the rows, struct of arrays) was measured against this one and did
not pay on the invariance campaigns, whose batches are small (benchmarks/ENGINE.md, section 2; the kernel is
``benchmarks/engine_lanes.py``).
"""

from __future__ import annotations

import numpy as np

from .compiled_jit import entry as _entry
from .compiled_jit import njit as _njit
from .compiled_phases import (
    _accumulate_phase,
    _blend_phase,
    _control_law_phase,
    _engage_row,
    _human_input,
    _plant_diverged,
    _record,
    _record_stopped,
    _rk4_row,
    _switch_phase,
    _track_margin,
)
from .compiled_scalar import _row_setup

__all__ = []


@_njit
def _run_row(i, n0, n1, P, St, A, R, X, W):
    """Row ``i`` of :func:`_run_block`: the control samples and plant steps ``n0 <= n < n1``.

    The phases are inlined here, one level deep (an inlined phase taking the namedtuples inside
    another one measured 15x slower: the tuples' reference counts are then not pruned)."""
    same_env = _row_setup(i, P.g, St.psi0e, St.psi0v, W.p0e, W.p0v)
    for n in range(n0, n1):
        j = n - n0
        t = n * P.dt
        if not St.alive[i]:  # stopped: only its series go on
            if P.rec and n % P.ce == 0 and n % P.rec_every == 0:
                _record_stopped(i, n, j, t, P, St, A, R, X, W)
            continue
        if n % P.ce == 0:  # one control sample: the phases of _NumpyLoop.control_sample
            ri = i if P.per_ref else 0
            ed, edd = X.ed[j, ri], X.edd[j, ri]
            uh = _human_input(i, j, t, P, St, A, X, W)
            just, eng = _switch_phase(i, n, t, P, St, A, W)
            if just:
                _engage_row(i, t, ed, edd, P, St, W)
            recording = P.rec and n % P.rec_every == 0
            if not _control_law_phase(i, n, t, just, ed, edd, same_env, P, St, A, W):
                if recording:
                    _record(i, n // P.rec_every, t, False, False, ed, uh, np.nan, P, St, R, W)
                if not P.rec:
                    break
                continue
            _blend_phase(i, uh, P, St, W)
            _accumulate_phase(i, n, t, ed, P, St, A, W)
            if recording:
                _record(i, n // P.rec_every, t, True, eng, ed, uh, St.kagg[i], P, St, R, W)
        if n == P.n_steps:
            break
        if not _rk4_row(i, j, P, St, X, W):  # one plant step: _NumpyLoop.plant_step
            _plant_diverged(i, n, t, P, St)
            if not P.rec:
                break
            continue
        _track_margin(i, t + P.dt, P, St, A, W)


@_entry
def _run_block(n0, n1, P, St, A, R, X, W):
    """Steps ``n0 <= n < n1`` of :func:`usv_verify.sim.simulator.simulate` for every row, in place.

    The exogenous signals of step ``n`` are ``X.*[n - n0]``. Row by row (:func:`_run_row`), step by
    step, this is the numpy loop's body in its phases: the switch (eq. 47-48, :func:`_switch_phase`),
    engagement (:func:`_engage_row`), the control law with its barrier checks
    (:func:`_control_law_phase`), the blend (eq. 46) and saturation (:func:`_blend_phase`), the
    summaries (:func:`_accumulate_phase`), the series (:func:`_record`) and one RK4 step of the plant
    with the input held (:func:`_rk4_row`, :func:`_track_margin`). The per-step phases are inlined
    into the row loop at numba's IR level (``inline="always"``), the phases that run only while the
    autonomy is engaged, or once per row, are calls. With ``P.rec``, every ``P.rec_every``-th step is
    written to the series, stopped rows included, and ``St.n_last`` gets the step at which the numpy
    loop would have stopped for the row.
    """
    for i in range(St.eta.shape[0]):
        if St.alive[i] or P.rec:
            _run_row(i, n0, n1, P, St, A, R, X, W)
