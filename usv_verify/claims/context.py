"""The run context: everything one run of claims may use, passed explicitly from the edge.

A :class:`RunContext` is made by the caller -- the CLI from its options, a test or the property suite
from its profile -- and handed to :func:`usv_verify.claims.registry.execute`, which gives each check
its own copy with the claim's id (:meth:`RunContext.for_claim`). A check reads from it

* ``budget`` -- what it may spend (:class:`usv_verify.profiles.Budget`);
* ``engine`` -- the simulation engine the run prefers (``numpy`` or ``compiled`` forced everywhere,
  ``auto`` each simulation's options decide, None: whatever the enclosing block prefers;
  :func:`usv_verify.sim.compiled.preferred_engine` is entered around the check);
* ``executor`` -- where the invariance campaigns' independent search parts run (None: in this process;
  :mod:`usv_verify.sim.executor`);
* ``caches`` -- results shared between the claims of one run (an invariance campaign, the Fig. 5 runs,
  the margin studies), keyed by the *value* of what they were computed from, never by ``id()``;
* ``progress`` -- ``progress(k, n, claim_id, run)`` after each claim (a sink the caller owns);
* ``claim_id`` -- the id of the claim being checked, so that a check never repeats its own id.

Nothing here is module-level: two contexts never share a cache, so a test that plants a fault in a
fresh context cannot be served a result computed before the fault (the hazard of the per-process caches
this replaces). Sharing is the caller's choice: the same context for a whole run, one per worker task.
"""

from __future__ import annotations

import contextlib
import hashlib
import pickle
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from usv_verify.profiles import Budget, get_budget
from usv_verify.sim.compiled import check_engine, current_preference, preferred_engine

__all__ = ["RunContext", "Caches", "value_key", "as_context"]


def value_key(*parts: Any) -> tuple:
    """A hashable key for ``parts`` by value: hashable parts as they are, anything else (a scenario with
    numpy arrays, a design) by the sha256 of its pickle, with its type. Two equal values loaded twice
    give the same key; the same object mutated in place (none of ours is: they are frozen) would not.
    Raises ``TypeError`` for a part that cannot be pickled (the caller then does not cache)."""
    out = []
    for p in parts:
        try:
            hash(p)
            out.append(p)
        except TypeError:
            try:
                blob = pickle.dumps(p, protocol=5)
            except Exception as err:  # noqa: BLE001  (a lambda inside a user object: not cacheable)
                raise TypeError(f"cannot key {type(p).__name__} by value: {err}") from None
            out.append((type(p).__qualname__, hashlib.sha256(blob).hexdigest()))
    return tuple(out)


class Caches:
    """Results shared by the claims of one run, by kind and value key; ``keep`` bounds a kind's entries
    (least recently used dropped first), so that a run over many scenarios holds one campaign at a time."""

    def __init__(self) -> None:
        self._kinds: dict[str, OrderedDict] = {}
        self.hits = 0
        self.misses = 0

    def get(self, kind: str, key: tuple, build: Callable[[], Any], *, keep: int | None = None) -> Any:
        """The value cached under ``(kind, key)``, built by ``build()`` on a miss."""
        store = self._kinds.setdefault(kind, OrderedDict())
        if key in store:
            self.hits += 1
            store.move_to_end(key)
            return store[key]
        self.misses += 1
        value = build()
        store[key] = value
        while keep is not None and len(store) > keep:
            store.popitem(last=False)
        return value

    def clear(self) -> None:
        self._kinds.clear()

    def __len__(self) -> int:
        return sum(len(s) for s in self._kinds.values())


@dataclass(frozen=True, kw_only=True)
class RunContext:
    """What one run of claims may use (see the module docstring)."""

    budget: Budget
    engine: str | None = None
    executor: Any = None
    caches: Caches = field(default_factory=Caches, compare=False, repr=False)
    progress: Callable[..., None] | None = field(default=None, compare=False, repr=False)
    claim_id: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.budget, Budget):
            raise TypeError(f"RunContext.budget must be a Budget, got {type(self.budget).__name__}")
        if self.engine is not None:
            check_engine("engine", self.engine)

    @classmethod
    def for_profile(cls, profile: str | None = None, **kw) -> RunContext:
        """A fresh context for the named profile (default ``standard``)."""
        return cls(budget=get_budget(profile), **kw)

    def for_claim(self, claim_id: str) -> RunContext:
        """This context for one claim's check: its id, the same budget, engine, executor and caches."""
        return replace(self, claim_id=claim_id)

    def cached(self, kind: str, parts: tuple, build: Callable[[], Any], *, keep: int | None = None) -> Any:
        """``build()`` memoised in this run under ``kind`` and the value of ``parts`` (see :func:`value_key`);
        built afresh, uncached, when a part cannot be keyed by value."""
        try:
            key = value_key(*parts)
        except TypeError:
            return build()
        return self.caches.get(kind, key, build, keep=keep)

    def worker_args(self) -> tuple:
        """``(budget, engine)``: what a worker process needs to rebuild this context (no executor, caches
        of its own); the engine is the one in force here when this context leaves it to the enclosing
        block (a worker does not inherit the block)."""
        return (self.budget, self.engine if self.engine is not None else current_preference())

    @contextlib.contextmanager
    def simulating(self):
        """The block in which this context's checks run: its preferred engine in force."""
        with preferred_engine(self.engine):
            yield self


def as_context(run: RunContext | Budget | str | None) -> RunContext:
    """``run`` as a context: a context as it is; a budget or a profile name (None: ``standard``) in a fresh
    context of its own (no cache shared with any other call)."""
    if isinstance(run, RunContext):
        return run
    if isinstance(run, Budget):
        return RunContext(budget=run)
    return RunContext.for_profile(run)
