"""Run a Hypothesis property programmatically and turn its outcome into a verdict.

The same strategy and predicate serve ``usv-verify claims`` (through
:func:`property_check`) and the pytest property suite in ``properties/`` (which
asserts the registry's expected verdict). A predicate raises
:class:`PropertyFailed` with a message when the claim is broken for its input;
any other exception means the check itself failed (verdict ``error``).
Hypothesis replays the shrunk failing example last, so the input recorded at
the last failure is the minimal witness.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np
from hypothesis import example, given, seed as hyp_seed
from hypothesis import strategies as st
from hypothesis.errors import HypothesisException

from usv_verify.profiles import Budget
from usv_verify.verdicts import CheckResult, Verdict

__all__ = ["PropertyFailed", "property_check", "jsonable", "predicate_replay"]


class PropertyFailed(AssertionError):
    """The claim does not hold for this input (carries a human-readable reason)."""


def jsonable(x: Any) -> Any:
    """A JSON-serialisable copy of ``x`` (numpy arrays and scalars to lists and floats)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if np.isfinite(f) else repr(f)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (complex, np.complexfloating)):
        return [jsonable(float(x.real)), jsonable(float(x.imag))]
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if hasattr(x, "value") and isinstance(getattr(x, "value"), str):
        return x.value
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        doc = {f.name: jsonable(getattr(x, f.name)) for f in dataclasses.fields(x) if f.init}
        return {"__type__": type(x).__name__, **doc}
    return x


def property_check(
    claim_id: str,
    strategy: st.SearchStrategy,
    predicate: Callable[[Any], None],
    budget: Budget,
    *,
    domain: str,
    simulation: bool = False,
    examples: tuple = (),
    evidence: Callable[[], dict] | None = None,
    summary_ok: str | None = None,
    **settings_overrides,
) -> CheckResult:
    """Run ``predicate`` over ``strategy`` under ``budget`` and return the verdict.

    ``examples`` are pinned inputs (earlier counterexamples) run first.
    ``domain`` describes what was sampled (for the ``not-refuted`` evidence).
    ``evidence()`` adds numbers gathered by the predicate (e.g. the worst case seen).
    """
    calls = {"n": 0}
    failure: dict[str, Any] = {}
    base_seed = budget.seed + sum(map(ord, claim_id))

    def test(x):
        calls["n"] += 1
        try:
            predicate(x)
        except PropertyFailed as err:
            failure["input"], failure["message"] = x, str(err)
            raise

    fn = test
    for ex in reversed(examples):
        fn = example(ex)(fn)
    fn = given(strategy)(fn)
    fn = budget.hypothesis_settings(simulation=simulation, **settings_overrides)(fn)
    if not budget.derandomize:
        fn = hyp_seed(base_seed)(fn)
    extra = evidence() if evidence is not None else {}
    try:
        fn()
    except PropertyFailed:
        extra = evidence() if evidence is not None else {}
        return CheckResult(
            claim_id=claim_id, verdict=Verdict.FALSIFIED,
            summary=f"counterexample: {failure.get('message', '')}",
            evidence={"n_cases": calls["n"], "domain": domain, "profile": budget.name, **jsonable(extra)},
            witness={"claim_id": claim_id, "input": jsonable(failure.get("input")),
                     "message": failure.get("message"), "profile": budget.name,
                     "seed": None if budget.derandomize else base_seed,
                     "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}"},
        )
    except HypothesisException as err:
        return CheckResult(claim_id=claim_id, verdict=Verdict.ERROR,
                           summary=f"Hypothesis could not run the property: {type(err).__name__}: {err}",
                           evidence={"n_cases": calls["n"], "domain": domain})
    extra = evidence() if evidence is not None else {}
    n = calls["n"]
    if n == 0:
        return CheckResult(claim_id=claim_id, verdict=Verdict.INCONCLUSIVE,
                           summary="no case was generated", evidence={"n_cases": 0, "domain": domain})
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
        summary=summary_ok or f"no counterexample in {n} cases over {domain}",
        evidence={"n_cases": n, "domain": domain, "profile": budget.name, **jsonable(extra)},
    )


def predicate_replay(claim_id: str, predicate: Callable[[Any], None], decode: Callable[[Any], Any]):
    """``replay(witness)`` for a property claim: rebuild the input from the JSON witness with
    ``decode`` and run the predicate once."""

    def replay(witness: dict) -> CheckResult:
        x = decode(witness["input"])
        try:
            predicate(x)
        except PropertyFailed as err:
            return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED,
                               summary=f"replayed: {err}", witness=witness)
        return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
                           summary="replayed: the witness no longer fails", evidence={"n_cases": 1})

    return replay
