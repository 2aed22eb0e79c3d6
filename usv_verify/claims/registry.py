"""The claims registry: one entry per claim of the paper, the single source of truth.

A :class:`Claim` names where the claim comes from in the paper, what it states,
the reading adopted (ids of ``docs/interpretations.md``), how it is checked,
whether the CI gate checks it and with which expected verdict, and the
function that checks it. The property tests, ``usv-verify claims``, the report
and the gate all read this registry.

Check modules register their claims with :func:`claim`, or with :func:`defer` a function that builds
claims from data (the shipped scenario files): importing :mod:`usv_verify.claims` imports every module
and reads no file; the deferred builders run, in registration order, the first time the registry is read.

Each check is ``check(ctx) -> CheckResult`` with ``ctx`` a :class:`usv_verify.claims.context.RunContext`
carrying the claim's own id (``ctx.claim_id``), the budget, the engine, the executor and the run's caches.

**Tags** (:data:`TAG_KEYS`) are how everything else recognises a claim -- profiles, scheduling, the
report, the scenario-file builders -- never by parsing its id. A tag is ``key:value``:

* ``family:<name>`` -- the claim family (one per claim; a claim without one is its own family): the
  registered ``thm3.invariance/P_a1`` and a file's ``thm3.invariance/mine`` are both ``thm3.invariance``;
* ``group:<key>`` -- the report section (one per registered claim, :data:`GROUPS`; a plugin adds its own
  with :func:`register_group`, :mod:`usv_verify.claims.plugins`);
* ``set:<name>``, ``reading:<name>`` -- the constraint set or scenario and the reading it is about;
* ``study:<name>`` -- the kind of study (``invariance``, ``robustness``, ``handover``, ``requirement``);
* ``cost:<level>`` -- :data:`COSTS`; the quick profile skips ``cost:expensive``;
* ``share:<key>`` -- claims with the same key share one run's cached computation, so they are
  scheduled in one process (``share:campaign/P_a1``, ``share:fig5``, ``share:margins``).
"""

from __future__ import annotations

import enum
import re
import time
import traceback
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from typing import Callable

from usv_verify.errors import InvalidParameter, UnknownName
from usv_verify.profiles import Budget, get_budget
from usv_verify.verdicts import CheckResult, Strength, Verdict

from .context import RunContext, as_context

__all__ = ["Method", "Claim", "claim", "defer", "REGISTRY", "get_claim", "claim_ids", "run_claim", "run_claims",
           "execute", "default_strength", "with_strength", "TAG_KEYS", "GROUPS", "COSTS", "register_group",
           "DuplicateClaim"]

#: the keys a tag may have (``key:value``; see the module docstring)
TAG_KEYS = ("family", "group", "set", "reading", "study", "cost", "share")
#: the report sections (``group:`` tags), in page order, with their titles
GROUPS: dict[str, str] = {
    "definitions": "Definitions: the envelope and the error transformation (Def. 1-2, eq. 7-16)",
    "plant": "Plant (eq. 1-6)",
    "controller": "Controller (eq. 21-37, Proposition 1, Remark 7)",
    "theorem1": "Theorem 1: autonomy mode",
    "fig5-6": "Fig. 5-6: tracking error of FTPPC, PPC and no PPC",
    "sets": "Sets and Lemma 1 (Assumption 1, Remark 4)",
    "theorem3": "Theorem 3: shared control (invariance, transparency, switching)",
    "margins": "Margins of the linearized loop",
    "requirements": "User requirements",
}
#: a group key: a lowercase letter, then up to 31 lowercase letters, digits, ``-`` or ``_``
_GROUP_KEY = re.compile(r"[a-z][a-z0-9_-]{0,31}")
#: keys no plugin may take: the report's section for claims without a known group
_RESERVED_GROUPS = ("other",)
#: ``cost:`` levels and their relative weights for load balancing (measured in the quick profile);
#: ``expensive`` claims cost seconds even on the compiled engine, and the quick profile skips them
COSTS: dict[str, float] = {"light": 0.3, "medium": 5.0, "heavy": 10.0, "expensive": 8.0}


class Method(str, enum.Enum):
    SYMBOLIC = "symbolic"
    CERTIFICATE = "certificate"  # exact enumeration or convex (LP/MILP) certificate
    PROPERTY = "property-based"  # Hypothesis
    SIMULATION = "simulation-sweep"
    LINEARIZATION = "linearization"


@dataclass(frozen=True, kw_only=True)
class Claim:
    """One claim and its check.

    ``expected`` is the verdict this implementation is known to produce (a
    finding against the paper is expected ``falsified``); the property tests
    assert it, and the gate compares gated claims against it.
    ``replay(witness)`` re-runs a falsifying witness and returns a result.
    ``validate(witness)`` (optional) checks a witness's premise and domain
    before a replay: it receives the ``witness`` dict (after the generic checks
    of :func:`usv_verify.claims.witness.validate_witness`) and raises
    :class:`usv_verify.errors.WitnessError` ``(field, rule)`` for the first
    field that breaks a rule; it returns nothing. The helpers of
    :mod:`usv_verify.claims.witness` (``require``, ``number``, ``vector``,
    ``in_range``) build such hooks in a few lines. ``context`` pins the
    ``scenario``/``variant`` its witnesses must carry, ``witness_shape`` (a
    :class:`usv_verify.claims.witness.WitnessShape`) their fields. ``tags`` are ``key:value`` strings
    (:data:`TAG_KEYS`; see the module docstring).
    """

    id: str
    source: str
    statement: str
    method: Method
    check: Callable[[RunContext], CheckResult]
    expected: Verdict
    reading: tuple[str, ...] = ()
    gated: bool = False
    replay: Callable[[dict], CheckResult] | None = None
    tags: tuple[str, ...] = ()
    validate: Callable[[dict], None] | None = None
    context: dict | None = None
    witness_shape: object | None = None
    #: ``certify(witness) -> dict``: the witness's trajectory under validated numerics (``usv-verify
    #: certify``; the invariance claims), None where it does not apply
    certify: Callable[[dict], dict] | None = None

    def __post_init__(self) -> None:
        tags = tuple(self.tags)
        object.__setattr__(self, "tags", tags)
        where = f"claim[{self.id!r}]"  # the parameter's name: claim['thm3.invariance/P_a1'].tags
        for t in tags:
            key, sep, value = t.partition(":")
            if not sep or key not in TAG_KEYS or not value:
                raise InvalidParameter(f"{where}.tags", t, f"must be 'key:value' with key one of {list(TAG_KEYS)}")
        for key in ("family", "group", "cost"):
            if len(self.tag_values(key)) > 1:
                raise InvalidParameter(f"{where}.tags", tags, f"more than one {key}: tag; at most one is allowed")
        if self.group is not None and self.group not in GROUPS:
            raise InvalidParameter(f"{where}.group", self.group, f"must be one of {list(GROUPS)} (a new report "
                                   "section is added first with register_group(key, title))")
        if self.tag("cost") is not None and self.tag("cost") not in COSTS:
            raise InvalidParameter(f"{where}.cost", self.tag("cost"), f"must be one of {list(COSTS)}")

    def checked(self, run: RunContext | Budget | str | None = None) -> CheckResult:
        """The raw result of this claim's check in the context ``run`` (a budget or profile name: a fresh
        context): no profile skip, no strength filled in, exceptions propagate (tests and tools; the CLI
        and the report use :func:`execute`)."""
        ctx = as_context(run).for_claim(self.id)
        with ctx.simulating():
            return self.check(ctx)

    def tag_values(self, key: str) -> list[str]:
        """The values of this claim's ``key:`` tags, in order."""
        return [t.partition(":")[2] for t in self.tags if t.partition(":")[0] == key]

    def tag(self, key: str) -> str | None:
        """The value of this claim's ``key:`` tag (the first), None without one."""
        vals = self.tag_values(key)
        return vals[0] if vals else None

    def has(self, tag: str) -> bool:
        return tag in self.tags

    @property
    def family(self) -> str:
        """The claim's family (``family:`` tag); a claim without one is a family of its own."""
        return self.tag("family") or self.id

    @property
    def group(self) -> str | None:
        return self.tag("group")

    @property
    def weight(self) -> float:
        """Relative cost for load balancing (:data:`COSTS` of its ``cost:`` tag; light without one)."""
        return COSTS[self.tag("cost") or "light"]

    def to_json(self) -> dict:
        return {
            "id": self.id,
            "source": self.source,
            "statement": self.statement,
            "reading": list(self.reading),
            "method": self.method.value,
            "gated": self.gated,
            "expected": self.expected.value,
        }


def register_group(key: str, title: str) -> str:
    """Add the report section ``key`` (a ``group:`` value claims may then use) titled ``title``, after the
    built-in ones; returns ``key``. Registering a key again with the same title does nothing.

    ``key`` is a short identifier (a lowercase letter, then up to 31 lowercase letters, digits, ``-``
    or ``_``; not ``other``, the report's section for claims of no known group); ``title`` one line of
    at most 120 characters. A key that exists with a different title is refused
    (:class:`~usv_verify.errors.InvalidParameter`), so that no plugin renames a built-in section.
    """
    if not isinstance(key, str) or not _GROUP_KEY.fullmatch(key) or key in _RESERVED_GROUPS:
        raise InvalidParameter("register_group(key)", key, "must be a short identifier: a lowercase letter, then "
                               "up to 31 lowercase letters, digits, '-' or '_' (not 'other')")
    if not isinstance(title, str) or not title.strip() or len(title) > 120 or "\n" in title or "\r" in title:
        raise InvalidParameter("register_group(title)", title, "must be one line of 1 to 120 characters")
    known = GROUPS.get(key)
    if known is not None and known != title:
        raise InvalidParameter("register_group(key)", key, f"is already the report section {known!r}; use that "
                               "title or another key")
    GROUPS[key] = title  # in place: the report reads this dict (usv_verify.output.report.CLAIM_GROUPS)
    return key


class DuplicateClaim(ValueError):
    """A claim id registered twice (``claim_id``: the id)."""

    def __init__(self, claim_id: str) -> None:
        self.claim_id = claim_id
        super().__init__(f"claim id {claim_id!r} registered twice")

    def __reduce__(self):  # from a worker process to its parent
        return (type(self), (self.claim_id,))


class _Registry(Mapping):
    """The registered claims by id, in registration order. Entries are claims or deferred builders
    (:func:`defer`); the builders run, in place and once, when the registry is first read."""

    def __init__(self) -> None:
        self._entries: list = []
        self._claims: dict[str, Claim] = {}
        self._pending = 0

    def add(self, c: Claim) -> None:
        if c.id in self._claims:  # deferred claims are checked when they are built (:meth:`_data`)
            raise DuplicateClaim(c.id)
        self._entries.append(c)
        self._claims[c.id] = c

    def defer(self, build: Callable[[], list[Claim]]) -> None:
        self._entries.append(build)
        self._pending += 1

    def _data(self) -> dict[str, Claim]:
        if self._pending:  # state is replaced only when every builder succeeded: a failure repeats, loudly
            out: dict[str, Claim] = {}
            for e in self._entries:
                for c in (e() if callable(e) and not isinstance(e, Claim) else [e]):
                    if c.id in out:
                        raise DuplicateClaim(c.id)
                    out[c.id] = c
            self._entries, self._claims, self._pending = list(out.values()), out, 0
        return self._claims

    def __getitem__(self, claim_id: str) -> Claim:
        return self._data()[claim_id]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data())

    def __len__(self) -> int:
        return len(self._data())

    def __contains__(self, claim_id: object) -> bool:
        return claim_id in self._data()


REGISTRY = _Registry()


def _tags(tags, family: str | None, group: str | None, cost: str | None) -> tuple[str, ...]:
    out = list(tags)
    for key, value in (("family", family), ("group", group), ("cost", cost)):
        if value is not None:
            out.append(f"{key}:{value}")
    return tuple(dict.fromkeys(out))


def claim(*, id: str, source: str, statement: str, method: Method, expected: Verdict | str, group: str,
          family: str | None = None, cost: str | None = None, reading: tuple[str, ...] = (), gated: bool = False,
          replay=None, tags: tuple[str, ...] = (), validate=None, context: dict | None = None, witness_shape=None,
          certify=None):
    """Decorator registering ``check(ctx) -> CheckResult`` as the check of a claim: ``group`` its report
    section, ``family`` (default: the id itself) and ``cost`` (default light) become its tags."""

    def register(check):
        REGISTRY.add(Claim(id=id, source=source, statement=statement, method=Method(method),
                           check=check, expected=Verdict(expected), reading=tuple(reading),
                           gated=gated, replay=replay, tags=_tags(tags, family or id, group, cost),
                           validate=validate, context=context, witness_shape=witness_shape, certify=certify))
        return check

    return register


def defer(build: Callable[[], list[Claim]]) -> Callable[[], list[Claim]]:
    """Register ``build() -> [Claim, ...]``, run when the registry is first read (not at import): for
    claims built from data files. Its claims take its place in the registry's order."""
    REGISTRY.defer(build)
    return build


def claim_ids() -> list[str]:
    return list(REGISTRY)


def get_claim(claim_id: str) -> Claim:
    try:
        return REGISTRY[claim_id]
    except KeyError as err:
        raise UnknownName("claim", claim_id, claim_ids()) from err


@dataclass(frozen=True)
class ClaimRun:
    """A claim together with its result and the wall time the check took."""

    claim: Claim
    result: CheckResult
    seconds: float

    @property
    def matches_expected(self) -> bool:
        return self.result.verdict is self.claim.expected

    def to_json(self) -> dict:
        doc = self.claim.to_json()
        r = self.result.to_json()
        doc.update(verdict=r["verdict"], strength=r["strength"], summary=r["summary"], evidence=r["evidence"],
                   witness=r["witness"], seconds=round(self.seconds, 3))
        return doc


#: strength of a result whose check left it unset, by method and verdict (see :func:`default_strength`)
_SAMPLED_METHODS = (Method.PROPERTY, Method.SIMULATION)


def default_strength(method: Method, verdict: Verdict) -> Strength:
    """The strength a result of ``method`` gets when its check did not state one.

    Only a ``proved`` symbolic identity is rigorous by default; a certificate is
    rigorous only when its check re-verified it exactly and said so (otherwise
    ``numerical``); property tests and simulation sweeps are ``sampled``;
    linearizations ``numerical``.
    """
    if method is Method.SYMBOLIC:
        return Strength.RIGOROUS if verdict is Verdict.PROVED else Strength.NUMERICAL
    if method in _SAMPLED_METHODS:
        return Strength.SAMPLED
    if method in (Method.CERTIFICATE, Method.LINEARIZATION):
        return Strength.NUMERICAL
    raise ValueError(f"internal: no default strength for method {method!r}")


def with_strength(c: Claim, result: CheckResult) -> CheckResult:
    """``result`` with its strength filled in from ``c.method`` where the check left it ``None``.

    A ``proved`` that is not rigorous never survives: it becomes ``not-refuted``
    (numerical) and the summary says why. A sampled ``not-refuted`` whose check
    did not state its distribution gets one derived from ``evidence["domain"]``,
    marked ``distribution_stated: False``.
    """
    if result.strength is not None:
        return result
    s = default_strength(c.method, result.verdict)
    if result.verdict is Verdict.PROVED and s is not Strength.RIGOROUS:
        return replace(result, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                       summary=f"{result.summary} [downgraded from proved: a {c.method.value} result not "
                               "re-verified exactly is numerical evidence, not a proof]",
                       evidence={**result.evidence, "downgraded_from": "proved"})
    if result.verdict is Verdict.NOT_REFUTED and s is Strength.SAMPLED and "distribution" not in result.evidence:
        domain = result.evidence.get("domain")
        dist = (f"not stated by the check; the sampled domain is: {domain}" if domain
                else "not stated by the check")
        return replace(result, strength=s,
                       evidence={**result.evidence, "distribution": dist, "distribution_stated": False})
    return replace(result, strength=s)


def run_claim(claim_id: str, run: RunContext | Budget | str | None = None) -> ClaimRun:
    """Run one registered claim's check; a check that raises gives verdict ``error``, never a crash.
    ``run``: a :class:`RunContext` (shared caches), or a budget or profile name (a fresh context)."""
    return execute(get_claim(claim_id), run)


def execute(c: Claim, run: RunContext | Budget | str | None = None) -> ClaimRun:
    """Run ``c``'s check (registered or not) with the context ``run`` (see :func:`run_claim`) given the
    claim's id; exceptions become verdict ``error``."""
    ctx = as_context(run)
    b = ctx.budget
    t0 = time.perf_counter()
    if b.skips(c.tags, c.gated):
        return ClaimRun(c, with_strength(c, CheckResult(
            claim_id=c.id, verdict=Verdict.INCONCLUSIVE,
            summary=f"not run in the {b.name} profile (an expensive sweep); run with --profile standard",
            evidence={"skipped_by_profile": b.name})), 0.0)
    try:
        result = c.checked(ctx)
        if not isinstance(result, CheckResult) or result.claim_id != c.id:
            raise TypeError(f"check of {c.id!r} returned {result!r}, not its CheckResult")
        result = with_strength(c, result)
    except Exception as err:  # the check itself failed: that is verdict error, with the cause
        result = CheckResult(
            claim_id=c.id, verdict=Verdict.ERROR,
            summary=f"the check itself failed: {type(err).__name__}: {err}",
            evidence={"traceback": traceback.format_exc(limit=6)},
            strength=default_strength(c.method, Verdict.ERROR),
        )
    return ClaimRun(c, result, time.perf_counter() - t0)


def run_claims(ids: list | None = None, run: RunContext | Budget | str | None = None,
               progress: Callable[..., None] | None = None) -> list[ClaimRun]:
    """Run claims given by id or as :class:`Claim` objects (all registered ones for ``None``), in order, in
    one context (``run`` as in :func:`run_claim`; a budget or name makes one context for all of them).

    ``progress(k, n, claim_id, run)`` (default: the context's ``progress``) is called after each claim
    with the number done so far and its run.
    """
    ctx = as_context(run)
    sink = progress if progress is not None else ctx.progress
    items = [get_claim(i) if isinstance(i, str) else i for i in (claim_ids() if ids is None else ids)]
    runs = []
    for k, c in enumerate(items):
        runs.append(execute(c, ctx))
        if sink is not None:
            sink(k + 1, len(items), c.id, runs[-1])
    return runs
