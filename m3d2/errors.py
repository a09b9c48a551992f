"""The one exception type for malformed inputs, carrying file, line, field and expectation."""

from __future__ import annotations

import os


def _short_text(value) -> str:
    """``str(value)``, or a type name where Python cannot print it (too deeply nested, an int past the digit limit)."""
    try:
        return str(value)
    except (RecursionError, ValueError):
        return f"a {type(value).__name__} too large to print"


class FormatError(ValueError):
    """A malformed input file.

    Carries where the problem is (``path``, 1-based ``line`` or None for whole-file problems such
    as a JSON entry, ``field``) and what was expected. ``str()`` is one line, suitable for a CLI
    message: ``path:line: field 'f': expected X, got 'y'``.
    """

    def __init__(self, path: str | os.PathLike, line: int | None, field: str, expected: str, got=None):
        self.path = str(path)
        self.line = line
        self.field = field
        self.expected = expected
        self.got = got
        where = self.path if line is None else f"{self.path}:{line}"
        msg = f"{where}: field '{field}': expected {expected}"
        if got is not None:
            text = _short_text(got)
            if len(text) > 80:
                text = text[:77] + "..."
            msg += f", got {text!r}"
        super().__init__(msg)


class InputError(ValueError):
    """Bad user input that is not a file format problem (a missing folder, an unknown id, ...)."""
