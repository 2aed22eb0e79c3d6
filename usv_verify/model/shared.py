"""The shared-control switch of eq. 20 and 46-48, vectorized over a leading batch axis.

Per constraint group ``i`` (see :mod:`usv_verify.model.constraints`) the state
``(x^i, x_dot^i)`` of eq. 19 is *safe*, *dangerous* or in the *hysteresis*
band between (eq. 20), using the barrier ``g_b(x) = 1/(x + b) - 1/b`` with
``b2 > b1 > 0``. The switch ``k^i`` is 0 (autonomy) when dangerous, 1 (human)
when safe and latched in between (eq. 47-48); the blended input is
``u_s = k u_h + (1 - k) tau`` with ``k = min_i k^i`` (eq. 46, consistent
reading; the printed form is kept as :attr:`BlendLaw.PRINTED_EQ46`).

All functions are pure: the latch state ``k_prev`` goes in, ``k`` comes out.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from usv_verify._fast import lastall, lastany, lastmin
from usv_verify import _validate as v
from usv_verify.errors import InvalidParameter, UnknownName, coerce_enum

__all__ = [
    "DangerousReading",
    "SwitchParams",
    "g_b",
    "Classification",
    "classify",
    "in_safe_set",
    "in_dangerous_set",
    "in_hysteresis_set",
    "update_switch",
    "row_conditions",
    "switch_update_rows",
    "BlendLaw",
    "blend",
    "n_autonomy_groups",
]


def _member(kind: str, enum_cls: type[enum.Enum], value) -> enum.Enum:
    return coerce_enum(enum_cls, kind, value)  # an InvalidParameter that is also an UnknownName


class DangerousReading(str, enum.Enum):
    """Which rows of a group may make it dangerous (R_d of eq. 20).

    ``PRINTED``: ``-b1 <= x_j < 0`` as printed. A vessel on or beyond the
    boundary (``x_j >= 0``) that keeps moving outwards is then never
    dangerous, so the autonomy is never called back once the set is left.

    ``CONSISTENT``: ``x_j >= -b1``; closes that hole and coincides with the
    printed set for ``x_j < 0``.
    """

    PRINTED = "printed"
    CONSISTENT = "consistent"


@dataclass(frozen=True, kw_only=True)
class SwitchParams:
    """Thresholds of eq. 20.

    Parameters
    ----------
    b1 : float
        Width of the dangerous band, units of ``x`` (m for the position rows,
        rad for the heading rows of a box); ``0 < b1 < b2``.
    b2 : float
        Width of the band in which the safe test is applied.
    dangerous_reading : DangerousReading
        Reading of the dangerous set, see :class:`DangerousReading`.
    """

    b1: float
    b2: float
    dangerous_reading: DangerousReading = DangerousReading.CONSISTENT

    def __post_init__(self) -> None:
        b1 = v.positive("b1", self.b1)
        b2 = v.positive("b2", self.b2)
        if not b2 > b1:
            raise InvalidParameter(
                "b2", self.b2, f"must be > b1 = {b1!r} (eq. 20 needs b2 > b1 > 0)"
            )
        object.__setattr__(self, "b1", b1)
        object.__setattr__(self, "b2", b2)
        object.__setattr__(
            self,
            "dangerous_reading",
            _member("dangerous reading", DangerousReading, self.dangerous_reading),
        )


def g_b(x, b: float) -> np.ndarray:
    """The barrier ``g_b(x) = 1/(x + b) - 1/b`` of eq. 20, elementwise.

    ``g_b >= 0`` on ``(-b, 0]``, ``g_b(0) = 0``, ``g_b -> +inf`` as
    ``x -> -b+`` and ``g_b < 0`` for ``x > 0``. For ``x <= -b`` it returns
    ``+inf`` (no bound on ``x_dot`` that far from the boundary).

    Parameters
    ----------
    x : array_like
        Group coordinates ``x_j^i`` (eq. 19).
    b : float
        ``b1`` or ``b2`` (> 0).
    """
    b = v.positive("b", b)
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > -b, 1.0 / (x + b) - 1.0 / b, np.inf)


@dataclass(frozen=True, kw_only=True, eq=False)
class Classification:
    """Per-group regions of eq. 20: exactly one of the three holds everywhere.

    Attributes
    ----------
    safe, dangerous, hysteresis : ndarray of bool, shape (..., N_c)
        ``(x^i, x_dot^i)`` in ``R_s^i``, ``R_d^i``, ``R_h^i``.
    """

    safe: np.ndarray
    dangerous: np.ndarray
    hysteresis: np.ndarray

    def __post_init__(self) -> None:
        keys = ("safe", "dangerous", "hysteresis")
        arrs = [np.asarray(getattr(self, k), dtype=bool) for k in keys]
        if not arrs[0].shape == arrs[1].shape == arrs[2].shape:
            raise InvalidParameter(
                "Classification", [a.shape for a in arrs], "the three masks need one shape"
            )
        n_bad = np.count_nonzero(arrs[0].astype(int) + arrs[1] + arrs[2] != 1)
        if n_bad:
            raise InvalidParameter(
                "Classification", f"{n_bad} bad entries", "exactly one of safe/dangerous/hysteresis per group"
            )
        for key, arr in zip(keys, arrs):
            object.__setattr__(self, key, arr)


def classify(x, x_dot, params: SwitchParams) -> Classification:
    """Classify every group's ``(x^i, x_dot^i)`` (eq. 20).

    * safe: ``x_dot_j <= g_b2(x_j)`` for every ``j`` with ``x_j >= -b2``;
    * dangerous: some ``j`` with ``x_dot_j >= g_b1(x_j)`` and, per
      ``params.dangerous_reading``, ``-b1 <= x_j < 0`` (PRINTED) or
      ``x_j >= -b1`` (CONSISTENT). The printed ``x_dot_k >= -b1`` inside
      ``R_h`` is read as ``x_k >= -b1``;
    * where both hold (only possible for ``x_j >= 0``) dangerous wins;
    * hysteresis: neither.

    Parameters
    ----------
    x, x_dot : array_like, shape (..., N_c, n)
        Group coordinates and their rates (:meth:`GroupSet.x`,
        :meth:`GroupSet.x_dot`); they broadcast. Must be finite: a NaN would
        otherwise read as hysteresis and silently keep the latch.
    params : SwitchParams

    Returns
    -------
    Classification
        Boolean arrays of shape ``(..., N_c)``.
    """
    x, x_dot = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(x_dot, dtype=float))
    if x.ndim < 2:
        raise InvalidParameter("x", x.shape, "must have shape (..., N_c, n)")
    for name, arr in (("x", x), ("x_dot", x_dot)):
        if not np.all(np.isfinite(arr)):
            bad = arr[~np.isfinite(arr)]
            raise InvalidParameter(
                name, bad[:3].tolist(), f"all entries must be finite ({bad.size} are not)"
            )
    row_safe, row_dangerous = row_conditions(x, x_dot, params)
    dangerous = np.any(row_dangerous, axis=-1)
    safe = np.all(row_safe, axis=-1) & ~dangerous
    return Classification(safe=safe, dangerous=dangerous, hysteresis=~(safe | dangerous))


def row_conditions(x, x_dot, params: SwitchParams) -> tuple[np.ndarray, np.ndarray]:
    """The per-constraint conditions of eq. 20, elementwise.

    ``row_safe``: ``x_j < -b2`` or ``x_dot_j <= g_b2(x_j)``; ``row_dangerous``:
    ``x_dot_j >= g_b1(x_j)`` inside the band of ``params.dangerous_reading``.
    A group is safe when all its rows are safe and none is dangerous, and
    dangerous when any of its rows is. Since the conditions depend on the row
    only, they can be computed once per constraint (shape (..., m)) and
    gathered into groups (:func:`switch_update_rows`), which is what the
    simulator does.
    """
    b1, b2 = params.b1, params.b2
    with np.errstate(divide="ignore", invalid="ignore"):
        g2 = np.where(x > -b2, 1.0 / (x + b2) - 1.0 / b2, np.inf)
        g1 = np.where(x > -b1, 1.0 / (x + b1) - 1.0 / b1, np.inf)
    row_safe = (x < -b2) | (x_dot <= g2)
    reading = params.dangerous_reading
    if reading is DangerousReading.CONSISTENT:
        band = x >= -b1
    elif reading is DangerousReading.PRINTED:
        band = (x >= -b1) & (x < 0.0)
    else:
        raise UnknownName("dangerous reading", reading, [m.value for m in DangerousReading])
    return row_safe, band & (x_dot >= g1)


def switch_update_rows(k_prev: np.ndarray, row_safe, row_dangerous, rows: np.ndarray) -> np.ndarray:
    """Hot-path equivalent of ``update_switch(k_prev, classify(...))``.

    ``row_safe``/``row_dangerous`` (B, m) from :func:`row_conditions` on the
    polytope's rows; ``rows`` (N_c, n) the group row indices
    (:attr:`GroupSet.rows`). Returns ``k`` (B, N_c). No validation: the
    simulator guarantees finite, 0/1 inputs.
    """
    dangerous = lastany(row_dangerous[:, rows])
    safe = lastall(row_safe[:, rows])
    return np.where(dangerous, 0.0, np.where(safe, 1.0, k_prev))


def in_safe_set(cls: Classification) -> np.ndarray:
    """``R_s = R_s^1 ∩ ... ∩ R_s^{N_c}``: all groups safe, shape ``(...,)``."""
    return np.all(cls.safe, axis=-1)


def in_dangerous_set(cls: Classification) -> np.ndarray:
    """``R_d = R_d^1 ∪ ... ∪ R_d^{N_c}``: some group dangerous, shape ``(...,)``."""
    return np.any(cls.dangerous, axis=-1)


def in_hysteresis_set(cls: Classification) -> np.ndarray:
    """``R_h = R - R_d - R_s``, shape ``(...,)``."""
    return ~(in_safe_set(cls) | in_dangerous_set(cls))


def update_switch(k_prev, cls: Classification) -> np.ndarray:
    """The per-group switch ``k^i`` of eq. 47-48, shape ``(..., N_c)``, float in {0, 1}.

    ``0`` in ``R_d^i``, ``1`` in ``R_s^i`` and ``l^i = k^i(t-) = k_prev`` in
    ``R_h^i``. The tie-break in the first case of eq. 47 is not applied: with
    :attr:`BlendLaw.CONSISTENT` only ``min_i k^i`` matters.

    Parameters
    ----------
    k_prev : array_like, broadcastable to (..., N_c)
        Previous switch values, each 0 or 1 (start with 1: Theorem 2 assumes
        the initial state in ``R_s``).
    cls : Classification
    """
    k_prev = np.broadcast_to(np.asarray(k_prev, dtype=float), cls.safe.shape)
    if not np.all((k_prev == 0.0) | (k_prev == 1.0)):
        raise InvalidParameter("k_prev", k_prev, "every entry must be 0.0 or 1.0 (eq. 48)")
    return np.where(cls.dangerous, 0.0, np.where(cls.safe, 1.0, k_prev))


class BlendLaw(str, enum.Enum):
    """How eq. 46 combines the group switches with ``u_h`` and ``tau``."""

    CONSISTENT = "consistent"
    PRINTED_EQ46 = "printed-eq46"

    @property
    def formula(self) -> str:
        if self is BlendLaw.CONSISTENT:
            return "u_s = k u_h + (1 - k) tau with k = min_i k^i"
        elif self is BlendLaw.PRINTED_EQ46:
            return "u_s = (min_i k^i) u_h + sum_i (1 - k^i) tau"
        else:
            raise UnknownName("blend law", self, [m.value for m in BlendLaw])


def blend(k_groups, u_h, tau, law: BlendLaw = BlendLaw.CONSISTENT) -> tuple[np.ndarray, np.ndarray]:
    """The shared input ``u_s`` of eq. 46.

    ``CONSISTENT``: ``u_s = k u_h + (1 - k) tau``, ``k = min_i k^i`` [reading].
    ``PRINTED_EQ46``: ``u_s = k u_h + sum_i (1 - k^i) tau`` as printed, which
    multiplies ``tau`` by the number of groups with ``k^i = 0``
    (:func:`n_autonomy_groups`).

    Parameters
    ----------
    k_groups : array_like, shape (..., N_c)
        Switches from :func:`update_switch`.
    u_h, tau : array_like, shape (..., 3)
        Human and autonomous inputs (N, N, N m); they broadcast.
    law : BlendLaw

    Returns
    -------
    u_s : ndarray, shape (..., 3)
    k : ndarray, shape (...,)
        ``min_i k^i``: 1 human, 0 autonomy.
    """
    law = _member("blend law", BlendLaw, law)
    k_groups = np.asarray(k_groups, dtype=float)
    u_h, tau = np.asarray(u_h, dtype=float), np.asarray(tau, dtype=float)
    k = lastmin(np.asarray(k_groups, dtype=float))
    if law is BlendLaw.CONSISTENT:
        weight = 1.0 - k
    elif law is BlendLaw.PRINTED_EQ46:
        weight = np.sum(1.0 - k_groups, axis=-1)
    else:
        raise UnknownName("blend law", law, [m.value for m in BlendLaw])
    return k[..., None] * u_h + weight[..., None] * tau, k


def n_autonomy_groups(k_groups) -> np.ndarray:
    """Number of groups with ``k^i = 0``, shape ``(...,)`` int.

    This is the factor on ``tau`` in the printed eq. 46 (:attr:`BlendLaw.PRINTED_EQ46`).
    """
    return np.count_nonzero(np.asarray(k_groups) == 0.0, axis=-1)
