"""The sympy derivation checks of :mod:`usv_verify.analyses.symbolic` as registry claims."""

from __future__ import annotations

from dataclasses import replace

import sympy as sp

from usv_verify.analyses import symbolic
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .registry import Method, claim
from .witness import WitnessShape

_SPECS = [
    # (claim id, check function name, source, statement, expected, ledger)
    ("sym.eq27-28", "eq27_to_eq28", "eq. 27-28", "eq. 27 differentiates exactly to eq. 28 (barrier angle 2k^2)",
     Verdict.PROVED, ("I-11",)),
    ("sym.eq27-28.printed-2k", "eq27_to_eq28_printed", "eq. 36, 38-40 (printed)",
     "eq. 28 holds with the printed barrier angle pi z^2/(2k)", Verdict.FALSIFIED, ("I-11",)),
    ("sym.eq31-30-32", "eq31_in_eq30_gives_eq32", "eq. 30-32", "eq. 31 substituted in eq. 30 gives exactly eq. 32",
     Verdict.PROVED, ("I-11", "I-13")),
    ("sym.eq31-30-32.printed-2k", "eq31_in_eq30_gives_eq32_printed", "eq. 31-32 (printed 2k)",
     "eq. 32 follows with the printed angle 2k in the virtual control", Verdict.FALSIFIED, ("I-11",)),
    ("sym.eq26-ev", "eq26_ev", "eq. 26", "e_V = (2/pi) psi_V arctan(z_V) inverts z_V = tan(pi e_V/(2 psi_V))",
     Verdict.PROVED, ("I-10",)),
    ("sym.eq26-ev.printed-z-over-pi", "eq26_ev_printed", "eq. 26 (printed)",
     "the printed e_V = (z/pi) psi_V arctan(z_V) inverts the transformation", Verdict.FALSIFIED, ("I-10",)),
    ("sym.remark7-limits", "remark7_limits", "Remark 7", "the terms with z in a denominator tend to 0 as z -> 0",
     Verdict.PROVED, ("I-14",)),
    ("sym.remark7-ev-limit.printed-no-square", "remark7_ev_limit_printed", "before eq. 38 (printed)",
     "lim_{z->0} e_V/(2 v_V z_V) = 0 as printed", Verdict.FALSIFIED, ("I-16",)),
    ("sym.v-positive", "v_positive_condition", "eq. 28 (v)", "v > 0 for all |z| < k when k^2 < pi",
     Verdict.PROVED, ("I-12",)),
    ("sym.v-positive.k2-gt-pi", "v_positive_beyond", "eq. 28 (v)",
     "v > 0 inside the barrier for every k > 0 (k^2 < pi is only sufficient)", Verdict.PROVED, ("I-12",)),
]


def run_symbolic(func_name: str, claim_id: str | None = None) -> CheckResult:
    """The derivation check ``func_name`` of :mod:`usv_verify.analyses.symbolic`; a witness carries its claim id
    (``claim_id``: the id to report under, default the check's own)."""
    result = getattr(symbolic, func_name)()
    if claim_id is not None:
        result = replace(result, claim_id=claim_id)
    if result.witness is not None:
        result = replace(result, witness={"claim_id": result.claim_id, **result.witness})
    return result


def _make(func_name: str):
    def check(ctx):
        return run_symbolic(func_name, ctx.claim_id)
    return check


def _evaluate(text: str, point: dict) -> sp.Expr:
    """``text`` (an expression this suite printed, recomputed, never the witness file's) at ``point``,
    to 50 significant digits (the point's floats taken exactly as rationals)."""
    expr = sp.sympify(text)
    subs = {sp.Symbol(k): sp.Rational(float(v)) for k, v in point.items()}
    return sp.N(expr.subs(subs), 50)


def replay_for(func_name: str, claim_id: str | None = None):
    """``replay(witness)`` of a printed-equation claim: recompute the derivation, require the witness's
    residual (or limit) to be the recomputed one, and evaluate it at the witness's point to 50 digits:
    falsified when it is not 0 there (``sym.remark7-ev-limit...``: when the recomputed limit is not 0)."""
    def replay(witness: dict) -> CheckResult:
        cid = claim_id or witness["claim_id"]
        again = run_symbolic(func_name, cid)
        if again.verdict is not Verdict.FALSIFIED or again.witness is None:
            return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                               summary=f"replayed: the derivation now gives {again.verdict.value}: {again.summary}",
                               evidence={"n_cases": 1})
        key = "residual" if "residual" in again.witness else "limit"
        if again.witness.get(key) != witness.get(key):
            return CheckResult(claim_id=cid, verdict=Verdict.INCONCLUSIVE, strength=Strength.NUMERICAL,
                               summary=f"replayed: the recomputed {key} differs from the witness's", evidence={})
        value = _evaluate(again.witness[key], witness.get("point", {}))
        if value.is_number and value != 0 and abs(value) > sp.Float("1e-40", 50):
            return CheckResult(claim_id=cid, verdict=Verdict.FALSIFIED, strength=Strength.NUMERICAL, witness=witness,
                               summary=f"replayed: the recomputed {key} is {sp.N(value, 12)} at the witness's "
                                       f"point {witness.get('point')} (50-digit evaluation), not 0")
        return CheckResult(claim_id=cid, verdict=Verdict.NOT_REFUTED, strength=Strength.NUMERICAL,
                           summary=f"replayed: the {key} is {value} at the witness's point", evidence={"n_cases": 1})
    return replay


#: what a symbolic witness holds: the residual (or limit) of a printed equation and where it is not 0
SYMBOLIC_SHAPE = WitnessShape.of({"claim_id"}, {"residual", "point", "residual_value", "lhs_value", "rhs_value",
                                               "limit", "limit_value", "message", "replay"})

for _id, _fn, _src, _stmt, _exp, _rd in _SPECS:
    claim(id=_id, source=_src, statement=_stmt, method=Method.SYMBOLIC, expected=_exp, reading=_rd, group="controller",
          tags=("study:derivation",),
          replay=replay_for(_fn), witness_shape=SYMBOLIC_SHAPE)(_make(_fn))
