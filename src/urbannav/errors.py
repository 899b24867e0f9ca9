"""Errors that reach the user as one line and exit status 2 (bad input)."""

from __future__ import annotations

from typing import Any

_MISSING = object()


class InputError(Exception):
    """Bad user input: a file, a scenario field, a command-line value.

    Rendered by the CLI as ``error: FILE: field.path: what is wrong (got VALUE)``
    and exit status 2. ``file`` and ``field`` may be empty when unknown.
    """

    def __init__(self, message: str, *, field: str = "", file: str = "", value: Any = _MISSING):
        super().__init__(message)
        self.message = message
        self.field = field
        self.file = file
        self.value = value

    def one_line(self) -> str:
        parts = ["error:"]
        if self.file:
            parts.append(f"{self.file}:")
        if self.field:
            parts.append(f"{self.field}:")
        text = " ".join(parts) + " " + self.message
        if self.value is not _MISSING:
            shown = repr(self.value)
            if len(shown) > 80:
                shown = shown[:77] + "..."
            text += f" (got {shown})"
        return " ".join(text.split())
