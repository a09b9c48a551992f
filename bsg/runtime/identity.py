"""What names a run or an input, in one place: file fingerprints.

The config fields added after runs were recorded, left out of keys at their former value and filled in where a
saved config lacks them, are the schemas' history in :mod:`bsg.runtime.migrations`.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_CHUNK = 1 << 20


def file_fingerprint(path: str | os.PathLike) -> str:
    """sha256 of a file's size, first and last MiB (the whole file when it is at most 2 MiB): cheap for a store of
    gigabytes, and a changed store is caught by its size, header or last rows."""
    path = Path(path)
    h = hashlib.sha256()
    size = path.stat().st_size
    h.update(str(size).encode())
    with open(path, "rb") as f:
        if size <= 2 * _CHUNK:
            h.update(f.read())
        else:
            h.update(f.read(_CHUNK))
            f.seek(size - _CHUNK)
            h.update(f.read(_CHUNK))
    return h.hexdigest()
