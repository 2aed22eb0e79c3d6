"""The sympy derivation checks of :mod:`usv_verify.analyses.symbolic` as registry claims."""

from __future__ import annotations

from usv_verify.analyses import symbolic
from usv_verify.verdicts import Verdict
from .registry import Method, claim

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


def _make(func_name: str):
    def check(budget):
        return getattr(symbolic, func_name)()
    return check


for _id, _fn, _src, _stmt, _exp, _rd in _SPECS:
    claim(id=_id, source=_src, statement=_stmt, method=Method.SYMBOLIC, expected=_exp, reading=_rd)(_make(_fn))
