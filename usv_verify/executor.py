"""Run claims and simulations on several processes (both cores of the machine by default).

Claims are grouped so that those sharing one adversarial campaign (the
invariance readings of one scenario) run in the same process and share its
memoised search; groups are dealt to workers largest first. Every check is
deterministic for a given budget, so the verdicts do not depend on the number
of workers or on the order in which groups finish; results are returned in the
order the ids were given.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable

from .profiles import Budget

__all__ = ["default_workers", "make_pool", "run_claims_parallel", "group_claims", "simulate_split"]

#: rough relative cost of a claim, by id prefix, for load balancing (measured in the quick profile)
_COST = (("thm3.invariance", 10.0), ("margins.", 6.0), ("thm3.", 5.0), ("fig5.", 8.0), ("thm1.", 6.0),
         ("rem7.guard-effect", 8.0))


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def _cost(claim_id: str) -> float:
    for prefix, c in _COST:
        if claim_id.startswith(prefix):
            return c
    return 0.3


def group_claims(ids: list[str]) -> list[list[str]]:
    """Groups of ids that should run in one process (a scenario's invariance readings together)."""
    groups: dict[str, list[str]] = {}
    for cid in ids:
        if cid.startswith("thm3.invariance") and "/" in cid and not any(
                cid.startswith(f"thm3.invariance.{k}") for k in ("saturation", "disturbance", "mismatch", "period")):
            key = "inv:" + cid.split("/", 1)[1]
        elif cid.startswith("fig5."):
            key = "fig5"  # the Fig. 5-6 runs are cached per process
        else:
            key = "one:" + cid
        groups.setdefault(key, []).append(cid)
    return sorted(groups.values(), key=lambda g: -sum(map(_cost, g)))


def _run_group(ids: list[str], budget: Budget):
    from .claims.registry import run_claim

    out = []
    for cid in ids:
        r = run_claim(cid, budget)
        out.append((cid, r.result, r.seconds))
    return out


def make_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool (fork where available: the registry is already imported)."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    return ProcessPoolExecutor(max_workers=default_workers() if workers is None else workers, mp_context=ctx)


def run_claims_parallel(ids: list[str], budget: Budget, *, workers: int | None = None,
                        progress: Callable[[int, int, str], None] | None = None,
                        pool: ProcessPoolExecutor | None = None, extra: list | None = None):
    """Like :func:`usv_verify.claims.registry.run_claims` for registered ids, on ``workers`` processes.

    ``extra`` is a list of ``(function, *args)`` run on the same pool after the
    claims were queued; their results are returned as a second list.
    """
    from .claims.registry import ClaimRun, get_claim, run_claims

    workers = default_workers() if workers is None else workers
    if pool is None and (workers <= 1 or len(ids) < 2):
        runs = run_claims(ids, budget, progress=progress)
        return runs, [fn(*args) for fn, *args in (extra or [])]
    own = pool is None
    pool = make_pool(workers) if own else pool
    try:
        done: dict[str, tuple] = {}
        pending = {pool.submit(_run_group, g, budget): g for g in group_claims(ids)}
        extra_futs = [pool.submit(fn, *args) for fn, *args in (extra or [])]
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                group = pending.pop(fut)
                for cid, result, seconds in fut.result():
                    done[cid] = (result, seconds)
                if progress is not None:
                    progress(len(done), len(ids), group[-1])
        extras = [f.result() for f in extra_futs]
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    return [ClaimRun(get_claim(cid), *done[cid]) for cid in ids], extras


def _simulate_rows(problem, rows, mode, options, clocks, blends):
    from .simulator import simulate
    from dataclasses import replace as _replace

    sub = _replace(problem, reference=problem.reference.take(rows) if problem.reference.batch > 1 else problem.reference,
                   joystick=problem.joystick.take(rows) if problem.joystick.batch > 1 else problem.joystick,
                   eta0=problem.eta0[rows], V0=problem.V0[rows], names=tuple(problem.names[i] for i in rows))
    pick = (lambda x: x if x is None or isinstance(x, str) or not hasattr(x, "__len__")
            else [x[i] for i in rows])
    return simulate(sub, pick(mode), options, clocks=pick(clocks), blends=pick(blends))


def simulate_split(problem, mode, options, *, workers: int | None = None, clocks=None, blends=None):
    """:func:`usv_verify.simulator.simulate` with the batch split across ``workers`` processes.

    Summaries only (``options.keep_series`` must be False); the result is the
    same as one batched call (every scenario is independent), merged in order.
    """
    import numpy as np

    from .errors import InvalidParameter
    from .simulator import SimResult, Summary, simulate

    if options.keep_series:
        raise InvalidParameter("keep_series", True, "simulate_split keeps summaries only (keep_series=False)")
    workers = default_workers() if workers is None else workers
    B = problem.batch
    if workers <= 1 or B < 2:
        return simulate(problem, mode, options, clocks=clocks, blends=blends)
    chunks = [c.tolist() for c in np.array_split(np.arange(B), workers) if c.size]
    with make_pool(workers) as pool:
        parts = list(pool.map(_simulate_rows, [problem] * len(chunks), chunks, [mode] * len(chunks),
                              [options] * len(chunks), [clocks] * len(chunks), [blends] * len(chunks)))
    summary = Summary(*(np.concatenate([getattr(p.summary, f) for p in parts])
                        for f in Summary.__dataclass_fields__))
    return SimResult(
        names=sum((p.names for p in parts), ()), modes=sum((p.modes for p in parts), ()),
        clocks=sum((p.clocks for p in parts), ()), blends=sum((p.blends for p in parts), ()),
        options=options, status=sum((p.status for p in parts), ()),
        t_stop=np.concatenate([p.t_stop for p in parts]), messages=sum((p.messages for p in parts), ()),
        settling_time=parts[0].settling_time, summary=summary, series=None)
