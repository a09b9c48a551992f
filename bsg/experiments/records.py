"""A table's run records as one compressed archive, ``records.tar.gz``, beside the table's files.

What a table's runs leave to commit (each run folder's top-level files but its checkpoints, and its ``eval/``) is
many small files; packed into one archive per table folder they take a few kB instead of a disk block each, and the
folder keeps only what the docs show (``<table>.md``, ``.json``, ``.png``). :func:`pack` adds run folders to the
archive (a folder packed again replaces its entries, so the tables of one folder share one archive);
:func:`unpack` writes them back into a table folder without replacing any file there (``bsg ablate --restore``), and
those runs then count as finished. The archive is the same bytes for the same records: members sorted, times,
owners and modes fixed, gzip without a time stamp; it is also a plain tarball (``tar -xzf records.tar.gz``).
"""

from __future__ import annotations

import gzip
import io
import os
import shutil
import tarfile
from pathlib import Path

from m3d2.errors import InputError

RECORDS = "records.tar.gz"
RECORD_DIRS = ("eval", "eval_aabb")  # the run folder's sub-folders a record keeps (not tb/, predictions/, a store)


def record_files(root: Path, folder: str) -> list[str]:
    """The files of the run folder ``root / folder`` a record keeps, relative to ``root``, sorted: its top-level
    files but checkpoints (``*.pt``), and every file under its :data:`RECORD_DIRS`."""
    src = root / folder
    files = [f for f in src.iterdir() if f.is_file() and f.suffix != ".pt"]
    for sub in RECORD_DIRS:
        if (src / sub).is_dir():
            files += [f for f in (src / sub).rglob("*") if f.is_file()]
    return sorted(f.relative_to(root).as_posix() for f in files)


def read_archive(archive: Path) -> dict[str, bytes]:
    """Every file member of ``archive``: path -> bytes; a clear error when it is not a readable archive."""
    try:
        with tarfile.open(archive, "r:gz") as tar:
            return {m.name: tar.extractfile(m).read() for m in tar.getmembers() if m.isfile()}
    except (OSError, EOFError, tarfile.TarError) as e:
        raise InputError(f"{archive}: not a readable {RECORDS} ({e}; expected a gzip tarball of run records)") from e


def write_archive(archive: Path, members: dict[str, bytes]) -> None:
    """Write ``members`` (path -> bytes) as a gzip tarball, the same bytes for the same members; through a temporary
    name, so an interrupted write leaves the former archive."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name in sorted(members):
            info = tarfile.TarInfo(name)
            info.size, info.mode, info.mtime = len(members[name]), 0o644, 0
            tar.addfile(info, io.BytesIO(members[name]))
    tmp = archive.with_name(archive.name + ".tmp")
    with open(tmp, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz:
        gz.write(buf.getvalue())
    os.replace(tmp, archive)


def pack(dest: str | os.PathLike, root: str | os.PathLike, folders: list[str]) -> Path:
    """Add the records of the run folders ``folders`` (relative to ``root``, e.g. ``runs/<key>``) to
    ``dest/records.tar.gz`` under the same relative paths; a folder already there is replaced as a whole. Returns
    the archive's path."""
    dest, root = Path(dest), Path(root)
    dest.mkdir(parents=True, exist_ok=True)
    archive = dest / RECORDS
    members = read_archive(archive) if archive.exists() else {}
    for folder in folders:
        members = {k: v for k, v in members.items() if not k.startswith(folder.rstrip("/") + "/")}
        members |= {rel: (root / rel).read_bytes() for rel in record_files(root, folder)}
    write_archive(archive, members)
    return archive


def export(paths: list[Path], out: str | os.PathLike, dest: str | os.PathLike, folders: list[str]) -> list[str]:
    """Copy a written table's files (``paths``) into ``dest`` and :func:`pack` the records of its run ``folders``
    (relative to the table folder ``out``) into ``dest/records.tar.gz``; returns the folders, sorted."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for p in paths:
        shutil.copy2(p, dest / p.name)
    pack(dest, out, sorted(folders))
    return sorted(folders)


def unpack(archive: str | os.PathLike, out: str | os.PathLike) -> tuple[int, int]:
    """Write the records of ``archive`` into the table folder ``out``, keeping every file already there (a run
    trained here wins over its record). Returns (files written, files kept). A member that would land outside
    ``out`` is an error, before anything is written."""
    archive, out = Path(archive), Path(out)
    if not archive.is_file():
        raise InputError(f"--restore {archive}: no such file (expected a {RECORDS} written by 'bsg ablate --export')")
    members = read_archive(archive)
    for name in members:
        parts = Path(name).parts
        if Path(name).is_absolute() or ".." in parts or not parts:
            raise InputError(f"{archive}: member {name!r} is not a relative path inside the table folder")
    written = 0
    for name, data in sorted(members.items()):
        target = out / name
        if target.exists():
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, target)
        written += 1
    return written, len(members) - written
