"""Error types raised at the package boundary (validation of user input)."""

from __future__ import annotations


class ParameterError(ValueError):
    """A user-supplied value is missing, out of range or inconsistent.

    The message always names the field, the offending value and the allowed
    range, so that a scene or sweep file can be corrected without reading code.
    """

    def __init__(self, field: str, value=None, allowed: str | None = None, message: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        if message is None:
            message = f"{field} = {value!r} is not allowed"
            if allowed:
                message += f"; allowed: {allowed}"
        super().__init__(message)
