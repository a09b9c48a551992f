"""SHA-256 checksums of input files and folders, for the record the results files keep."""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(functools.partial(f.read, 1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_tree(folder: str | os.PathLike) -> tuple[str, int]:
    """(digest, file count) of all files below ``folder``: sha256 over ``relative path, file sha256`` lines."""
    folder = Path(folder)
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    h = hashlib.sha256()
    for p in files:
        h.update(f"{p.relative_to(folder).as_posix()}\0{sha256_file(p)}\n".encode())
    return h.hexdigest(), len(files)


def checksum_record(path: str | os.PathLike) -> dict:
    """``{"path", "sha256", "files"}`` of a file or folder, for the results' input record."""
    path = Path(path)
    if path.is_dir():
        digest, n = sha256_tree(path)
        return {"path": str(path), "sha256": digest, "files": n}
    return {"path": str(path), "sha256": sha256_file(path), "files": 1}
