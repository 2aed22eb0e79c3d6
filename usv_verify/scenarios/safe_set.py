"""Theorem 3's premise: the initial state lies in P_a and in the safe region R_s (eq. 20)."""

from __future__ import annotations

import numpy as np

from usv_verify.model.constraints import constraint_groups
from usv_verify.model.plant import body_to_earth
from usv_verify.model.shared import row_conditions

from .scenario import Scenario

__all__ = ["in_safe_set"]


def in_safe_set(sc: Scenario, eta: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``(eta, V) in R_s`` (every group safe, eq. 20) and ``eta`` in P_a, for rows of ``eta``, ``V``
    (B, 3); shape (B,)."""
    P = sc.polytope
    groups = constraint_groups(P)
    rs, rd = row_conditions(P.values(eta), body_to_earth(eta[:, 2], V) @ P.S.T, sc.switch)
    safe = rs[:, groups.rows].all(axis=-1).all(axis=-1) & ~rd[:, groups.rows].any(axis=-1).any(axis=-1)
    return safe & (P.signed_margin(eta) > 0)
