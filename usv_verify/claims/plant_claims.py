"""Claims about the vessel model of eq. 1-5: the rotation, the Coriolis matrix, free-motion energy.

The checks look the plant's functions and its default parameters up on the
:mod:`usv_verify.model.plant` module at call time (``_plant.rotation``,
``_plant.CYBERSHIP2``, ...), so they check what the simulator uses, and a
planted fault in the plant is seen by them.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from usv_verify.model import plant as _plant
from usv_verify.verdicts import Verdict
from .registry import Method, claim
from .runner import PropertyFailed, property_check, predicate_replay

_EPS = np.finfo(float).eps
#: one falsifying witness, not an ExceptionGroup (which property_check would report as verdict error)
_ONE_BUG = dict(report_multiple_bugs=False)


def _replay(claim_id: str, predicate, decode):
    return predicate_replay(claim_id, predicate, decode)


def _vec3(w) -> np.ndarray:
    return np.asarray(w, dtype=float).reshape(3)


# -- eq. 1: J(phi) ------------------------------------------------------------------------

PHI = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)


def _j_orthogonal(phi: float) -> None:
    J = _plant.rotation(phi)
    gram = J.T @ J
    err = float(np.max(np.abs(gram - np.eye(3))))
    if not err <= 8 * _EPS:
        raise PropertyFailed(f"J(phi)^T J(phi) - I has max entry {err!r} at phi = {phi!r}")
    det = float(np.linalg.det(J))
    if not abs(det - 1.0) <= 8 * _EPS:
        raise PropertyFailed(f"det J(phi) = {det!r} != 1 at phi = {phi!r}")
    # what the plant and the controller actually apply: J V and J^T W without forming J
    W = np.array([0.3, -1.7, 0.9])
    fwd = _plant.body_to_earth(np.float64(phi), W)
    back = _plant.earth_to_body(np.float64(phi), W)
    if not (np.allclose(fwd, J @ W, rtol=0, atol=8 * _EPS * 2) and np.allclose(back, J.T @ W, rtol=0, atol=16 * _EPS)):
        raise PropertyFailed(f"body_to_earth/earth_to_body disagree with J(phi) V / J(phi)^T V at phi = {phi!r}: "
                             f"{fwd.tolist()} vs {(J @ W).tolist()}, {back.tolist()} vs {(J.T @ W).tolist()}")
    round_trip = _plant.earth_to_body(np.float64(phi), fwd)
    if not np.allclose(round_trip, W, rtol=0, atol=16 * _EPS):
        raise PropertyFailed(f"J^T J V != V at phi = {phi!r}: {round_trip.tolist()} vs {W.tolist()}")


@claim(group="plant", id="plant.J-orthogonal", source="eq. 1",
       statement="J(phi)^T J(phi) = I and det J(phi) = 1 for every heading phi (and the plant's J V, J^T V "
                 "agree with J)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED,
       replay=_replay("plant.J-orthogonal", _j_orthogonal, float))
def check_j_orthogonal(ctx):
    return property_check(
        ctx.claim_id, PHI, _j_orthogonal, ctx.budget,
        domain="phi in [-1e4, 1e4] rad; tolerance 8 eps on J^T J - I and det J - 1",
        examples=(0.0, np.pi / 2, np.pi, -np.pi, 1e4),
        **_ONE_BUG,
    )


# -- eq. 4: C(V) skew-symmetric -----------------------------------------------------------

VEL = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False, allow_infinity=False)
VELOCITIES = st.tuples(VEL, VEL, VEL)


@st.composite
def vessels(draw) -> _plant.VesselParams:
    """CyberShip II, or random positive inertia with m23 = m32 (eq. 3; I-03) and random damping."""
    if draw(st.booleans()):
        return _plant.CYBERSHIP2
    m11, m22, m33 = (draw(st.floats(0.1, 1e3)) for _ in range(3))
    bound = 0.99 * np.sqrt(m22 * m33)  # keeps M positive definite
    m23 = draw(st.floats(-bound, bound))
    d = [draw(st.floats(0.01, 1e2)) for _ in range(3)]
    d23, d32 = draw(st.floats(-1e2, 1e2)), draw(st.floats(-1e2, 1e2))
    return _plant.VesselParams(m11=m11, m22=m22, m23=m23, m32=m23, m33=m33,
                               d11=d[0], d22=d[1], d23=d23, d32=d32, d33=d[2], name="random")


def _c_skew(args) -> None:
    V, params = args
    V = _vec3(V)
    C = _plant.coriolis(V, params)
    if not np.array_equal(C + C.T, np.zeros((3, 3))):
        raise PropertyFailed(f"C(V) + C(V)^T = {(C + C.T).tolist()} != 0 at V = {V.tolist()}")
    CV = _plant.coriolis_times(V, params)
    scale = float(np.max(np.abs(params.M))) * float(np.dot(V, V)) + 1e-300
    if not np.allclose(CV, C @ V, rtol=0, atol=8 * _EPS * scale):
        raise PropertyFailed(f"coriolis_times(V) = {CV.tolist()} != C(V) V = {(C @ V).tolist()} at V = {V.tolist()}")
    power = float(V @ CV)  # the form the plant integrates
    if not abs(power) <= 16 * _EPS * scale * np.max(np.abs(V)):
        raise PropertyFailed(f"V^T C(V) V = {power!r} != 0 at V = {V.tolist()}")


def _decode_c(w):
    V, p = w
    return _vec3(V), _plant.VesselParams(**{k: val for k, val in p.items() if k != "__type__"})


@claim(group="plant", id="plant.C-skew", source="eq. 4",
       statement="C(V) + C(V)^T = 0 and V^T C(V) V = 0 for every V (CyberShip II and random symmetric M)",
       method=Method.PROPERTY, expected=Verdict.NOT_REFUTED, reading=("I-03",),
       replay=_replay("plant.C-skew", _c_skew, _decode_c))
def check_c_skew(ctx):
    return property_check(
        ctx.claim_id, st.tuples(VELOCITIES, vessels()), _c_skew, ctx.budget,
        domain="V in [-100, 100]^3; CyberShip II or m11, m22, m33 in [0.1, 1e3], |m23| < sqrt(m22 m33); "
               "C + C^T exactly 0, V^T C V within round-off",
        examples=(((1.0, 1.0, 1.0), _plant.CYBERSHIP2),),
        **_ONE_BUG,
    )


# -- eq. 2-5: free motion loses kinetic energy? ----------------------------------------------

FREE_V = st.tuples(*(st.floats(min_value=-10.0, max_value=10.0, allow_nan=False) for _ in range(3)))


def _energy_rate(V: np.ndarray, params: _plant.VesselParams) -> float:
    """``dE/dt = V^T M V_dot`` along the plant's own free motion (tau = 0, no disturbance)."""
    _, V_dot = _plant.derivatives(np.zeros(3), V, np.zeros(3), params)
    return float(V @ params.M @ V_dot)


def _energy_decay(V, params=None) -> None:
    V = _vec3(V)
    params = _plant.CYBERSHIP2 if params is None else params
    rate = _energy_rate(V, params)
    dissipation = float(V @ params.D @ V)
    scale = (float(np.max(np.abs(params.D))) + float(np.max(np.abs(params.M)) * np.max(np.abs(V)))) \
        * float(np.dot(V, V)) + 1e-300
    if not abs(rate + dissipation) <= 64 * _EPS * scale:
        raise PropertyFailed(f"dE/dt = {rate!r} != -V^T D V = {-dissipation!r} at V = {V.tolist()} "
                             "(the Coriolis term does not drop out)")
    if rate > 64 * _EPS * scale:
        raise PropertyFailed(f"free motion gains energy: dE/dt = {rate!r} W > 0 at V = {V.tolist()} "
                             f"(-V^T D V = {-dissipation!r})")


def _energy_evidence(params=None) -> dict:
    params = _plant.CYBERSHIP2 if params is None else params
    D = params.D
    sym = 0.5 * (D + D.T)
    eig = np.linalg.eigvalsh(sym)
    worst = np.linalg.eigh(sym)[1][:, 0]
    return {
        "vessel": params.name,
        "eig_sym_D": eig.tolist(),
        "eig_Minv_D": sorted(np.linalg.eigvals(params.Minv @ D).real.tolist()),
        "worst_direction": (worst / np.max(np.abs(worst))).tolist(),
        "worst_rate_per_unit_speed2": float(-eig[0]),
        "note": "dE/dt = -V^T sym(D) V: positive along eigenvectors of sym(D) with negative eigenvalue "
                "(I-01); M^-1 D still has eigenvalues with positive real part, so free motion does decay "
                "asymptotically",
    }


@claim(group="plant", id="plant.energy-decay", source="eq. 2-5 (free motion)",
       statement="with tau = 0, d/dt (V^T M V / 2) = -V^T D V <= 0 for every V (free motion loses energy "
                 "at every instant)",
       method=Method.PROPERTY, expected=Verdict.FALSIFIED, reading=("I-01",),
       replay=_replay("plant.energy-decay", _energy_decay, _vec3))
def check_energy_decay(ctx):
    return property_check(
        ctx.claim_id, FREE_V, _energy_decay, ctx.budget,
        domain=f"V in [-10, 10]^3 (m/s, m/s, rad/s), vessel {_plant.CYBERSHIP2.name}, tau = 0; "
               "dE/dt from the plant's own derivatives",
        evidence=_energy_evidence,
        **_ONE_BUG,
    )


# -- the same properties on a given vessel (a scenario file's plant and controller model) --------------


def c_skew_on(budget, vessels_: tuple, claim_id: str):
    """``plant.C-skew`` on the given vessels (each drawn with every velocity)."""
    return property_check(
        claim_id, st.tuples(VELOCITIES, st.sampled_from(list(vessels_))), _c_skew, budget,
        domain="V in [-100, 100]^3; the vessels " + ", ".join(v.name for v in vessels_),
        examples=tuple(((1.0, 1.0, 1.0), v) for v in vessels_), **_ONE_BUG)


def energy_decay_on(budget, vessel, claim_id: str):
    """``plant.energy-decay`` on ``vessel``; the direction of the most negative eigenvalue of sym(D) is a
    pinned example (scaled into the sampled box), so a dissipation matrix whose symmetric part is
    indefinite is found at once."""
    sym = 0.5 * (vessel.D + vessel.D.T)
    worst = np.linalg.eigh(sym)[1][:, 0]
    pinned = tuple(float(x) for x in 10.0 * worst / np.max(np.abs(worst)))
    return property_check(
        claim_id, FREE_V, lambda V: _energy_decay(V, vessel), budget,
        domain=f"V in [-10, 10]^3 (m/s, m/s, rad/s), vessel {vessel.name}, tau = 0",
        examples=(pinned,), evidence=lambda: _energy_evidence(vessel), **_ONE_BUG)
