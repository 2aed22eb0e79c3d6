"""Compatibility alias of :mod:`usv_verify.model.performance` (the envelope psi and the error
transformation, eq. 7-10, 15-16), kept importable from its former path."""

from usv_verify.model.performance import (  # noqa: F401  (re-exports)
    FixedTimeEnvelope,
    ExponentialEnvelope,
    Envelope,
    Psi,
    dPsi,
    e_from_eps,
    eps_from_e,
    eps_from_e_masked,
    xi_of,
    phi_of,
    PAPER_ENVELOPE,
)

__all__ = [
    "FixedTimeEnvelope",
    "ExponentialEnvelope",
    "Envelope",
    "Psi",
    "dPsi",
    "e_from_eps",
    "eps_from_e",
    "eps_from_e_masked",
    "xi_of",
    "phi_of",
    "PAPER_ENVELOPE",
]
