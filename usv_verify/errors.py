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
    "InvalidChoice",
    "coerce_enum",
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


class InvalidChoice(InvalidParameter, UnknownName):
    """A value that is not one of an enumeration's members: an :class:`InvalidParameter` (naming
    the parameter, the value and the members) that is also an :class:`UnknownName`, so that callers
    catching either keep working."""

    def __init__(self, name: str, value: object, valid: list[str]) -> None:
        self.name, self.value, self.allowed = name, value, f"must be one of {', '.join(valid)}"
        self.kind, self.valid = name, list(valid)
        UsvVerifyError.__init__(self, f"{name}={value!r} is invalid: {self.allowed}")


def coerce_enum(cls, name: str, value):
    """``value`` as a member of the enum ``cls``: a member as it is, else ``cls(value)`` (its value).

    The one enum coercion of the package. Anything else raises :class:`InvalidChoice` (an
    :class:`InvalidParameter`) naming ``name``, the value and the members' values.
    """
    if isinstance(value, cls):
        return value
    try:
        return cls(value)
    except (ValueError, TypeError) as err:
        raise InvalidChoice(name, value, [str(m.value) for m in cls]) from err
