"""Run claims on several processes: groups that share a campaign go to one process.

Claims are grouped so that those sharing one adversarial campaign (the invariance readings of one
scenario) run in the same process and share its memoised search; groups are dealt to workers
largest first. Every check is deterministic for a given budget, so the verdicts do not depend on
the number of workers or on the order in which groups finish; results are returned in the order
the ids were given. The pool itself is :func:`usv_verify.sim.executor.make_pool`.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable

from usv_verify.profiles import Budget
from usv_verify.sim.executor import default_workers, make_pool

from .registry import ClaimRun, get_claim, run_claim, run_claims

__all__ = ["group_claims", "run_claims_parallel"]

#: rough relative cost of a claim, by id prefix, for load balancing (measured in the quick profile)
_COST = (("thm3.invariance", 10.0), ("margins.", 6.0), ("thm3.", 5.0), ("fig5.", 8.0), ("thm1.", 6.0),
         ("rem7.guard-effect", 8.0))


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
    out = []
    for cid in ids:
        r = run_claim(cid, budget)
        out.append((cid, r.result, r.seconds))
    return out


def run_claims_parallel(ids: list[str], budget: Budget, *, workers: int | None = None,
                        progress: Callable[[int, int, str], None] | None = None,
                        pool: ProcessPoolExecutor | None = None, extra: list | None = None):
    """Like :func:`usv_verify.claims.registry.run_claims` for registered ids, on ``workers`` processes.

    ``extra`` is a list of ``(function, *args)`` run on the same pool after the
    claims were queued; their results are returned as a second list.
    """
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
