"""Run claims on several processes: claims that share a run's cached work go to one process.

Claims with the same ``share:`` tag (an invariance campaign of one set, the Fig. 5 runs, the margin
studies) run in one process, in one :class:`~usv_verify.claims.context.RunContext`, and share its
caches; groups are dealt to workers largest first by their ``cost:`` weights. Every check is
deterministic for a given budget, so the verdicts do not depend on the number of workers or on the order
in which groups finish; results are returned in the order the ids were given. The pool itself is
:func:`usv_verify.sim.executor.make_pool`; a worker rebuilds the context from its budget and engine
(:meth:`RunContext.worker_args`) and first loads the claim plugins loaded here
(:func:`usv_verify.claims.plugins.loaded`: a forked worker has them already, a spawned one imports them).
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable

from usv_verify.profiles import Budget
from usv_verify.sim.executor import default_workers, make_pool, stop_pool

from .context import RunContext, as_context
from .plugins import load_plugins, loaded
from .registry import COSTS, ClaimRun, get_claim, run_claims

__all__ = ["group_claims", "run_claims_parallel"]


def group_claims(ids: list[str]) -> list[list[str]]:
    """Groups of registered ids that should run in one process (same ``share:`` tag), largest first."""
    groups: dict[str, list[str]] = {}
    for cid in ids:
        share = get_claim(cid).tag("share")
        groups.setdefault(f"share:{share}" if share else f"one:{cid}", []).append(cid)
    return sorted(groups.values(), key=lambda g: -_weight(g))


def _weight(group: list[str]) -> float:
    return sum(get_claim(c).weight for c in group)


def _run_group(ids: list[str], budget: Budget, engine: str | None, plugins: tuple[str, ...] = ()):
    load_plugins(plugins, entry_points=False)  # the parent's plugins (no-op where they are loaded already)
    ctx = RunContext(budget=budget, engine=engine)
    return [(r.claim.id, r.result, r.seconds) for r in run_claims(ids, ctx)]


def run_claims_parallel(ids: list[str], run: RunContext | Budget | str | None, *, workers: int | None = None,
                        progress: Callable[..., None] | None = None,
                        pool: ProcessPoolExecutor | None = None, extra: list | None = None):
    """Like :func:`usv_verify.claims.registry.run_claims` for registered ids, on ``workers`` processes.

    ``progress(k, n, claim_id, run)`` is called for each claim as its group finishes (as
    :func:`~usv_verify.claims.registry.run_claims` does). ``extra`` is a list of ``(function, *args)`` run on
    the same pool, queued after the heavy groups
    (``cost`` weight of at least :data:`COSTS` ``medium``) and before the many light ones, so that the
    queue ends with short tasks; their results are returned as a second list.
    """
    ctx = as_context(run)
    workers = default_workers() if workers is None else workers
    if pool is None and (workers <= 1 or len(ids) < 2):
        runs = run_claims(ids, ctx, progress=progress)
        return runs, [fn(*args) for fn, *args in (extra or [])]
    own = pool is None
    pool = make_pool(workers) if own else pool
    try:
        done: dict[str, tuple] = {}
        groups = group_claims(ids)
        heavy = [g for g in groups if _weight(g) >= COSTS["medium"]]
        light = [g for g in groups if _weight(g) < COSTS["medium"]]
        args = (*ctx.worker_args(), loaded())
        pending = {pool.submit(_run_group, g, *args): g for g in heavy}
        extra_futs = [pool.submit(fn, *a) for fn, *a in (extra or [])]
        pending.update({pool.submit(_run_group, g, *args): g for g in light})
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                pending.pop(fut)
                for cid, result, seconds in fut.result():
                    done[cid] = (result, seconds)
                    if progress is not None:  # each claim once, with its run (its verdict is counted)
                        progress(len(done), len(ids), cid, ClaimRun(get_claim(cid), result, seconds))
        extras = [f.result() for f in extra_futs]
    except BaseException:  # an interrupt (Ctrl-C) or a failed group: stop now, not after the running groups
        if own:
            stop_pool(pool, abandon=True)
        raise
    if own:
        stop_pool(pool, abandon=False)
    return [ClaimRun(get_claim(cid), *done[cid]) for cid in ids], extras
