"""The admissible set ``P_a`` of eq. 18 and its constraint groups (eq. 19, Remark 4).

``P_a = {eta : S eta + T <= 0}`` with ``S`` of shape ``(m, n)`` and ``T`` of
shape ``(m,)``; ``n = 3`` for the vessel (``eta = (x, y, phi)``, m, m, rad) but
nothing here except :meth:`GroupSet.x_dot` depends on it. Every such set is
convex (the paper calls the unbounded ``P_a2`` and ``P_a4`` "concave").

A *group* (Remark 4) is a choice of ``n`` rows whose ``S^i`` is invertible; its
coordinates ``x^i = S^i eta + T^i`` (eq. 19) are what the switching logic of
:mod:`usv_verify.model.shared` classifies.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from usv_verify._fast import lastmin
from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter
from .plant import body_to_earth

__all__ = [
    "Polytope",
    "PA1",
    "PA2",
    "PA3",
    "PA4",
    "ConstraintGroup",
    "GroupSet",
    "constraint_groups",
]


def _points(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise InvalidParameter(name, arr.shape, f"must have shape (..., {n})")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True, eq=False)
class Polytope:
    """``P_a = {eta : S eta + T <= 0}`` of eq. 18 (Assumption 1).

    Parameters
    ----------
    S : array_like, shape (m, n)
        Outward constraint normals, one row ``s_j`` per constraint; no row may
        be zero.
    T : array_like, shape (m,)
        Offsets ``t_j``; row ``j`` reads ``s_j . eta + t_j <= 0``.
    name : str
        Label used in reports (``"P_a1"``, ...).

    Attributes
    ----------
    row_norms : ndarray, shape (m,)
        ``||s_j||``, used to turn row values into distances.

    Notes
    -----
    Compared by identity (``eq=False``): the arrays make value equality
    ambiguous.
    """

    S: np.ndarray
    T: np.ndarray
    name: str = ""
    row_norms: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        S = v.finite_array("S", self.S)
        if S.ndim != 2 or S.shape[0] < 1 or S.shape[1] < 1:
            raise InvalidParameter(
                "S", self.S, f"must be a 2-D array (m, n) with m, n >= 1, got shape {S.shape}"
            )
        T = v.finite_array("T", self.T, (S.shape[0],))
        norms = np.linalg.norm(S, axis=1)
        for j in np.flatnonzero(norms == 0.0):
            raise InvalidParameter(
                f"S[{j}]", S[j].tolist(), "a constraint row must not be all zeros"
            )
        object.__setattr__(self, "S", S)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "row_norms", _readonly(norms))

    @property
    def m(self) -> int:
        """Number of constraints."""
        return self.S.shape[0]

    @property
    def n(self) -> int:
        """Dimension of ``eta``."""
        return self.S.shape[1]

    @classmethod
    def box(cls, lower, upper, name: str = "") -> "Polytope":
        """The box ``lower <= eta <= upper``; infinite bounds add no row.

        Rows come per coordinate ``i``, the upper bound first
        (``eta_i - upper_i <= 0``) then the lower one (``lower_i - eta_i <= 0``).

        Parameters
        ----------
        lower, upper : array_like, shape (n,)
            Bounds in the units of ``eta``; ``-inf``/``+inf`` allowed, NaN not.
            ``lower < upper`` is required entry-wise.
        """
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if lo.ndim != 1 or hi.shape != lo.shape:
            raise InvalidParameter(
                "upper", upper, f"must have the shape of lower, a 1-D array of shape {lo.shape}"
            )
        for nm, arr in (("lower", lo), ("upper", hi)):
            if np.any(np.isnan(arr)):
                raise InvalidParameter(
                    nm, arr.tolist(), "entries must not be NaN (use -inf/+inf to omit a bound)"
                )
        for i in np.flatnonzero(~(lo < hi)):
            raise InvalidParameter(
                f"upper[{i}]", float(hi[i]), f"must be > lower[{i}] = {float(lo[i])}"
            )
        n = lo.size
        rows, offsets = [], []
        for i in range(n):
            e = np.eye(n)[i]
            if np.isfinite(hi[i]):
                rows.append(e)
                offsets.append(-hi[i])
            if np.isfinite(lo[i]):
                rows.append(0.0 - e)  # 0.0 - e avoids printing -0.
                offsets.append(lo[i])
        if not rows:
            raise InvalidParameter(
                "lower", lo.tolist(), "at least one bound must be finite (else P_a = R^n)"
            )
        return cls(S=np.array(rows), T=np.array(offsets), name=name)

    def values(self, eta) -> np.ndarray:
        """``S eta + T`` (eq. 18), shape ``(..., m)`` for ``eta`` of shape ``(..., n)``."""
        return _points("eta", eta, self.n) @ self.S.T + self.T

    def row_margins(self, eta) -> np.ndarray:
        """``-(s_j . eta + t_j) / ||s_j||``, shape ``(..., m)``.

        Signed distance of ``eta`` to each constraint hyperplane (units of
        ``eta``; m and rad are mixed for the vessel), positive on the feasible side.
        """
        return -self.values(eta) / self.row_norms

    def signed_margin(self, eta) -> np.ndarray:
        """``min_j`` of :meth:`row_margins`, shape ``(...,)``.

        Inside ``P_a`` this is the Euclidean distance to the boundary; 0 on the
        boundary; outside it is minus the largest hyperplane violation, a lower
        bound on the distance to ``P_a`` that is exact when the nearest point of
        ``P_a`` lies on a single face.
        """
        return lastmin(self.row_margins(eta))

    def contains(self, eta, tol: float = 0.0) -> np.ndarray:
        """``eta in P_a``, shape ``(...,)`` bool.

        ``tol`` (>= 0, units of ``eta``) lets each row be overstepped by that
        distance: ``contains(eta, tol) == (signed_margin(eta) >= -tol)``.
        """
        tol = v.nonnegative("tol", tol)
        return np.all(self.values(eta) <= tol * self.row_norms, axis=-1)


# The paper's simulation sets (section IV; m, m, rad). P_a2 and P_a4 are unbounded.
PA1 = Polytope.box([-2.0, -2.5, -1.57], [-1.0, 0.5, 1.57], name="P_a1")
PA2 = Polytope.box([1.0, 0.0, -1.57], [np.inf, np.inf, 1.57], name="P_a2")
PA3 = Polytope.box([-2.1, -1.5, -1.57], [-1.75, 1.5, 1.57], name="P_a3")
PA4 = Polytope.box([0.0, 0.0, -1.57], [np.inf, np.inf, 1.57], name="P_a4")


@dataclass(frozen=True, kw_only=True, eq=False)
class ConstraintGroup:
    """One group of Remark 4: rows ``rows`` of ``P_a`` with ``x^i = S^i eta + T^i`` (eq. 19).

    Attributes
    ----------
    rows : tuple of int, length w = min(m, n)
        Indices into the polytope's rows, increasing.
    S : ndarray, shape (w, n)
    T : ndarray, shape (w,)
    S_inv : ndarray, shape (n, n), or None
        ``(S^i)^-1``; None when ``m < n`` (the single group is not square).
    """

    rows: tuple[int, ...]
    S: np.ndarray
    T: np.ndarray
    S_inv: np.ndarray | None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(int(r) for r in self.rows))
        S = v.finite_array("S", self.S)
        if S.ndim != 2 or S.shape[0] != len(self.rows):
            raise InvalidParameter(
                "S", S.shape, f"must have shape ({len(self.rows)}, n), one row per index in rows"
            )
        object.__setattr__(self, "S", S)
        object.__setattr__(self, "T", v.finite_array("T", self.T, (S.shape[0],)))
        if self.S_inv is not None:
            S_inv = v.finite_array("S_inv", self.S_inv, (S.shape[1], S.shape[0]))
            object.__setattr__(self, "S_inv", S_inv)


@dataclass(frozen=True, kw_only=True, eq=False)
class GroupSet:
    """All constraint groups of a polytope, stacked for vectorized evaluation.

    Attributes
    ----------
    polytope : Polytope
    groups : tuple of ConstraintGroup, length N_c
    rows : ndarray of int, shape (N_c, w)
        Row indices of every group (``w = min(m, n)``).
    S : ndarray, shape (N_c, w, n)
    T : ndarray, shape (N_c, w)
    """

    polytope: Polytope
    groups: tuple[ConstraintGroup, ...]
    rows: np.ndarray = field(init=False, repr=False)
    S: np.ndarray = field(init=False, repr=False)
    T: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        groups = tuple(self.groups)
        if not groups:
            raise InvalidParameter("groups", groups, "must hold at least one ConstraintGroup")
        widths = {len(g.rows) for g in groups}
        if len(widths) != 1:
            raise InvalidParameter(
                "groups", [g.rows for g in groups], "all groups must have the same number of rows"
            )
        rows = np.array([g.rows for g in groups], dtype=int)
        rows.setflags(write=False)
        object.__setattr__(self, "groups", groups)
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "S", _readonly(np.stack([g.S for g in groups])))
        object.__setattr__(self, "T", _readonly(np.stack([g.T for g in groups])))

    @property
    def n_groups(self) -> int:
        """``N_c`` of Remark 4."""
        return len(self.groups)

    def x(self, eta) -> np.ndarray:
        """``x^i = S^i eta + T^i`` (eq. 19) for every group, shape ``(..., N_c, w)``."""
        eta = _points("eta", eta, self.polytope.n)
        return np.einsum("gij,...j->...gi", self.S, eta) + self.T

    def x_dot(self, phi, V) -> np.ndarray:
        """``x_dot^i = S^i J(phi) V`` for every group, shape ``(..., N_c, w)``.

        The paper writes ``S^i V``; the time derivative of eq. 19 is
        ``S^i eta_dot`` with ``eta_dot = J(phi) V`` (eq. 1). Needs ``n = 3``.

        Parameters
        ----------
        phi : array_like, shape (...,)
            Heading (rad).
        V : array_like, shape (..., 3)
            Body-frame velocity ``(u, v, r)`` (m/s, m/s, rad/s).
        """
        if self.polytope.n != 3:
            raise InvalidParameter(
                "polytope.n", self.polytope.n, "x_dot(phi, V) needs n = 3 (eta = (x, y, phi))"
            )
        eta_dot = body_to_earth(np.asarray(phi, dtype=float), _points("V", V, 3))
        return np.einsum("gij,...j->...gi", self.S, eta_dot)


def _condition(S: np.ndarray) -> float:
    s = np.linalg.svd(S, compute_uv=False)
    with np.errstate(divide="ignore"):
        return float(s[0] / s[-1])


def constraint_groups(polytope: Polytope, cond_max: float = 1e8) -> GroupSet:
    """The constraint groups of Remark 4.

    Every ``n``-subset of rows (``itertools.combinations``, lexicographic)
    whose ``S^i`` has condition number below ``cond_max``, so
    ``N_c <= C(m, n)``. For ``m < n`` a single, non-square group of all ``m``
    rows. For a box with both bounds on every coordinate (``P_a1``, m = 6)
    this is one row of each opposite pair: ``2^3 = 8`` groups.

    Parameters
    ----------
    polytope : Polytope
    cond_max : float
        Groups with ``cond(S^i) >= cond_max`` count as singular (must be > 1).

    Raises
    ------
    InvalidParameter
        If ``m >= n`` and no ``n`` rows are linearly independent, or if ``m`` exceeds
        :data:`usv_verify._validate.MAX_CONSTRAINT_ROWS` (checked before any subset is formed).
    """
    cond_max = v.finite("cond_max", cond_max)
    if not cond_max > 1.0:
        raise InvalidParameter(
            "cond_max", cond_max, "must be > 1 (every matrix has condition number >= 1)"
        )
    S, T, m, n = polytope.S, polytope.T, polytope.m, polytope.n
    if m > v.MAX_CONSTRAINT_ROWS:  # refused before C(m, n) subsets are enumerated
        raise InvalidParameter(
            "polytope", f"{m} rows",
            f"at most {v.MAX_CONSTRAINT_ROWS} constraint rows: the groups are every {n}-row subset "
            f"(C({m}, {n}) = {math.comb(m, n)}), evaluated at every simulation step (docs/limits.md)",
        )
    if m < n:
        groups = [ConstraintGroup(rows=tuple(range(m)), S=S, T=T, S_inv=None)]
    else:
        subsets = [list(r) for r in itertools.combinations(range(m), n)]
        groups = [
            ConstraintGroup(rows=r, S=S[r], T=T[r], S_inv=np.linalg.inv(S[r]))
            for r in subsets
            if _condition(S[r]) < cond_max
        ]
    if not groups:
        raise InvalidParameter(
            "polytope", polytope.name or polytope.S.tolist(),
            f"no {n} rows of S are linearly independent (cond < {cond_max:g}); "
            "the set has no constraint group",
        )
    return GroupSet(polytope=polytope, groups=tuple(groups))
