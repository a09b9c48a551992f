"""Reading text and JSON inputs so that every problem is a one-line :class:`~m3d2.errors.FormatError`.

Python's own failures on hostile input (a non-UTF-8 byte, a 5000-digit integer, ``[`` nested 100000 deep, a
309-digit integer where a float is expected) become FormatErrors naming the file and, where known, the line.
"""

from __future__ import annotations

import json
import math
import os

from m3d2.errors import FormatError

# Python refuses to convert longer digit strings to int (sys.int_info.default_max_str_digits).
MAX_INT_DIGITS = 4300


def read_bytes(path: str | os.PathLike, what: str = "file") -> bytes:
    """The bytes of ``path``; FormatError when it is missing or not a file."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError as e:
        raise FormatError(path, None, "file", f"an existing {what}", "missing") from e
    except IsADirectoryError as e:
        raise FormatError(path, None, "file", f"a {what}, not a folder", "a folder") from e


def decode(path: str | os.PathLike, data: bytes, encoding: str = "utf-8") -> str:
    """``data`` decoded; a bad byte is reported with its 1-based line number."""
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        label = "ASCII" if encoding == "ascii" else encoding.upper()
        raise FormatError(path, line, "encoding", f"{label} text", f"byte 0x{data[e.start]:02x}") from e


def read_text(path: str | os.PathLike, encoding: str = "utf-8", what: str = "text file") -> str:
    """The decoded text of ``path`` (see :func:`decode`)."""
    return decode(path, read_bytes(path, what), encoding)


def load_json(path: str | os.PathLike, what: str = "JSON file"):
    """Parse a UTF-8 JSON file; any failure (syntax, encoding, an integer beyond Python's digit limit, nesting
    deeper than the interpreter's recursion limit) is a FormatError naming the file."""
    text = read_text(path, "utf-8", what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise FormatError(path, e.lineno, "json", "valid JSON", e.msg) from e
    except RecursionError as e:
        raise FormatError(path, None, "json", "JSON nested less deeply than the recursion limit",
                          "deeper nesting") from e
    except ValueError as e:  # Python's int-string limit
        raise FormatError(path, None, "json", f"integers of at most {MAX_INT_DIGITS} digits", "a longer one") from e


def is_finite_number(value) -> bool:
    """Whether a decoded JSON value is a finite int or float (an int too large for a float is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False
