"""Floating-point work of one scenario-step of the compiled discrete-time kernel, and this core's peak.

    nice -n 10 python benchmarks/engine_flops.py            # counts, throughput, engine ratio

1. **Count** (static, from the kernel's code): the AST of each kernel function of
   ``usv_verify/sim/compiled_phases.py`` and ``compiled_scalar.py`` is walked (the lanes kernel does the same
   arithmetic per lane); every float ``+ - * /`` (and ``**``, unary minus,
   augmented assignment) is one flop, every ``math.*`` call one "transcendental" (counted apart; each is
   some 10-40 flops in libm), a call to another kernel function adds that function's count, a ``for``
   over ``range(3)`` multiplies by 3 (over the set's rows by ``m``, its groups by ``g x p``); an ``if``
   counts its test and the costlier branch (an upper bound along one path). Integer index arithmetic
   (names ``i j n n0 n1 p q r k hi ri`` and integer literals on both sides) is not counted; a real power
   ``x ** y`` is a transcendental, ``x ** 2`` one flop.
   One scenario-step in shared mode with the autonomy engaged = one plant step (RK4, margin) +
   1/control_every of a control sample (switch, control law, Euler advance, blend, summaries).
2. **Peak**: a numba loop of fused multiply-adds, scalar (12 independent chains, no SIMD) and
   vectorised (``fastmath``, AVX2, over 256 doubles that stay in L1), in GFLOP/s (an FMA = 2 flops).
3. **Engine**: ``simulate`` (compiled) of B rows in shared mode on P_a1, steps per second.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import json
import math
import statistics
import time

import numba
import numpy as np

from types import SimpleNamespace

from usv_verify.model.constraints import constraint_groups
from usv_verify.sim import compiled_phases, compiled_scalar

#: the kernel's functions by name: the row-wise phases and the scalar pieces (the lanes kernel,
#: usv_verify/sim/compiled_lanes.py, does the same arithmetic per lane in the same order)
C = SimpleNamespace(**{**vars(compiled_scalar), **vars(compiled_phases), "constraint_groups": constraint_groups})

INT_NAMES = {"i", "j", "n", "n0", "n1", "p", "q", "r", "k", "hi", "ri", "c_i"}


def _is_int(node) -> bool:
    if isinstance(node, ast.Constant) and isinstance(node.value, int):
        return True
    return isinstance(node, ast.Name) and node.id in INT_NAMES


class Counter:
    """Flops (``f``) and transcendentals (``t``) of a kernel function, along its costliest path."""

    def __init__(self, m: int, groups: tuple[int, int]):
        self.m, self.groups, self.memo = m, groups, {}

    def of(self, name: str) -> tuple[float, float]:
        if name not in self.memo:
            fn = getattr(C, name)
            src = inspect.getsource(getattr(fn, "py_func", fn))
            tree = ast.parse(src)
            self.memo[name] = self.block(tree.body[0].body)
        return self.memo[name]

    def block(self, stmts) -> tuple[float, float]:
        f = t = 0.0
        for s in stmts:
            a, b = self.stmt(s)
            f, t = f + a, t + b
        return f, t

    def trip(self, it) -> float:
        if isinstance(it, ast.Call) and getattr(it.func, "id", "") == "range":
            arg = it.args[-1] if len(it.args) == 1 else it.args[1]
            if isinstance(arg, ast.Constant):
                return float(arg.value)
            txt = ast.unparse(arg)
            if "groups.shape[0]" in txt or "kg.shape[1]" in txt:
                return float(self.groups[0])
            if "groups.shape[1]" in txt:
                return float(self.groups[1])
            return float(self.m)  # S.shape[0]: the set's rows
        if isinstance(it, ast.Tuple):
            return float(len(it.elts))
        return 1.0

    def stmt(self, s) -> tuple[float, float]:
        if isinstance(s, ast.For):
            a, b = self.block(s.body)
            n = self.trip(s.iter)
            return a * n, b * n
        if isinstance(s, ast.If):
            a0, b0 = self.expr(s.test)
            a1, b1 = self.block(s.body)
            a2, b2 = self.block(s.orelse)
            return (a0 + a1, b0 + b1) if a1 + 20 * b1 >= a2 + 20 * b2 else (a0 + a2, b0 + b2)
        if isinstance(s, ast.While):
            return self.block(s.body)
        if isinstance(s, ast.AugAssign):
            a, b = self.expr(s.value)
            return a + (0 if _is_int(s.target) or _is_int(s.value) else 1), b
        if isinstance(s, (ast.Expr, ast.Assign, ast.Return)) and getattr(s, "value", None) is not None:
            return self.expr(s.value)
        return 0.0, 0.0

    def expr(self, e) -> tuple[float, float]:
        if e is None:
            return 0.0, 0.0
        if isinstance(e, ast.BinOp):
            a1, b1 = self.expr(e.left)
            a2, b2 = self.expr(e.right)
            if isinstance(e.op, ast.Pow) and not (isinstance(e.right, ast.Constant) and e.right.value == 2):
                return a1 + a2, b1 + b2 + 1  # a real power is a transcendental (exp and log)
            own = 0 if (_is_int(e.left) and _is_int(e.right)) or isinstance(e.op, (ast.FloorDiv, ast.Mod)) \
                and (_is_int(e.left) or _is_int(e.right)) else 1
            return a1 + a2 + own, b1 + b2
        if isinstance(e, ast.UnaryOp):
            a, b = self.expr(e.operand)
            return a + (1 if isinstance(e.op, ast.USub) and not isinstance(e.operand, ast.Constant) else 0), b
        if isinstance(e, ast.IfExp):
            a0, b0 = self.expr(e.test)
            a1, b1 = self.expr(e.body)
            a2, b2 = self.expr(e.orelse)
            return (a0 + max(a1, a2), b0 + max(b1, b2))
        if isinstance(e, ast.Call):
            a = b = 0.0
            for arg in e.args:
                x, y = self.expr(arg)
                a, b = a + x, b + y
            fn = e.func
            if isinstance(fn, ast.Attribute) and getattr(fn.value, "id", "") == "math" and fn.attr not in (
                    "isnan", "isfinite"):
                b += 1
            elif isinstance(fn, ast.Name) and fn.id.startswith("_") and hasattr(C, fn.id):
                x, y = self.of(fn.id)
                a, b = a + x, b + y
            return a, b
        a = b = 0.0
        for child in ast.iter_child_nodes(e):
            if isinstance(child, ast.expr):
                x, y = self.expr(child)
                a, b = a + x, b + y
        return a, b


def count(m: int, groups: tuple[int, int], control_every: int) -> dict:
    """Per scenario-step: ``human`` (shared mode, the human driving: switch, blend, summaries, plant step;
    the control law is skipped while the autonomy is not engaged), ``engaged`` (shared mode with the
    autonomy engaged: the control law too) and ``auto`` (autonomy mode: no switch)."""
    c = Counter(m, groups)
    plant = [c.of("_rk4_row"), c.of("_track_margin")]
    tail = [c.of("_blend_phase"), c.of("_accumulate_phase")]
    law, switch = c.of("_control_law_phase"), c.of("_switch_phase")

    def tot(parts_plant, parts_sample):
        f = sum(x[0] for x in parts_plant) + sum(x[0] for x in parts_sample) / control_every
        t = sum(x[1] for x in parts_plant) + sum(x[1] for x in parts_sample) / control_every
        return f, t
    per = {n: c.of(n) for n in ("_derivs", "_rk4_row", "_track_margin", "_switch_phase", "_level", "_envelope",
                                 "_position_level", "_velocity_level", "_control_law_row", "_advance_row",
                                 "_control_law_phase", "_blend_phase", "_accumulate_phase")}
    return {"m": m, "groups": groups, "control_every": control_every, "per_function": per,
            "human": tot(plant, [switch] + tail), "engaged": tot(plant, [switch, law] + tail),
            "auto": tot(plant, [law] + tail)}


# -- peak ------------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _fma_scalar(n, a, b):
    x0 = x1 = x2 = x3 = x4 = x5 = x6 = x7 = x8 = x9 = x10 = x11 = 1.0
    for _ in range(n):  # 12 independent chains (FMA latency x ports), scalar vfmadd..sd (checked in the asm)
        x0 = x0 * a + b
        x1 = x1 * a + b
        x2 = x2 * a + b
        x3 = x3 * a + b
        x4 = x4 * a + b
        x5 = x5 * a + b
        x6 = x6 * a + b
        x7 = x7 * a + b
        x8 = x8 * a + b
        x9 = x9 * a + b
        x10 = x10 * a + b
        x11 = x11 * a + b
    return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7 + x8 + x9 + x10 + x11


@numba.njit(cache=True, fastmath=True)
def _fma_vector(n, x, a, b):
    for _ in range(n):  # vfmadd..pd on ymm (AVX2), one load and one store per 4 FMAs: L1-bound
        for k in range(x.shape[0]):
            x[k] = x[k] * a + b
    return x[0]


def peak(seconds: float = 0.5) -> dict:
    a, b = 0.999999, 1e-7
    _fma_scalar(10, a, b)
    x = np.ones(256)  # 2 KiB: stays in L1
    _fma_vector(1, x, a, b)
    out = {}
    for name, fn, flops in (("scalar", lambda n: _fma_scalar(n, a, b), 24),
                            ("vector", lambda n: _fma_vector(n, x, a, b), 2 * x.size)):
        n = 1000
        while True:
            t0 = time.perf_counter()
            fn(n)
            dt = time.perf_counter() - t0
            if dt > seconds / 5:
                break
            n *= 4
        rates = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn(n)
            rates.append(n * flops / (time.perf_counter() - t0) / 1e9)
        out[name] = statistics.median(rates)
    return out


def engine(batch: int, t_final: float) -> dict:
    """``simulate`` (compiled) of ``batch`` copies of P_a1's own case: shared mode (the autonomy engages
    only briefly: the human drives) and autonomy mode (the control law every sample)."""
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS
    from usv_verify.sim.simulator import Mode, simulate
    sc = PAPER_SCENARIOS["paper-fig3-pa1"]
    prob = sc.problem(eta0=np.tile(np.reshape(sc.eta0, (1, 3)), (batch, 1)),
                      V0=np.tile(np.reshape(sc.V0, (1, 3)), (batch, 1)),
                      names=tuple(f"r{i}" for i in range(batch)))
    opts = sc.sim_options(t_final=t_final, keep_series=False, engine="compiled")
    out = {"batch": batch, "control_every": opts.control_every, "m": sc.polytope.m,
           "groups": tuple(C.constraint_groups(sc.polytope).rows.shape)}
    for mode in (Mode.SHARED, Mode.AUTO):
        simulate(prob, mode, opts)  # compile / load
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            res = simulate(prob, mode, opts)
            times.append(time.perf_counter() - t0)
        assert res.engine == "compiled"
        steps = batch * opts.n_steps
        out[mode.value] = {"steps": steps, "seconds": statistics.median(times),
                           "steps_per_s": steps / statistics.median(times),
                           "engaged_share": float(np.mean(res.summary.autonomy_time) / t_final)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    eng = engine(args.batch, args.t_final)
    cnt = count(eng["m"], eng["groups"], eng["control_every"])
    pk = peak()
    for name, (a, b) in cnt["per_function"].items():
        print(f"  {name:20s} {a:7.0f} flops {b:4.0f} transcendentals")
    print(f"peak: scalar FMA {pk['scalar']:.2f} GFLOP/s, vectorised FMA {pk['vector']:.2f} GFLOP/s")
    for label, key, mode in (("shared, human driving", "human", "shared"), ("shared, autonomy engaged", "engaged", None),
                             ("autonomy mode", "auto", "auto")):
        f, t = cnt[key]
        line = f"{label}: {f:.0f} flops + {t:.1f} transcendentals per scenario-step"
        if mode is not None:
            e = eng[mode]
            sh = e["engaged_share"]
            if key == "human":  # the control law runs on the engaged share of the samples
                f = f + sh * (cnt["engaged"][0] - cnt["human"][0])
                t = t + sh * (cnt["engaged"][1] - cnt["human"][1])
            for tw in (0, 20):
                g = (f + tw * t) * e["steps_per_s"] / 1e9
                line += (f"\n    transcendental = {tw:2d} flops: {f + tw * t:.0f} flops/step x "
                         f"{e['steps_per_s'] / 1e6:.2f} M steps/s = {g:.2f} GFLOP/s = {g / pk['scalar']:.2f} of scalar, "
                         f"{g / pk['vector']:.3f} of vector peak (engaged {sh:.1%} of the samples)")
        print(line)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"count": cnt, "peak": pk, "engine": eng}, fh, indent=1, default=list)


if __name__ == "__main__":
    main()
