"""Sizes and SHA-256 checksums of a scan's inputs and outputs, as recorded in the build manifest.

A file record is ``{"path": relative path, "bytes": size, "sha256": hex digest}``. The images of a scan are
summarised in one record: ``{"count", "bytes", "sha256"}`` with the digest taken over the concatenated
per-image digests in the order of the ``cameras`` table (viewpoint name, then camera).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_BLOCK = 1 << 20


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def file_record(path: str | os.PathLike, root: str | os.PathLike) -> dict:
    """``{"path", "bytes", "sha256"}`` of ``path``, its name relative to ``root``."""
    path = Path(path)
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while block := f.read(_BLOCK):
            h.update(block)
            size += len(block)
    return {"path": path.relative_to(root).as_posix(), "bytes": size, "sha256": h.hexdigest()}


def bytes_record(data: bytes, path: str | os.PathLike, root: str | os.PathLike) -> dict:
    """The record of a file whose content is ``data`` (for outputs written from memory)."""
    return {"path": Path(path).relative_to(root).as_posix(), "bytes": len(data), "sha256": sha256_bytes(data)}


class HashingStream:
    """Wraps a binary file being written from its start: hashes and counts what passes through, so the
    record of a streamed output needs no second read. ``tell()`` is the number of bytes written."""

    def __init__(self, stream):
        self.stream, self.hash, self.size = stream, hashlib.sha256(), 0

    def write(self, data) -> int:
        self.hash.update(data)
        self.size += len(data)
        return self.stream.write(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        self.stream.flush()

    @property
    def closed(self) -> bool:  # pyarrow's writers check it on a Python file
        return self.stream.closed

    def record(self, path: str | os.PathLike, root: str | os.PathLike) -> dict:
        return {"path": Path(path).relative_to(root).as_posix(), "bytes": self.size, "sha256": self.hash.hexdigest()}


def images_record(digests: list[str], sizes: list[int]) -> dict:
    """The summary record of a scan's images from their hex digests and sizes (same order)."""
    h = hashlib.sha256()
    for d in digests:
        h.update(bytes.fromhex(d))
    return {"count": len(digests), "bytes": int(sum(sizes)), "sha256": h.hexdigest()}


def images_fingerprint(paths: list[Path]) -> dict:
    """:func:`images_record` of image files read from disk."""
    digests, sizes = [], []
    for p in paths:
        data = Path(p).read_bytes()
        digests.append(sha256_bytes(data))
        sizes.append(len(data))
    return images_record(digests, sizes)


def record_matches(record: dict, path: str | os.PathLike, root: str | os.PathLike) -> bool:
    """Whether the file at ``path`` still has the size and checksum of ``record`` (size is checked first)."""
    path = Path(path)
    if not path.is_file() or path.stat().st_size != record.get("bytes"):
        return False
    return file_record(path, root) == record
