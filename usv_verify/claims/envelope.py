"""Claims about the fixed-time envelope and the error transformation (eq. 7-10, 15-16)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from usv_verify.model.performance import PAPER_ENVELOPE, FixedTimeEnvelope, Psi, e_from_eps, eps_from_e, phi_of, xi_of
from usv_verify.verdicts import CheckResult, Verdict
from .registry import Method, claim
from .runner import PropertyFailed, property_check, predicate_replay

# -- strategies over the validated domain of eq. 7 ------------------------------------


@st.composite
def envelopes(draw) -> FixedTimeEnvelope:
    """``FixedTimeEnvelope`` with psi0, psi_inf, lam over several decades and p odd <= d."""
    p = draw(st.sampled_from([1, 3, 5, 7, 9, 11]))
    d = draw(st.integers(min_value=p, max_value=24))
    return FixedTimeEnvelope(
        psi0=draw(st.floats(0.01, 50.0)), psi_inf=draw(st.floats(1e-4, 5.0)),
        lam=draw(st.floats(0.01, 10.0)), p=p, d=d,
    )


def _grid(env: FixedTimeEnvelope, n: int = 401) -> np.ndarray:
    T = env.settling_time
    return np.unique(np.concatenate([np.linspace(0.0, 2.0 * T, n), [T]]))


DOMAIN_ENV = "psi0 in [0.01, 50], psi_inf in [1e-4, 5], lam in [0.01, 10], p odd in 1..11, d in p..24"


# -- Definition 1 ------------------------------------------------------------------------


def _psi_bounds(env: FixedTimeEnvelope) -> None:
    t = _grid(env)
    psi = env.value(t)
    T = env.settling_time
    T_formula = env.psi0**env.a / (env.a * env.lam)
    if not math.isclose(T, T_formula, rel_tol=1e-12):
        raise PropertyFailed(f"T = {T!r} but psi0^a/(a lam) = {T_formula!r}")
    if not np.all(psi > 0):
        raise PropertyFailed(f"psi <= 0 at t = {t[np.argmin(psi)]!r}")
    if np.any(np.diff(psi) > 1e-12 * psi[:-1]):
        k = int(np.argmax(np.diff(psi)))
        raise PropertyFailed(f"psi increases between t = {t[k]!r} and {t[k + 1]!r}")
    if not math.isclose(float(psi[0]), env.psi0 + env.psi_inf, rel_tol=1e-12):
        raise PropertyFailed(f"psi(0) = {psi[0]!r} != psi0 + psi_inf = {env.psi0 + env.psi_inf!r}")
    after = t >= T
    if not np.allclose(psi[after], env.psi_inf, rtol=1e-12, atol=0):
        raise PropertyFailed(f"psi != psi_inf after T: max {np.max(np.abs(psi[after] - env.psi_inf))!r}")


def _env_from(w: dict) -> FixedTimeEnvelope:
    return FixedTimeEnvelope(**{k: w[k] for k in ("psi0", "psi_inf", "lam", "p", "d")})


def _replay(claim_id: str, predicate, decode=_env_from):
    return predicate_replay(claim_id, predicate, decode)


@claim(group="definitions", id="def1.psi-bounds", source="Definition 1, eq. 7",
       statement="psi > 0, non-increasing, psi(0) = psi0 + psi_T, psi(t) = psi_T for t >= T, "
                 "T = psi0^a/(a lam)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-05", "I-06"),
       replay=_replay("def1.psi-bounds", _psi_bounds))
def check_psi_bounds(ctx):
    return property_check(ctx.claim_id, envelopes(), _psi_bounds, ctx.budget,
                          domain=DOMAIN_ENV + "; 402-point grid on [0, 2T]")


def _c1_at_T(env: FixedTimeEnvelope) -> None:
    T = env.settling_time
    h = 1e-9 * max(T, 1.0)
    left = float(env.rate(T - h))
    right = float(env.rate(T + h))
    if env.a < 1.0:
        # psi_dot = -lam (psi - psi_T)^(1-a) -> 0 as t -> T
        bound = env.lam * (env.a * env.lam * h) ** ((1.0 - env.a) / env.a) * 1.0001 + 1e-300
        if not (abs(left) <= bound and right == 0.0):
            raise PropertyFailed(f"a = {env.a:.4g} < 1 but psi_dot jumps at T: left {left!r}, right {right!r}")
    else:
        if not (math.isclose(left, -env.lam, rel_tol=1e-9) and right == 0.0):
            raise PropertyFailed(f"a = 1 but psi_dot does not jump from -lam: left {left!r}, right {right!r}")


@claim(group="definitions", id="def1.c1-at-T", source="Definition 1, eq. 7",
       statement="psi is C^1 at the settling time T exactly when a = p/d < 1 (for a = 1 psi_dot jumps "
                 "from -lam to 0)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-06",),
       replay=_replay("def1.c1-at-T", _c1_at_T))
def check_c1(ctx):
    return property_check(ctx.claim_id, envelopes(), _c1_at_T, ctx.budget, domain=DOMAIN_ENV)


def _rate_fd(env: FixedTimeEnvelope) -> None:
    T = env.settling_time
    t = np.linspace(0.02 * T, 0.98 * T, 25)
    h = 1e-6 * T
    fd = (env.value(t + h) - env.value(t - h)) / (2.0 * h)
    r = env.rate(t)
    scale = np.maximum(np.abs(r), env.lam * 1e-3)
    err = np.max(np.abs(fd - r) / scale)
    if err > 1e-4:
        k = int(np.argmax(np.abs(fd - r) / scale))
        raise PropertyFailed(f"rate {r[k]!r} vs finite difference {fd[k]!r} at t = {t[k]!r}")
    # and the ODE psi_dot = -lam (psi - psi_T)^(1 - a), where psi - psi_T is not lost to rounding
    gap = env.value(t) - env.psi_inf
    ok = gap > 1e-9 * env.psi_inf
    ode = -env.lam * gap[ok] ** (1.0 - env.a)
    if not np.allclose(r[ok], ode, rtol=1e-6, atol=0.0):
        k = int(np.argmax(np.abs(r[ok] - ode) / np.abs(ode)))
        raise PropertyFailed(f"psi_dot = {r[ok][k]!r} != -lam (psi - psi_T)^(1-a) = {ode[k]!r} at t = {t[ok][k]!r}")


@claim(group="definitions", id="def1.rate", source="eq. 7",
       statement="the rate psi_dot agrees with finite differences and solves psi_dot = -lam (psi - psi_T)^(1-a)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-06",),
       replay=_replay("def1.rate", _rate_fd))
def check_rate(ctx):
    return property_check(ctx.claim_id, envelopes(), _rate_fd, ctx.budget,
                          domain=DOMAIN_ENV + "; 25 times in [0.02 T, 0.98 T]")


@claim(group="definitions", id="sec4.settling-time", source="Section IV",
       statement="the paper's parameters (psi0 = 5, psi_T = 0.02, lam = 0.5, p = 5, d = 6) give "
                 "T = 9.1767 s as printed",
       method=Method.SYMBOLIC, expected=Verdict.PROVED, reading=("I-05",),
       replay=lambda w: check_paper_T(None))
def check_paper_T(ctx):
    import sympy as sp
    a = sp.Rational(5, 6)
    T = sp.Integer(5) ** a / (a * sp.Rational(1, 2))
    value = float(sp.N(T, 30))
    impl = PAPER_ENVELOPE.settling_time
    # "rounds to 9.1767" decided exactly: sympy compares the exact T with the rationals (adaptive precision)
    rounds = bool(sp.Rational(917665, 100000) <= T) and bool(T < sp.Rational(917675, 100000))
    ok = rounds and abs(impl - value) < 1e-12 * value
    ev = {"T_exact": str(sp.nsimplify(T)), "T_decimal": value, "T_implementation": impl, "printed": 9.1767}
    if ok:
        return CheckResult(claim_id=ctx.claim_id, verdict=Verdict.PROVED,
                           summary=f"T = 5^(5/6)/(5/12) = {value:.6f} s rounds to the printed 9.1767",
                           evidence=ev)
    return CheckResult(claim_id=ctx.claim_id, verdict=Verdict.FALSIFIED,
                       summary=f"T = {value:.6f} s (implementation {impl:.6f}) vs printed 9.1767",
                       evidence=ev, witness={"claim_id": ctx.claim_id, "input": ev})


# -- Definition 2, Remark 2 ---------------------------------------------------------------

EPS = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False)


def _etf(pair) -> None:
    a, b = sorted(pair)
    pa, pb = Psi(a), Psi(b)
    if not (-1.0 < pa < 1.0 or abs(a) > 1e15):
        raise PropertyFailed(f"Psi({a!r}) = {pa!r} outside (-1, 1)")
    if a < b and not pa <= pb:
        raise PropertyFailed(f"Psi not increasing: Psi({a!r}) = {pa!r} > Psi({b!r}) = {pb!r}")
    if a < b and b - a > 1e-6 * max(1.0, abs(a)) and abs(a) < 1e3 and not pa < pb:
        raise PropertyFailed(f"Psi not strictly increasing between {a!r} and {b!r}")
    if not (math.isclose(Psi(1e300), 1.0) and math.isclose(Psi(-1e300), -1.0)):
        raise PropertyFailed("limits of Psi at +-inf are not +-1")


@claim(group="definitions", id="def2.etf", source="Definition 2, eq. 8-9",
       statement="Psi(eps) = (2/pi) arctan(eps) is strictly increasing, in (-1, 1), with limits +-1",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, replay=_replay("def2.etf", _etf, tuple))
def check_etf(ctx):
    return property_check(ctx.claim_id, st.tuples(EPS, EPS), _etf, ctx.budget,
                          domain="pairs eps in [-1e12, 1e12]")


def _funnel_roundtrip(args) -> None:
    eps, psi = args
    e = float(e_from_eps(eps, psi))
    if not abs(e) < psi:
        raise PropertyFailed(f"|e| = {abs(e)!r} >= psi = {psi!r} for finite eps = {eps!r}")
    back = float(eps_from_e(e, psi))
    if abs(eps) < 1e6 and not math.isclose(back, eps, rel_tol=1e-7, abs_tol=1e-12):
        raise PropertyFailed(f"eps -> e -> eps: {eps!r} -> {e!r} -> {back!r}")
    e2 = float(e_from_eps(back, psi))
    if not math.isclose(e2, e, rel_tol=1e-12, abs_tol=1e-15 * psi):
        raise PropertyFailed(f"e -> eps -> e: {e!r} -> {back!r} -> {e2!r}")


@claim(group="definitions", id="rem2.funnel-roundtrip", source="Remark 2, eq. 10",
       statement="for every finite eps, e = psi Psi(eps) satisfies |e| < psi, and "
                 "eps = tan(pi e/(2 psi)) inverts it",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED,
       replay=_replay("rem2.funnel-roundtrip", _funnel_roundtrip, tuple))
def check_roundtrip(ctx):
    return property_check(
        ctx.claim_id,
        st.tuples(st.floats(-1e6, 1e6, allow_nan=False), st.floats(1e-3, 1e3)),
        _funnel_roundtrip, ctx.budget, domain="eps in [-1e6, 1e6], psi in [1e-3, 1e3]")


# -- eq. 15-16: the transformed dynamics ---------------------------------------------------


@st.composite
def trajectories(draw):
    env = draw(envelopes())
    T = env.settling_time
    amp = draw(st.floats(0.05, 0.9))
    freq = draw(st.floats(0.1, 5.0)) / max(T, 1e-3)
    phase = draw(st.floats(0.0, 2 * math.pi))
    t0 = draw(st.floats(0.0, 1.5)) * T
    return env, amp, freq, phase, t0


def _transformed_dynamics(args) -> None:
    """e(t) = amp psi(t) sin(w t + p): eps_dot (finite differences) = phi + xi e_dot (eq. 16)."""
    env, amp, freq, phase, t0 = args
    T = env.settling_time
    if abs(t0 - T) < 1e-3 * T:  # the rate of psi has a kink at T when a = 1
        t0 += 2e-3 * T
    h = 1e-6 * max(T, 1e-3)

    def e_of(t):
        return amp * env.value(t) * np.sin(freq * t + phase)

    def eps_of(t):
        return eps_from_e(e_of(t), env.value(t))

    t = np.array([max(t0, 2 * h)])
    eps = eps_of(t)
    fd = (eps_of(t + h) - eps_of(t - h)) / (2 * h)
    psi, psi_dot = env.value(t), env.rate(t)
    e_dot = amp * (psi_dot * np.sin(freq * t + phase) + psi * freq * np.cos(freq * t + phase))
    model = phi_of(eps, psi, psi_dot) + xi_of(eps, psi) * e_dot
    scale = max(1.0, float(np.max(np.abs(model))))
    if not np.all(np.abs(fd - model) <= 1e-4 * scale):
        raise PropertyFailed(f"eps_dot {float(fd[0])!r} (finite differences) vs phi + xi e_dot "
                             f"{float(model[0])!r} at t = {float(t[0])!r}")


@claim(group="definitions", id="eq16.transformed-dynamics", source="eq. 15-16",
       statement="eps_dot = phi + xi e_dot with xi = pi(1 + eps^2)/(2 psi), "
                 "phi = -(psi_dot/psi)(1 + eps^2) arctan(eps) (the left side of eq. 16 is eps_dot)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-07",),
       replay=_replay("eq16.transformed-dynamics", _transformed_dynamics,
                      lambda w: (_env_from(w[0]), *w[1:])))
def check_transformed(ctx):
    return property_check(ctx.claim_id, trajectories(), _transformed_dynamics, ctx.budget,
                          domain=DOMAIN_ENV + "; e(t) = amp psi(t) sin(w t + p), amp in [0.05, 0.9]")
