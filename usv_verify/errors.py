"""One exception hierarchy for the suite.

Every class also subclasses a builtin, so callers that only know Python's own
exceptions still catch them (``InvalidParameter`` is a ``ValueError``).
"""

from __future__ import annotations

__all__ = [
    "UsvVerifyError",
    "InvalidParameter",
    "UnknownName",
    "WitnessError",
]


class UsvVerifyError(Exception):
    """Base class of every error raised on purpose by usv-verify."""


class InvalidParameter(UsvVerifyError, ValueError):
    """A parameter value outside its documented domain.

    The message names the parameter, the value received and what is allowed.
    """

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name}={value!r} is invalid: {allowed}")


class UnknownName(UsvVerifyError, KeyError):
    """A name (scenario, mode, variant, ...) that is not one of the known ones."""

    def __init__(self, kind: str, value: object, valid: list[str]) -> None:
        self.kind = kind
        self.value = value
        self.valid = list(valid)
        super().__init__(f"unknown {kind} {value!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return self.args[0]


class WitnessError(InvalidParameter):
    """A witness file that is not a valid witness of its claim (exit code 2 on replay).

    ``field`` is the dotted path of the offending entry (``witness.input.eta0``),
    ``rule`` the rule it breaks, in words (``must satisfy Remark 6: |z_V(0)| < k_V``).
    """

    def __init__(self, field: str, rule: str) -> None:
        self.field = field
        self.rule = rule
        UsvVerifyError.__init__(self, f"witness field {field!r}: {rule}")
        self.name, self.value, self.allowed = field, None, rule
