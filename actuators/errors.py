"""The one error type users see for bad input.

Every check in the project raises `InputError` (or a subclass) with the file, the
field, the offending value and the accepted range, so that the CLI can print one
line and exit with status 2 instead of a traceback.
"""
from __future__ import annotations


class InputError(ValueError):
    """Bad user input: names where, what, the value and what would be accepted."""

    def __init__(self, field: str, value, accepted: str, source: str | None = None, hint: str = ""):
        self.field = field
        self.value = value
        self.accepted = accepted
        self.source = source
        where = f"{source}: " if source else ""
        msg = f"{where}{field} = {value!r} is invalid; accepted: {accepted}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)
