"""Claims about the FTPPC controller: Remark 7, v of eq. 28, and Proposition 1 (eq. 21-37).

The checks reach the implementation through module attributes at call time
(``_controller.barrier_terms``, ``_filter.filter_derivatives``,
``FtppcDesign.output``/``advance``), so they check what the simulator runs and
see a fault planted there.

Why one file (about 870 lines): these are the claims about one object, the FTPPC controller of eq. 21-37;
each claim sits beside its own Hypothesis strategy and replay, and all of them build their cases through
the same :func:`controller_cases` / :func:`_build_case`. A split by claim (Remark 7, v of eq. 28,
Proposition 1) is possible along those lines and is left open.
"""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
from hypothesis import strategies as st

from usv_verify.model import controller as _controller
from usv_verify.model import filter as _filter
from usv_verify.model.constraints import PA1
from usv_verify.model.controller import ControllerState, FtppcDesign, FtppcGains, FtppcOutput, TermForm, FilterInit
from usv_verify.model.filter import FilterParams
from usv_verify.model.human import Joystick
from usv_verify.model.performance import PAPER_ENVELOPE
from usv_verify.model.plant import earth_to_body
from usv_verify.model.reference import Reference
from usv_verify.verdicts import CheckResult, Strength, Verdict
from .registry import Method, claim
from .runner import PropertyFailed, jsonable, property_check, predicate_replay

_EPS = np.finfo(float).eps
#: one falsifying witness, not an ExceptionGroup (which property_check would report as verdict error)
_ONE_BUG = dict(report_multiple_bugs=False)
_TINY_SUB = 2.0**-1074  # the smallest subnormal, 5e-324
_TWO_OVER_PI = 2.0 / math.pi
FORMS = st.sampled_from(list(TermForm))


def _replay(claim_id: str, predicate, decode):
    return predicate_replay(claim_id, predicate, decode)


def _floats(lo, hi, n):
    return st.lists(st.floats(lo, hi, allow_nan=False, allow_infinity=False), min_size=n, max_size=n)


def _decode_dict(w: dict) -> dict:
    out = {}
    for key, val in w.items():
        if key == "form":
            out[key] = TermForm(val)
        elif isinstance(val, list):
            out[key] = np.asarray(val, dtype=float)
        else:
            out[key] = val
    return out


# == Remark 7: the controller's outputs are finite inside the barrier ==========================

PAPER_K = _controller.PAPER_GAINS.k_eta
PAPER_T = PAPER_ENVELOPE.settling_time


@st.composite
def controller_cases(draw) -> dict:
    """A state inside the barrier: z drawn with |z| < k at both levels, e = psi (2/pi) arctan(z)."""
    k_eta = draw(st.one_of(st.just(PAPER_K), st.floats(0.05, 3.0)))
    k_V = draw(st.one_of(st.just(PAPER_K), st.floats(0.05, 3.0)))
    u = st.floats(-1.0, 1.0, exclude_min=True, exclude_max=True)
    return dict(
        form=draw(FORMS), k_eta=k_eta, k_V=k_V,
        t=draw(st.one_of(st.just(0.0), st.just(PAPER_T), st.floats(0.0, 2.5 * PAPER_T))),
        psi0_eta=draw(st.one_of(st.just(PAPER_ENVELOPE.psi0), st.floats(1e-3, 10.0))),
        psi0_V=draw(st.one_of(st.just(PAPER_ENVELOPE.psi0), st.floats(1e-3, 10.0))),
        z_eta=np.asarray([k_eta * draw(u) for _ in range(3)]),
        z_V=np.asarray([k_V * draw(u) for _ in range(3)]),
        eta_d=np.asarray(draw(_floats(-10.0, 10.0, 2)) + draw(_floats(-math.pi, math.pi, 1))),
        eta_d_dot=np.asarray(draw(_floats(-1.0, 1.0, 3))),
        alpha_c=np.asarray(draw(_floats(-5.0, 5.0, 3))),
        kappa_hat=np.asarray(draw(_floats(0.0, 100.0, 3))),
        dMhat=np.asarray(draw(_floats(-0.5, 0.5, 9))),
    )


def _pinned_case(z: float, form: TermForm, *, below_k: bool = False, t: float = 0.0) -> dict:
    """Reference and filter state at 0, so that subnormal errors survive ``eta - eta_d``."""
    zz = np.full(3, PAPER_K * (1.0 - 1e-9) if below_k else z)
    return dict(form=form, k_eta=PAPER_K, k_V=PAPER_K, t=t, psi0_eta=PAPER_ENVELOPE.psi0,
                psi0_V=PAPER_ENVELOPE.psi0, z_eta=zz, z_V=zz.copy(), eta_d=np.zeros(3),
                eta_d_dot=np.zeros(3), alpha_c=np.zeros(3), kappa_hat=np.zeros(3), dMhat=np.zeros(9))


FINITE_EXAMPLES = tuple(
    _pinned_case(z, form, below_k=bk, t=t)
    for form in TermForm
    for z, bk, t in ((0.0, False, 0.0), (_TINY_SUB, False, 0.0), (-_TINY_SUB, False, 0.0),
                     (0.0, True, 0.0), (0.0, False, PAPER_T), (_TINY_SUB, False, PAPER_T))
)


@st.composite
def controller_cases_at(draw, design: FtppcDesign) -> dict:
    """:func:`controller_cases` for one design (a scenario file's): its k_eta, k_V, form and envelopes'
    psi0 (restart widths also drawn in [1e-3, 10]), t in [0, 2.5 T] of its envelope."""
    g = design.gains
    T = getattr(design.env_eta, "settling_time", PAPER_T)
    u = st.floats(-1.0, 1.0, exclude_min=True, exclude_max=True)
    return dict(
        form=g.form, k_eta=g.k_eta, k_V=g.k_V,
        t=draw(st.one_of(st.just(0.0), st.just(T), st.floats(0.0, 2.5 * T))),
        psi0_eta=draw(st.one_of(st.just(design.env_eta.psi0), st.floats(1e-3, 10.0))),
        psi0_V=draw(st.one_of(st.just(design.env_V.psi0), st.floats(1e-3, 10.0))),
        z_eta=np.asarray([g.k_eta * draw(u) for _ in range(3)]),
        z_V=np.asarray([g.k_V * draw(u) for _ in range(3)]),
        eta_d=np.asarray(draw(_floats(-10.0, 10.0, 2)) + draw(_floats(-math.pi, math.pi, 1))),
        eta_d_dot=np.asarray(draw(_floats(-1.0, 1.0, 3))),
        alpha_c=np.asarray(draw(_floats(-5.0, 5.0, 3))),
        kappa_hat=np.asarray(draw(_floats(0.0, 100.0, 3))),
        dMhat=np.asarray(draw(_floats(-0.5, 0.5, 9))),
    )


def _build_case(x: dict, base: FtppcDesign | None = None):
    """``(design, args for design.output)`` for one case (batch 1); ``base``: the design whose gains,
    envelopes, filter and model the case uses apart from its k_eta, k_V and form (default: the paper's
    gains with those)."""
    if base is None:
        design = FtppcDesign(gains=FtppcGains(k_eta=x["k_eta"], k_V=x["k_V"], form=x["form"]))
    else:
        design = replace(base, gains=replace(base.gains, k_eta=x["k_eta"], k_V=x["k_V"], form=TermForm(x["form"])))
    psi0_eta = np.full((1, 3), x["psi0_eta"])
    psi0_V = np.full((1, 3), x["psi0_V"])
    t = float(x["t"])
    psi_eta, _ = design.env_eta.value_rate(np.array([[t]]), psi0_eta)
    psi_V, _ = design.env_V.value_rate(np.array([[t]]), psi0_V)
    e_eta = psi_eta[0] * _TWO_OVER_PI * np.arctan(x["z_eta"])
    e_V = psi_V[0] * _TWO_OVER_PI * np.arctan(x["z_V"])
    eta_d = np.asarray(x["eta_d"], dtype=float)
    eta = eta_d + e_eta
    V = x["alpha_c"] + e_V
    Minv = design.model.Minv
    state = ControllerState(
        alpha_c=x["alpha_c"][None, :].copy(), kappa_hat=x["kappa_hat"][None, :].copy(),
        Mhat=(Minv + np.max(np.abs(Minv)) * x["dMhat"].reshape(3, 3))[None],
        t0=np.zeros(1), psi0_eta=psi0_eta, psi0_V=psi0_V,
    )
    return design, (t, eta[None], V[None], eta_d[None], x["eta_d_dot"][None], state)


def _finite_stats() -> dict:
    """The counters one rem7.finite check fills (a dict of its own per check: no module state)."""
    return dict(inside=0, rounded_outside=0, z_exactly_zero=0, min_nonzero_abs_z=math.inf,
                max_abs_z_over_k=0.0, max_abs_tau=0.0, forms=[])


def _finite(x: dict, base: FtppcDesign | None = None, stats: dict | None = None) -> None:
    design, args = _build_case(x, base)
    out = design.output(*args)
    g = design.gains
    z6 = np.concatenate([out.z_eta[0], out.z_V[0]])
    k6 = np.repeat([g.k_eta, g.k_V], 3)
    if not np.all(np.abs(z6) < k6):  # rounding of e -> z put the drawn state on the barrier: not inside
        if stats:
            stats["rounded_outside"] += 1
        return
    if stats:
        stats["inside"] += 1
        stats["z_exactly_zero"] += int(np.sum(z6 == 0.0))
        nz = np.abs(z6[z6 != 0.0])
        if nz.size:
            stats["min_nonzero_abs_z"] = min(stats["min_nonzero_abs_z"], float(nz.min()))
        stats["max_abs_z_over_k"] = max(stats["max_abs_z_over_k"], float(np.max(np.abs(z6) / k6)))
        if np.all(np.isfinite(out.tau)):
            stats["max_abs_tau"] = max(stats["max_abs_tau"], float(np.max(np.abs(out.tau))))
        if g.form.value not in stats["forms"]:
            stats["forms"].append(g.form.value)
    if not bool(out.valid[0]):
        raise PropertyFailed(f"inside the barrier (|z| = {np.abs(z6).tolist()} < k) but the output is marked "
                             f"invalid (form {g.form.value}, tau = {out.tau[0].tolist()})")
    for name in ("tau", "alpha", "alpha_c_dot", "kappa_dot", "Mhat_dot"):
        val = getattr(out, name)
        if not np.all(np.isfinite(val)):
            raise PropertyFailed(f"{name} not finite inside the barrier: z_eta = {out.z_eta[0].tolist()}, "
                                 f"z_V = {out.z_V[0].tolist()}, form {g.form.value}, {name} = "
                                 f"{np.asarray(val).ravel().tolist()}")


@claim(group="controller", id="rem7.finite", source="Remark 7",
       statement="the controller's outputs (tau, alpha_c_dot, kappa_dot, Mhat'_dot) are finite for every state "
                 "inside the barrier |z_eta|, |z_V| < k, including z = 0 exactly and subnormal z, with both "
                 "evaluations of the terms with z in a denominator (limit-stable and sigma-guard)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-13", "I-14", "I-15"),
       replay=_replay("rem7.finite", _finite, _decode_dict))
def check_finite(ctx):
    stats = _finite_stats()
    return property_check(
        ctx.claim_id, controller_cases(), lambda x: _finite(x, stats=stats), ctx.budget,
        domain="both TermForm values; k_eta, k_V = 0.3 or in [0.05, 3]; |z| < k drawn per DOF and "
               "e = psi (2/pi) arctan(z); t in [0, 2.5 T]; restart widths psi0 in [1e-3, 10]; "
               "|eta_d| <= 10, |eta_d_dot| <= 1, |alpha_c| <= 5, kappa in [0, 100], Mhat' = M^-1 + "
               "perturbation; pinned z = 0, +-5e-324, k (1 - 1e-9), at t = 0 and t = T; "
               "FtppcDesign.output, batch 1",
        examples=FINITE_EXAMPLES, evidence=lambda: dict(stats),
        **_ONE_BUG,
    )


# == Remark 7: the guarded terms vanish as z -> 0 ===============================================

_PINNED_SMALL_Z = (0.0, _TINY_SUB, -_TINY_SUB, 1e-310, -1e-200, 1e-155)


@st.composite
def small_z_cases_at(draw, design: FtppcDesign) -> dict:
    """:func:`small_z_cases` at one design's (k, l) pairs of both levels, its sigma and form."""
    g = design.gains
    form = g.form
    k, l = draw(st.sampled_from([(g.k_eta, g.l_eta), (g.k_V, g.l_V)]))
    sigma = g.sigma
    span = k * 1e-3 if form is TermForm.LIMIT_STABLE else 2.0 * sigma
    u = draw(_floats(-1.0, 1.0, 12))
    return dict(form=form, k=k, sigma=sigma, l=l, psi=draw(st.floats(1e-3, 10.0)),
                psi_dot=draw(st.one_of(st.just(0.0), st.floats(-10.0, -1e-3))),
                z=np.asarray([span * ui for ui in u]))


@st.composite
def small_z_cases(draw) -> dict:
    form = draw(FORMS)
    k = draw(st.one_of(st.just(PAPER_K), st.floats(0.05, 10.0)))
    sigma = draw(st.one_of(st.just(_controller.PAPER_GAINS.sigma), st.floats(1e-6, 0.1))) * min(k, 1.0)
    span = k * 1e-3 if form is TermForm.LIMIT_STABLE else 2.0 * sigma
    u = draw(_floats(-1.0, 1.0, 12))
    return dict(
        form=form, k=k, sigma=sigma,
        l=draw(st.one_of(st.just(_controller.PAPER_GAINS.l_eta), st.floats(0.1, 10.0))),
        psi=draw(st.floats(1e-3, 10.0)),
        psi_dot=draw(st.one_of(st.just(0.0), st.floats(-10.0, -1e-3))),
        z=np.asarray([span * ui for ui in u]),
    )


def _leading(x: dict) -> dict:
    """Leading Taylor terms at z = 0 (I-14): ``(coefficient, power of z)`` per guarded term."""
    k2, l, psi, psi_dot = x["k"] ** 2, x["l"], x["psi"], x["psi_dot"]
    return {"T1": (l * psi / k2, 1), "T2": (l * psi / k2, 3), "T3a": (psi_dot / math.pi, 1),
            "T4": (2.0 * psi * psi / math.pi**2, 1)}


def _guarded_terms(x: dict, z: np.ndarray, form: TermForm) -> dict:
    bt = _controller.barrier_terms(z, x["psi"], x["psi_dot"], x["k"], x["l"], form, x["sigma"])
    T4 = _controller._ev2_over_2vz(z, x["psi"], bt.v, form, x["sigma"])
    return {"T1": bt.T1, "T2": bt.T2, "T3a": bt.T3a, "T4": T4}


RTOL_TAYLOR = 1e-3


def _vanish(x: dict, stats: dict | None = None) -> None:
    form = x["form"]
    if form is TermForm.LIMIT_STABLE:
        z = np.concatenate([np.asarray(x["z"], dtype=float), _PINNED_SMALL_Z])
        terms = _guarded_terms(x, z, form)
        lead = _leading(x)
        for name, val in terms.items():
            c, n = lead[name]
            model = c * z**n
            atol = 1e3 * _TINY_SUB * (1.0 + abs(c) + x["l"] * x["psi"] + x["psi"] ** 2)
            err = np.abs(val - model)
            ok = np.isfinite(val) & (err <= RTOL_TAYLOR * np.abs(model) + atol)
            if stats:
                big = np.abs(model) > 1e3 * atol
                if big.any():
                    stats["max_rel_dev_from_leading_term"] = max(
                        stats["max_rel_dev_from_leading_term"], float(np.max(err[big] / np.abs(model[big]))))
            if not ok.all():
                i = int(np.argmin(ok))
                raise PropertyFailed(
                    f"limit-stable {name}(z = {z[i]!r}) = {val[i]!r}, not within {RTOL_TAYLOR:g} of its leading "
                    f"term {c!r} z^{n} = {model[i]!r} (k = {x['k']!r}, l = {x['l']!r}, psi = {x['psi']!r}, "
                    f"psi_dot = {x['psi_dot']!r})")
            if np.any(val[z == 0.0] != 0.0):
                raise PropertyFailed(f"limit-stable {name}(0) = {val[z == 0.0][0]!r} != 0")
    elif form is TermForm.SIGMA_GUARD:
        s = x["sigma"]
        z = np.concatenate([np.asarray(x["z"], dtype=float),
                            [0.0, _TINY_SUB, s, -s, np.nextafter(s, 0.0), -np.nextafter(s, 0.0)]])
        guard = _guarded_terms(x, z, form)
        plain = _guarded_terms(x, z, TermForm.LIMIT_STABLE)
        dead = np.abs(z) < s
        for name in guard:
            g, p = guard[name], plain[name]
            if np.any(g[dead] != 0.0):
                i = int(np.flatnonzero(dead & (g != 0.0))[0])
                raise PropertyFailed(f"sigma-guard {name}(z = {z[i]!r}) = {g[i]!r} != 0 inside |z| < sigma = {s!r}")
            live = ~dead
            if not np.allclose(g[live], p[live], rtol=1e-10, atol=1e3 * _TINY_SUB):
                i = int(np.flatnonzero(live & ~np.isclose(g, p, rtol=1e-10, atol=1e3 * _TINY_SUB))[0])
                raise PropertyFailed(f"sigma-guard {name}(z = {z[i]!r}) = {g[i]!r} differs from the unguarded "
                                     f"value {p[i]!r} for |z| >= sigma = {s!r}")
        if stats:
            stats["guard_dead_zone_points"] += int(dead.sum())
    else:
        raise PropertyFailed(f"unknown form {form!r}")


def _vanish_evidence(stats: dict) -> dict:
    g, env = _controller.PAPER_GAINS, PAPER_ENVELOPE
    return {
        **stats,
        "leading_terms": {"T1": "l psi z / k^2", "T2": "l psi z^3 / k^2", "T3a": "psi_dot z / pi",
                          "e_V^2/(2 v z)": "2 psi^2 z / pi^2"},
        "paper_T1_gain_at_t0": g.l_eta * env.initial_value / g.k_eta**2,
        "paper_T1_gain_after_T": g.l_eta * env.psi_inf / g.k_eta**2,
        "note": "T1 and T3a are linear in z: the sigma guard switches off linear feedback inside |z| < sigma "
                "(I-14); the limit-stable form has no dead zone",
    }


@claim(group="controller", id="rem7.guarded-terms-vanish", source="Remark 7",
       statement="the guarded terms T1, T2, T3a of eq. 31 and e_V^2/(2 v z) of eq. 36 tend to 0 as z -> 0: "
                 "limit-stable form within 0.1% of the leading Taylor terms (l psi z/k^2, l psi z^3/k^2, "
                 "psi_dot z/pi, 2 psi^2 z/pi^2), 0 at z = 0 and finite for subnormal z; sigma-guard form "
                 "exactly 0 for |z| < sigma and equal to the unguarded value for |z| >= sigma",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-14", "I-16"),
       replay=_replay("rem7.guarded-terms-vanish", _vanish, _decode_dict))
def check_vanish(ctx):
    stats = dict(max_rel_dev_from_leading_term=0.0, guard_dead_zone_points=0)
    return property_check(
        ctx.claim_id, small_z_cases(), lambda x: _vanish(x, stats), ctx.budget,
        domain="k = 0.3 or in [0.05, 10], l in [0.1, 10], psi in [1e-3, 10], psi_dot = 0 or in "
               "[-10, -1e-3]; limit-stable: 12 z in [-1e-3 k, 1e-3 k] plus 0, +-5e-324, 1e-310, "
               "-1e-200, 1e-155; sigma-guard: sigma in [1e-6, 0.1] min(k, 1), 12 z in [-2 sigma, 2 sigma] "
               "plus 0, 5e-324, +-sigma and the floats just inside +-sigma",
        evidence=lambda: _vanish_evidence(stats),
        **_ONE_BUG,
    )


# == Remark 7: "does not affect the control effect" (measured) =====================================

GUARD_SIGMAS = (1e-3, 1e-2, 5e-2, 1e-1)
GUARD_REL_TOL = 0.10
GUARD_T_FINAL = 12.0  # s; includes T = 9.18 s and the transient just after it (I-19)
_CHUNK = 512


def _paper_rows(scenarios=None) -> dict:
    """The fixed rows: the paper's four scenarios (or ``scenarios``, a name -> Scenario mapping)."""
    from usv_verify.scenarios.shipped import PAPER_SCENARIOS
    sc = list((PAPER_SCENARIOS if scenarios is None else scenarios).values())
    rows = {k: np.concatenate([getattr(s.reference, k) for s in sc]) for k in ("c0", "c1", "A", "w", "phase")}
    rows.update(eta0=np.stack([s.eta0 for s in sc]), V0=np.stack([s.V0 for s in sc]),
                names=[s.name for s in sc])
    return rows


def _remark6_margin(design: FtppcDesign, rows: dict) -> np.ndarray:
    """``max(|z_eta(0)|/k_eta, |z_V(0)|/k_V)`` per row at the autonomy's engagement (t = 0)."""
    ref = Reference(**{k: rows[k] for k in ("c0", "c1", "A", "w", "phase")})
    eta_d, eta_d_dot = ref.evaluate(0.0)
    B = eta_d.shape[0]
    state = design.engage(design.initial_state(B), np.ones(B, dtype=bool), 0.0, rows["eta0"], rows["V0"],
                          eta_d, eta_d_dot, restart_clock=False, init=FilterInit.ALPHA)
    out = design.output(0.0, rows["eta0"], rows["V0"], eta_d, eta_d_dot, state)
    g = design.gains
    with np.errstate(invalid="ignore"):
        m = np.maximum(np.abs(out.z_eta).max(axis=1) / g.k_eta, np.abs(out.z_V).max(axis=1) / g.k_V)
    return np.where(np.isfinite(m), m, np.inf)


def _random_rows(n: int, seed: int, design: FtppcDesign) -> dict:
    """``n`` random references (lines and curves) with initial states satisfying Remark 6 (|z(0)| <= 0.8 k)."""
    rng = np.random.default_rng(seed)
    got: dict[str, list] = {k: [] for k in ("c0", "c1", "A", "w", "phase", "eta0", "V0")}
    count, tries = 0, 0
    while count < n:
        tries += 1
        if tries > 50:
            raise RuntimeError(f"could not draw {n} initial states satisfying Remark 6 in 50 rounds")
        m = 2 * (n - count) + 8
        c0 = np.column_stack([rng.uniform(-2, 2, m), rng.uniform(-2, 2, m), rng.uniform(-1.2, 1.2, m)])
        speed, course = rng.uniform(0.0, 0.08, m), rng.uniform(-np.pi, np.pi, m)
        c1 = np.column_stack([speed * np.cos(course), speed * np.sin(course), np.zeros(m)])
        curved = rng.random(m) < 0.5
        A = np.column_stack([rng.uniform(0, 0.2, m) * curved, rng.uniform(0, 0.2, m) * curved,
                             rng.uniform(0, 0.3, m) * curved])
        w = rng.uniform(0.05, 0.3, (m, 3))
        phase = rng.uniform(0, 2 * np.pi, (m, 3))
        ref = Reference(c0=c0, c1=c1, A=A, w=w, phase=phase)
        eta_d, eta_d_dot = ref.evaluate(0.0)
        eta0 = eta_d + rng.uniform(-0.015, 0.015, (m, 3))
        V0 = earth_to_body(eta0[:, 2], eta_d_dot) + rng.uniform(-0.02, 0.02, (m, 3))
        cand = dict(c0=c0, c1=c1, A=A, w=w, phase=phase, eta0=eta0, V0=V0)
        ok = np.flatnonzero(_remark6_margin(design, cand) <= 0.8)[: n - count]
        for k in got:
            got[k].append(cand[k][ok])
        count += ok.size
    rows = {k: np.concatenate(v) for k, v in got.items()}
    rows["names"] = [f"random-{i}" for i in range(n)]
    return rows


def _cat_rows(a: dict, b: dict) -> dict:
    return {k: (a[k] + b[k] if k == "names" else np.concatenate([a[k], b[k]])) for k in a}


def _simulate_rows(design: FtppcDesign, rows: dict, t_final: float, scenario=None, dt: float | None = None,
                   control_every: int = 1):
    """``(max |e_eta| after T (R,), status values (R,))`` in autonomy mode, chunks of at most 512 rows;
    with a ``scenario`` (a file's) on its vessel, actuator limits and disturbance, at ``dt``/``control_every``."""
    from usv_verify.sim.simulator import Problem, SimOptions, simulate
    from usv_verify.scenarios.shipped import PAPER_SWITCH
    R = len(rows["names"])
    errs, status = np.empty(R), []
    for lo in range(0, R, _CHUNK):
        sl = slice(lo, min(R, lo + _CHUNK))
        problem = Problem(
            controller=design, polytope=PA1, switch=PAPER_SWITCH,
            reference=Reference(**{k: rows[k][sl] for k in ("c0", "c1", "A", "w", "phase")}),
            joystick=Joystick(kind="constant"), eta0=rows["eta0"][sl], V0=rows["V0"][sl],
            plant=design.model if scenario is None else scenario.plant, names=tuple(rows["names"][sl]),
            **({} if scenario is None else dict(actuator_limits=scenario.actuator_limits,
                                                disturbance=scenario.disturbance)),
        )
        opts = dict(keep_series=False) if dt is None else dict(dt=dt, control_every=control_every, keep_series=False)
        res = simulate(problem, "auto", SimOptions(t_final=t_final, **opts))
        errs[sl] = res.summary.max_abs_error_after_settling
        status.extend(s.value for s in res.status)
    return errs, np.asarray(status, dtype=object)


def _guard_designs(sigmas, base=None):
    base = _controller.PAPER_DESIGN if base is None else base
    ls = replace(base, gains=replace(base.gains, form=TermForm.LIMIT_STABLE))
    return ls, {s: replace(base, gains=replace(base.gains, form=TermForm.SIGMA_GUARD, sigma=s)) for s in sigmas}


def _guaranteed_bound(design: FtppcDesign) -> float:
    """``psi_T (2/pi) arctan(k_eta)``: the largest |e| the barrier allows after T (I-18)."""
    return float(design.env_eta.psi_inf * _TWO_OVER_PI * math.atan(design.gains.k_eta))


def _violations(e_ls, st_ls, e_g, st_g, bound):
    """``(bad, ratio)``: rows where the guarded run breaks the criterion; ``e_guard / e_limit-stable``.

    Rows whose limit-stable run does not end ``ok`` are not compared; a guarded run that does not end
    ``ok`` (e.g. ``barrier_breached``) is a violation with ratio ``inf``.
    """
    ok_ls, ok_g = st_ls == "ok", st_g == "ok"
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(ok_g, e_g / e_ls, np.inf)
    bad = ok_ls & (~ok_g | ~(np.abs(ratio - 1.0) <= GUARD_REL_TOL) | ~(e_g < bound))
    return bad, ratio


def _row_spec(rows: dict, i: int) -> dict:
    return {k: (rows[k][i] if k == "names" else rows[k][i].tolist()) for k in rows}


def _describe(sigma, name, e_ls, e_g, st_g, ratio) -> str:
    if st_g != "ok":
        return f"sigma = {sigma:g}, {name}: the guarded run ends {st_g} (limit-stable: max |e| after T {e_ls:.4g} m)"
    return (f"sigma = {sigma:g}, {name}: max |e| after T {e_g:.4g} m with the guard vs {e_ls:.4g} m "
            f"limit-stable (ratio {ratio:.3g})")


def _replay_guard_effect(witness: dict, scenario=None, claim_id: str = "rem7.guard-effect") -> CheckResult:
    """Re-simulate the witness row with the limit-stable form and the guard at the witness's sigma (at the
    witness's own step and controller period; ``scenario``: a file's design, vessel, limits, disturbance)."""
    inp = witness["input"]
    sigma, spec = float(inp["sigma"]), inp["row"]
    rows = {k: np.asarray([spec[k]], dtype=float) for k in ("c0", "c1", "A", "w", "phase", "eta0", "V0")}
    rows["names"] = [spec["names"]]
    ls, guards = _guard_designs((sigma,), None if scenario is None else scenario.controller)
    bound = _guaranteed_bound(ls)
    sim = dict(scenario=scenario, dt=inp.get("dt"), control_every=int(inp.get("control_every", 1)))
    e_ls, st_ls = _simulate_rows(ls, rows, float(inp["t_final"]), **sim)
    e_g, st_g = _simulate_rows(guards[sigma], rows, float(inp["t_final"]), **sim)
    bad, ratio = _violations(e_ls, st_ls, e_g, st_g, bound)
    msg = _describe(sigma, spec["names"], e_ls[0], e_g[0], st_g[0], ratio[0])
    if bad[0]:
        return CheckResult(claim_id=claim_id, verdict=Verdict.FALSIFIED, summary=f"replayed: {msg}",
                           witness=witness, strength=Strength.SAMPLED)
    return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED, strength=Strength.SAMPLED,
                       summary=f"replayed: the witness no longer fails: {msg}",
                       evidence={"n_cases": 1, "distribution": "the one replayed witness"})


def _opt(x):
    return float(x) if np.isfinite(x) else None


@claim(group="controller", cost="expensive", id="rem7.guard-effect", source="Remark 7 (\"does not affect the control effect\")",
       statement="setting the guarded terms to 0 for |z| < sigma does not affect the control effect: in autonomy "
                 "mode the max |e_eta| after T with the sigma guard is within 10% of the limit-stable form's and "
                 "below the guaranteed bound psi_T (2/pi) arctan(k) = 0.0037 m, for sigma in "
                 "{1e-3, 1e-2, 5e-2, 1e-1}",
       method=Method.SIMULATION, expected=Verdict.FALSIFIED, reading=("I-14", "I-18", "I-19"),
       replay=_replay_guard_effect)
def check_guard_effect(ctx):
    return guard_effect(ctx.budget, claim_id=ctx.claim_id)


def guard_effect(budget, scenario=None, claim_id: str = "rem7.guard-effect") -> CheckResult:
    """Remark 7's guard against the limit-stable form on the paper's four scenarios and random references;
    with a ``scenario`` (a file's): its design, vessel, limits and disturbance, its own case as the fixed
    row, its step, controller period and horizon."""
    ls, guards = _guard_designs(GUARD_SIGMAS, None if scenario is None else scenario.controller)
    n_random = budget.sim_batch * budget.sim_batches
    seed = budget.seed + sum(map(ord, "rem7.guard-effect"))
    fixed = _paper_rows(None if scenario is None else {scenario.name: scenario})
    n_fixed = len(fixed["names"])
    rows = _cat_rows(fixed, _random_rows(n_random, seed, ls))
    names = rows["names"]
    bound = _guaranteed_bound(ls)
    t_final = GUARD_T_FINAL if scenario is None else scenario.t_final
    sim = {} if scenario is None else dict(scenario=scenario, dt=scenario.dt, control_every=scenario.control_every)
    e_ls, st_ls = _simulate_rows(ls, rows, t_final, **sim)
    ok_ls = st_ls == "ok"
    paper = np.arange(len(names)) < n_fixed
    per_sigma, worst = {}, None
    for sigma, design in guards.items():
        e_g, st_g = _simulate_rows(design, rows, t_final, **sim)
        ok_g = st_g == "ok"
        bad, ratio = _violations(e_ls, st_ls, e_g, st_g, bound)
        both = ok_ls & ok_g
        per_sigma[f"{sigma:g}"] = {
            "max_err_guard_paper": _opt(np.max(e_g[paper & ok_g], initial=-np.inf)),
            "max_err_guard_random": _opt(np.max(e_g[~paper & ok_g], initial=-np.inf)),
            "ratio_min": _opt(np.min(ratio[both], initial=np.inf)),
            "ratio_max": _opt(np.max(ratio[both], initial=-np.inf)),
            "guard_runs_not_ok": {str(v): int(np.sum(ok_ls & (st_g == v))) for v in set(st_g[ok_ls]) if v != "ok"},
            "violations": int(bad.sum()),
            "violations_paper_scenarios": int((bad & paper).sum()),
            "paper": {names[i]: {"limit_stable": _opt(e_ls[i]), "guard": _opt(e_g[i]) if ok_g[i] else st_g[i],
                                 "ratio": _opt(ratio[i])} for i in range(n_fixed)},
        }
        # the witness: where the guard hurts most (a failed run first, then the largest ratio > 1);
        # where it only changes the error for the better, the largest deviation from 1
        for i in np.flatnonzero(bad):
            score = (0, 0.0) if not ok_g[i] else (1 if ratio[i] > 1 else 2, -abs(math.log(ratio[i])))
            if worst is None or score < worst[0]:
                worst = (score, sigma, i, e_g[i], st_g[i], ratio[i])
    holds = [k for k, v in per_sigma.items() if v["violations"] == 0]
    holds_paper = [k for k, v in per_sigma.items() if v["violations_paper_scenarios"] == 0]
    evidence = {
        "n_cases": int(ok_ls.sum()) * len(GUARD_SIGMAS),
        "domain": f"autonomy mode, {t_final:g} s, dt = {sim.get('dt', 0.0025):g} s; "
                  f"{'the 4 paper scenarios' if scenario is None else scenario.name} and {n_random} random "
                  "references (lines and curves, <= 0.08 m/s) with initial offsets <= 0.015 m / 0.015 rad and "
                  "|z(0)| <= 0.8 k at both levels (Remark 6); sigma in " + ", ".join(f"{s:g}" for s in GUARD_SIGMAS),
        "distribution": f"(scenario, sigma) pairs: {n_fixed} fixed scenario(s) and {n_random} references drawn "
                        f"i.i.d. by numpy (seed {seed}) from the ranges above, with initial offsets uniform in "
                        "them and Remark 6 enforced by redrawing; every scenario at each sigma; pairs whose "
                        "limit-stable run does not end ok are not counted",
        "profile": budget.name,
        "criterion": f"|e_guard / e_limit-stable - 1| <= {GUARD_REL_TOL:g} and e_guard < {bound:.6g} m, guarded run "
                     "ends ok (rows whose limit-stable run does not end ok are not compared)",
        "guaranteed_bound": bound,
        "limit_stable_runs_not_ok": int(np.sum(~ok_ls)),
        "limit_stable_max_err_paper": _opt(np.max(e_ls[paper & ok_ls], initial=-np.inf)),
        "limit_stable_max_err_random": _opt(np.max(e_ls[~paper & ok_ls], initial=-np.inf)),
        "criterion_holds_at_sigma": holds,
        "criterion_holds_at_sigma_paper_scenarios_only": holds_paper,
        "per_sigma": per_sigma,
    }
    if worst is None:
        return CheckResult(claim_id=claim_id, verdict=Verdict.NOT_REFUTED,
                           summary=f"guard within {GUARD_REL_TOL:.0%} of limit-stable at every tested sigma over "
                                   f"{int(ok_ls.sum())} runs", evidence=evidence, strength=Strength.SAMPLED)
    _, sigma, i, e_g, st_g, ratio = worst
    spec = _row_spec(rows, i)
    inp = {"sigma": sigma, "scenario": names[i], "row": spec, "t_final": t_final}
    if scenario is not None:
        inp.update(dt=scenario.dt, control_every=scenario.control_every)
    witness = {
        "claim_id": claim_id,
        "input": inp,
        "max_abs_error_after_T_limit_stable": float(e_ls[i]),
        "max_abs_error_after_T_guard": _opt(e_g) if st_g == "ok" else None,
        "guard_run_status": st_g,
        "ratio": _opt(ratio),
        "criterion": evidence["criterion"],
        "profile": budget.name,
        "replay": f"usv-verify replay WITNESS.json  # claim {claim_id}",
    }
    return CheckResult(
        claim_id=claim_id, verdict=Verdict.FALSIFIED,
        summary=_describe(sigma, names[i], e_ls[i], e_g, st_g, ratio)
        + f"; criterion holds at sigma in {{{', '.join(holds)}}} (paper scenarios alone: "
          f"{{{', '.join(holds_paper)}}})",
        evidence=evidence, witness=witness,
    )


# == after eq. 28: v > 0 inside the barrier ======================================================


@st.composite
def v_cases(draw) -> dict:
    k = st.one_of(st.just(PAPER_K), st.just(10.0), st.just(math.sqrt(math.pi)), st.floats(1e-6, 10.0))
    u = st.floats(-1.0, 1.0, exclude_min=True, exclude_max=True)
    k_eta, k_V = draw(k), draw(k)
    return dict(form=draw(FORMS), k_eta=k_eta, k_V=k_V,
                u=np.asarray([draw(u) for _ in range(6)]), psi=np.asarray(draw(_floats(1e-3, 10.0, 6))),
                psi_dot=np.asarray(draw(_floats(-10.0, 0.0, 6))))


@st.composite
def v_cases_at(draw, k_eta: float, k_V: float, form) -> dict:
    """:func:`v_cases` at one design's barrier constants and Remark 7 form (a scenario file's)."""
    u = st.floats(-1.0, 1.0, exclude_min=True, exclude_max=True)
    return dict(form=form, k_eta=float(k_eta), k_V=float(k_V),
                u=np.asarray([draw(u) for _ in range(6)]), psi=np.asarray(draw(_floats(1e-3, 10.0, 6))),
                psi_dot=np.asarray(draw(_floats(-10.0, 0.0, 6))))


def _v_positive(x: dict, stats: dict | None = None) -> None:
    k6 = np.repeat([x["k_eta"], x["k_V"]], 3)
    z6 = k6 * x["u"]
    bt = _controller.barrier_terms(z6, x["psi"], x["psi_dot"], k6, _controller.PAPER_GAINS.l_eta, x["form"],
                                   _controller.PAPER_GAINS.sigma)
    v = bt.v
    inside = np.abs(z6) < k6
    if stats and inside.any():
        i = int(np.argmin(np.where(inside, v, np.inf)))
        if v[i] < stats["min_v"]:
            stats.update(min_v=float(v[i]), at_k=float(k6[i]), at_z_over_k=float(x["u"][i]))
    if not np.all(np.isfinite(v[inside]) & (v[inside] > 0.0)):
        i = int(np.flatnonzero(inside & ~(np.isfinite(v) & (v > 0.0)))[0])
        raise PropertyFailed(f"v = {v[i]!r} <= 0 (or not finite) at z = {z6[i]!r}, k = {k6[i]!r} "
                             f"({'eta' if i < 3 else 'V'} level)")
    small = inside & (k6 * k6 < math.pi)
    lower = 1.0 - (k6 * k6 / math.pi) ** 2
    if np.any(v[small] < lower[small] - 8 * _EPS * np.maximum(1.0, v[small])):
        i = int(np.flatnonzero(small & (v < lower - 8 * _EPS * np.maximum(1.0, v)))[0])
        raise PropertyFailed(f"k^2 < pi but v = {v[i]!r} < 1 - (k^2/pi)^2 = {lower[i]!r} at z = {z6[i]!r}, "
                             f"k = {k6[i]!r}")


def _v_evidence(stats: dict) -> dict:
    # a numerical boundary of the domain (not of the claim): below sqrt(tiny) k^2 underflows
    with np.errstate(all="ignore"):
        bt = _controller.barrier_terms(np.array([0.5e-160]), 1.0, 0.0, 1e-160, 1.0, TermForm.LIMIT_STABLE, 1e-3)
    return {**stats, "symbolic_proof": "sym.v-positive.k2-gt-pi",
            "v_at_k_1e-160": jsonable(float(bt.v[0])),
            "note": "v > 0 for every k > 0 is proved symbolically (sym.v-positive.k2-gt-pi, I-12); this samples "
                    "the implementation. For k below sqrt(tiny) ~ 1.5e-154 k^2 underflows and barrier_terms "
                    "returns NaN (FtppcGains accepts such k)"}


@claim(group="controller", id="v.controller-positive", source="eq. 28 (v, after eq. 28)",
       statement="the controller's v = sec^2(theta) - k^2/(xi psi) tan(theta) (barrier_terms(...).v) is > 0 for "
                 "|z| < k at both levels, for every k in [1e-6, 10] (and v >= 1 - (k^2/pi)^2 when k^2 < pi); "
                 "the symbolic proof is sym.v-positive.k2-gt-pi",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-12",),
       replay=_replay("v.controller-positive", _v_positive, _decode_dict))
def check_v_positive(ctx):
    stats = dict(min_v=math.inf, at_k=None, at_z_over_k=None)
    return property_check(
        ctx.claim_id, v_cases(), lambda x: _v_positive(x, stats), ctx.budget,
        domain="k_eta, k_V in [1e-6, 10] (0.3, sqrt(pi) and 10 drawn often), z = k u with u in (-1, 1), "
               "6 columns (eta and V levels), psi in [1e-3, 10], both TermForm values",
        evidence=lambda: _v_evidence(stats),
        **_ONE_BUG,
    )


# == Proposition 1: kappa_hat >= 0 ===============================================================


@st.composite
def kappa_cases(draw) -> dict:
    """Random b, b_bar > 0, kappa0 >= 0 and a piecewise-constant omega (3 DOF) with durations."""
    n = draw(st.integers(1, 30))
    return dict(
        b=draw(st.one_of(st.just(_filter.PAPER_FILTER.b), st.floats(1e-3, 100.0))),
        b_bar=draw(st.one_of(st.just(_filter.PAPER_FILTER.b_bar), st.floats(1e-3, 100.0))),
        kappa0=np.asarray(draw(st.one_of(st.just([0.0, 0.0, 0.0]), _floats(0.0, 100.0, 3)))),
        omega=np.asarray([draw(_floats(-1e3, 1e3, 3)) for _ in range(n)]),
        durations=np.asarray(draw(st.lists(st.floats(1e-6, 10.0), min_size=n, max_size=n))),
    )


@st.composite
def kappa_cases_at(draw, b: float, b_bar: float) -> dict:
    """:func:`kappa_cases` at one filter's ``b``, ``b_bar`` (a scenario file's)."""
    n = draw(st.integers(1, 30))
    return dict(
        b=float(b), b_bar=float(b_bar),
        kappa0=np.asarray(draw(st.one_of(st.just([0.0, 0.0, 0.0]), _floats(0.0, 100.0, 3)))),
        omega=np.asarray([draw(_floats(-1e3, 1e3, 3)) for _ in range(n)]),
        durations=np.asarray(draw(st.lists(st.floats(1e-6, 10.0), min_size=n, max_size=n))),
    )


@st.composite
def euler_cases_at(draw, h: float, b: float, b_bar: float) -> dict:
    """:func:`euler_cases` at one controller period ``h`` and filter (a scenario file's)."""
    n = draw(st.integers(1, 20))
    return dict(
        h=float(h), b=float(b), b_bar=float(b_bar),
        kappa0=np.asarray(draw(st.one_of(st.just([0.0, 0.0, 0.0]), _floats(0.0, 100.0, 3)))),
        omega=np.asarray([draw(_floats(-1e3, 1e3, 3)) for _ in range(n)]),
        steps=np.asarray(draw(st.lists(st.integers(1, 50), min_size=n, max_size=n)), dtype=float),
    )


def _affine_kappa_dot(omega, params):
    """The implementation's ``kappa_dot(kappa) = g - r kappa`` at fixed omega: ``(g, r)``."""
    _, g = _filter.filter_derivatives(omega, np.zeros_like(omega), params)
    _, g1 = _filter.filter_derivatives(omega, np.ones_like(omega), params)
    return g, g - g1


def _kappa_exact(x: dict, stats: dict | None = None) -> None:
    params = FilterParams(b=x["b"], b_bar=x["b_bar"])
    kappa = np.asarray(x["kappa0"], dtype=float).copy()
    k0 = kappa.copy()
    t = 0.0
    for omega, s in zip(np.asarray(x["omega"], dtype=float), np.asarray(x["durations"], dtype=float)):
        g, r = _affine_kappa_dot(omega, params)
        _, kd = _filter.filter_derivatives(omega, kappa, params)
        if not np.allclose(kd, g - r * kappa, rtol=1e-9, atol=1e-9 * np.max(np.abs(g)) + 1e-300):
            raise PropertyFailed(f"kappa_dot is not affine in kappa: {kd.tolist()} vs {(g - r * kappa).tolist()}")
        with np.errstate(over="ignore", invalid="ignore"):
            for frac in (0.5, 1.0):
                x_ = r * s * frac
                phi = np.where(x_ != 0.0, -np.expm1(-x_) / np.where(x_ != 0.0, x_, 1.0), 1.0)
                val = kappa * np.exp(-x_) + g * s * frac * phi
                if not np.all(val >= 0.0):
                    i = int(np.argmin(np.where(np.isnan(val), -np.inf, val)))
                    raise PropertyFailed(f"kappa_hat = {val[i]!r} < 0 at t = {t + frac * s!r} (DOF {i}, "
                                         f"omega = {omega[i]!r}, kappa before = {kappa[i]!r})")
            kappa = val
        t += s
        floor = k0 * math.exp(-params.b_bar * t)
        if np.any(kappa < floor * (1.0 - 1e-9)):
            i = int(np.argmax(floor - kappa))
            raise PropertyFailed(f"kappa_hat = {kappa[i]!r} below kappa0 e^(-b_bar t) = {floor[i]!r} at t = {t!r}")
    if stats:
        stats["min_final_kappa"] = min(stats["min_final_kappa"], float(np.min(kappa)))


@claim(group="controller", id="prop1.kappa-nonneg", source="Proposition 1, eq. 22",
       statement="kappa_hat(t) >= 0 for all t for any |omega| signal when kappa_hat(0) >= 0 (continuous time: "
                 "exact solution of kappa_dot = b|omega| - b_bar kappa between samples, with the coefficients "
                 "of filter_derivatives), indeed kappa_hat(t) >= kappa_hat(0) e^(-b_bar t)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-08", "I-09"),
       replay=_replay("prop1.kappa-nonneg", _kappa_exact, _decode_dict))
def check_kappa_exact(ctx):
    stats = dict(min_final_kappa=math.inf)
    return property_check(
        ctx.claim_id, kappa_cases(), lambda x: _kappa_exact(x, stats), ctx.budget,
        domain="b, b_bar = paper (5, 7) or in [1e-3, 100]; kappa0 = 0 or in [0, 100]^3; 1-30 pieces of "
               "constant omega in [-1e3, 1e3]^3 held for 1e-6 to 10 s; exact solution checked at the middle "
               "and end of each piece",
        evidence=lambda: dict(stats),
        **_ONE_BUG,
    )


SIM_H = 0.0025  # s, the simulator's control period (I-19)


def _exact_product_at_most_one(h: float, b_bar: float) -> float:
    """The largest float ``<= b_bar`` with ``h * b_bar <= 1`` in exact arithmetic."""
    while Fraction(h) * Fraction(b_bar) > 1:
        b_bar = float(np.nextafter(b_bar, 0.0))
    return b_bar


@st.composite
def euler_cases(draw) -> dict:
    paper = draw(st.booleans())
    if paper:
        h, b, b_bar = SIM_H, _filter.PAPER_FILTER.b, _filter.PAPER_FILTER.b_bar
    else:
        h = draw(st.floats(1e-6, 0.01))
        hb = draw(st.one_of(st.just(1.0), st.floats(1e-6, 1.0)))
        b_bar = _exact_product_at_most_one(h, hb / h)
        b = draw(st.floats(1e-3, 100.0))
    n = draw(st.integers(1, 20))
    return dict(
        h=h, b=b, b_bar=b_bar,
        kappa0=np.asarray(draw(st.one_of(st.just([0.0, 0.0, 0.0]), _floats(0.0, 100.0, 3)))),
        omega=np.asarray([draw(_floats(-1e3, 1e3, 3)) for _ in range(n)]),
        steps=np.asarray(draw(st.lists(st.integers(1, 50), min_size=n, max_size=n)), dtype=float),
    )


def _euler_trace(h, b, b_bar, kappa0, omega, steps):
    """kappa_hat advanced by the controller's own explicit Euler (``FtppcDesign.advance``).

    ``omega`` (n, 3) is held for ``steps`` (n,) steps each. Returns ``(before, after, omega_per_step)``,
    each (N, 3): kappa_hat before and after every step.
    """
    params = FilterParams(b=b, b_bar=b_bar)
    design = _controller.PAPER_DESIGN
    z3, z33 = np.zeros((1, 3)), np.zeros((1, 3, 3))
    state = ControllerState(alpha_c=z3, kappa_hat=np.asarray(kappa0, dtype=float)[None].copy(), Mhat=z33,
                            t0=np.zeros(1), psi0_eta=z3 + 1.0, psi0_V=z3 + 1.0)
    yes = np.ones(1, dtype=bool)
    before, after, oms = [], [], []
    for om, m in zip(np.asarray(omega, dtype=float), np.asarray(steps).astype(int)):
        for _ in range(m):
            prev = state.kappa_hat
            _, kd = _filter.filter_derivatives(om[None], prev, params)
            out = FtppcOutput(tau=z3, alpha=z3, alpha_c_dot=z3, kappa_dot=kd, Mhat_dot=z33, z_eta=z3, z_V=z3,
                              e_eta=z3, e_V=z3, psi_eta=z3 + 1.0, psi_V=z3 + 1.0, barrier_ok=yes, valid=yes)
            state = design.advance(state, out, h, yes)
            before.append(prev[0])
            after.append(state.kappa_hat[0])
            oms.append(om)
    return np.asarray(before), np.asarray(after), np.asarray(oms)


ROUNDOFF_SLACK = 4 * _EPS  # kappa_{n+1} >= -4 eps kappa_n is round-off of kappa_n - h b_bar kappa_n at h b_bar = 1


def _kappa_euler(x: dict, stats: dict | None = None) -> None:
    before, after, oms = _euler_trace(x["h"], x["b"], x["b_bar"], x["kappa0"], x["omega"], x["steps"])
    if stats:
        stats["min_kappa"] = min(stats["min_kappa"], float(after.min()))
        stats["max_h_b_bar"] = max(stats["max_h_b_bar"], x["h"] * x["b_bar"])
        stats["steps"] += after.shape[0]
        stats["roundoff_negatives"] += int(np.sum((after < 0.0) & (after >= -ROUNDOFF_SLACK * before)))
    bad = ~(after >= -ROUNDOFF_SLACK * before)
    if bad.any():
        n, i = np.argwhere(bad)[0]
        raise PropertyFailed(f"explicit Euler (h = {x['h']!r}, h b_bar = {x['h'] * x['b_bar']!r}) gives "
                             f"kappa_hat = {after[n, i]!r} < 0 at step {n + 1} (DOF {i}, previous {before[n, i]!r}, "
                             f"omega = {oms[n, i]!r})")


def _euler_beyond() -> dict:
    """Outside h b_bar <= 1: the implementation's own Euler at h = 2.5 ms, kappa0 = 1, omega = 0."""
    traces = {}
    for hb in (1.0, 1.5, 2.0, 2.5):
        _, after, _ = _euler_trace(SIM_H, 1.0, hb / SIM_H, np.ones(3), np.zeros((1, 3)), np.array([4]))
        traces[f"{hb:g}"] = {"b_bar": hb / SIM_H, "kappa_after_steps_1_to_4": after[:, 0].tolist()}
    return {
        "paper_h_b_bar": SIM_H * _filter.PAPER_FILTER.b_bar,
        "beyond_domain_h_2.5ms_kappa0_1_omega_0": traces,
        "note": "kappa_{n+1} = (1 - h b_bar) kappa_n + h b |omega_n|: non-negative for every omega iff "
                "h b_bar <= 1; for 1 < h b_bar < 2 it goes negative and decays in magnitude, at 2 it "
                "oscillates, beyond 2 it oscillates with growing amplitude; the paper's gains at 400 Hz give "
                "h b_bar = 0.0175",
    }


@claim(group="controller", id="prop1.kappa-nonneg.euler", source="Proposition 1, eq. 22 (discretised)",
       statement="the implementation's explicit Euler of eq. 22 (FtppcDesign.advance, kappa_dot from "
                 "filter_derivatives) keeps kappa_hat >= 0 whenever h b_bar <= 1, in particular at the simulator's "
                 "h = 2.5 ms with the paper's b = 5, b_bar = 7",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-09", "I-19"),
       replay=_replay("prop1.kappa-nonneg.euler", _kappa_euler, _decode_dict))
def check_kappa_euler(ctx):
    stats = dict(min_kappa=math.inf, max_h_b_bar=0.0, steps=0, roundoff_negatives=0)
    return property_check(
        ctx.claim_id, euler_cases(), lambda x: _kappa_euler(x, stats), ctx.budget,
        domain="half the cases h = 2.5 ms, b = 5, b_bar = 7 (paper, simulator); half h in [1e-6, 0.01], "
               "h b_bar in (0, 1] exactly (1 drawn often), b in [1e-3, 100]; kappa0 = 0 or in [0, 100]^3; 1-20 "
               "pieces of constant omega in [-1e3, 1e3]^3 held for 1-50 steps; round-off of "
               "-4 eps kappa_prev accepted",
        evidence=lambda: {**stats, **_euler_beyond()},
        **_ONE_BUG,
    )
