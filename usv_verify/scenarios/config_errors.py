"""The error of a scenario file: :class:`ConfigError`, one line naming the file, the key path, the value and the rule.

Values are shown bounded and on one line (:func:`_show`), keys with control
characters escaped (:func:`usv_verify._validate.printable`).
"""

from __future__ import annotations

import numpy as np

from usv_verify import _validate as _limits
from usv_verify.errors import InvalidParameter

__all__ = ["ConfigError"]

_MAX_SHOW = 120


def _show(value: object) -> str:
    """A one-line, bounded repr of a value from the file."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, dict)) and len(value) > 40:  # never the repr of a huge container
        value = value[:40] if isinstance(value, list) else dict(list(value.items())[:40])
    text = repr(value).replace("\n", "\\n").replace("\r", "\\r")
    return text if len(text) <= _MAX_SHOW else text[: _MAX_SHOW - 3] + "..."


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class ConfigError(InvalidParameter):
    """A scenario file that cannot be used; the message is one line.

    Attributes
    ----------
    source : str
        The file (or ``"<file>"`` for text).
    path : str
        Key path inside the file (``"set.S[2][1]"``; ``""`` for the file itself).
    value : object
        The offending value (``None`` for a missing key).
    allowed : str
        What would have been accepted.
    """

    def __init__(self, source: str, path: str, value: object, allowed: str, *, show_value: bool = True) -> None:
        self.source = source
        self.path = path
        self.name = path
        self.value = value
        self.allowed = _one_line(allowed)
        parts = [_limits.printable(source)]
        if path:
            where = _limits.printable(path, 200)  # a key of the file: bounded, control characters escaped
            parts.append(f"{where} = {_show(value)}" if show_value else where)
        elif show_value:
            parts.append(f"value {_show(value)}")
        parts.append(self.allowed)
        Exception.__init__(self, _one_line(": ".join(parts)))

    def __str__(self) -> str:
        return self.args[0]

