"""Which compiled integrator for the continuous holds: CyRK (``nbsolve2_ivp``, DOP853, C++) against this
package's numba DOP853 (:mod:`usv_verify.sim.compiled_holds`) and ``solve_ivp``, on the same right-hand side.

    pip install CyRK        # optional; the script says so when it is missing
    nice -n 10 python benchmarks/integrator_choice.py

One hold (P_a1 cut to 12 s, its own case's first hand-over, the paper's reading) integrated over
[t_h, t_h + T] for T = 0.1 and 0.5 s without events (CyRK's numba entry point has none), rtol 1e-8, atol
1e-10, dense output on: ``solve_ivp`` calling :meth:`ClosedLoop.rhs` (numpy, Python), CyRK calling a
``cfunc`` around :func:`usv_verify.sim.compiled_loop.rhs_row`, and :func:`run_holds` (which also locates
both events and evaluates the metrics on the 0.5 ms grid). Medians of interleaved rounds; the end states
are compared.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import NamedTuple

import numba as nb
import numpy as np
from scipy.integrate import solve_ivp

from usv_verify.analyses import handover as H
from usv_verify.model.handover_readings import PAPER_HANDOVER
from usv_verify.scenarios.shipped import PAPER_SCENARIOS
from usv_verify.sim import compiled_holds as CH
from usv_verify.sim import compiled_loop as CL
from usv_verify.sim.closed_loop import pack
from usv_verify.sim.continuous import ClosedLoop


class _W(NamedTuple):  # the work arrays rhs_row touches, as views of CyRK's args buffer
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
    k1e: np.ndarray
    k1v: np.ndarray


def main() -> None:
    sc = dataclasses.replace(PAPER_SCENARIOS["paper-fig3-pa1"], t_final=12.0)
    s = H.collect_handovers(sc, (), 0, 1).states[0]
    design, cst, _ = H.engage_under(sc, PAPER_HANDOVER, [s], H.actuator_limits(sc)[0])
    prob = sc.problem(controller=design, eta0=s.eta[None], V0=s.V[None])
    clock = H.stack_states(cst)
    y0 = pack(prob.eta0, prob.V0, clock.alpha_c, clock.kappa_hat, clock.Mhat)[0]
    ode = ClosedLoop(prob, state0=clock)
    Hp = CL.loop_params(prob, clock)
    try:
        from CyRK import nb_diffeq_addr, nbsolve2_ivp
    except ImportError:
        nbsolve2_ivp = None
        print("CyRK is not installed: only solve_ivp and the package's integrator are measured")
    runs = {}
    runs["solve_ivp"] = lambda T: solve_ivp(ode.rhs, (s.t, s.t + T), y0, method="DOP853", rtol=1e-8, atol=1e-10,
                                            dense_output=True).y[:, -1]
    runs["numba DOP853 (run_holds)"] = lambda T: CH.run_holds(prob, clock, y0[None], np.array([s.t]), T,
                                                              max_nfev=10**7)
    if nbsolve2_ivp is not None:
        H0 = Hp  # a global of the cfunc: frozen as constants (rhs_row only reads it)

        def diffeq(dy_p, t, y_p, a_p):
            y = nb.carray(y_p, (21,))
            dy = nb.carray(dy_p, (21,))
            a = nb.carray(a_p, (60,))
            W = _W(a[0:3], a[3:6], a[6:9], a[9:12], a[12:15], a[15:18], a[18:21], a[21:24], a[24:27], a[27:30],
                   a[30:33], a[33:36], a[36:39], a[39:42], a[42:45], a[45:48], a[48:51])
            CL.rhs_row(H0, 0, t, y, W, a[51:54], a[54:57], a[57:60], dy)
        t0 = time.perf_counter()
        addr = nb_diffeq_addr(diffeq)
        args = np.zeros(60)
        sol = nbsolve2_ivp(addr, (s.t, s.t + 0.01), y0, method="DOP853", rtol=1e-8, atol=1e-10, args=args,
                           dense_output=True)
        print(f"CyRK cfunc + solver compiled in {time.perf_counter() - t0:.1f} s")

        def cyrk(T):
            sol = nbsolve2_ivp(addr, (s.t, s.t + T), y0, method="DOP853", rtol=1e-8, atol=1e-10, args=args,
                               dense_output=True)
            y = np.array(sol.y[:, -1])
            sol.free()
            return y
        runs["CyRK nbsolve2_ivp DOP853"] = cyrk
    runs["numba DOP853 (run_holds)"](0.01)
    for T in (0.1, 0.5):
        times = {k: [] for k in runs}
        ends = {}
        for _ in range(3):
            for k, f in runs.items():
                t1 = time.perf_counter()
                ends[k] = f(T)
                times[k].append(time.perf_counter() - t1)
        base = statistics.median(times["solve_ivp"])
        print(f"T = {T} s:")
        for k in runs:
            m = statistics.median(times[k])
            diff = "" if k.startswith("numba") else f", |y - y_scipy| = {np.max(np.abs(ends[k] - ends['solve_ivp'])):.2e}"
            print(f"  {k:28s} {m * 1e3:9.2f} ms  (solve_ivp / this = {base / m:7.1f}){diff}")


if __name__ == "__main__":
    main()
