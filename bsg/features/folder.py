"""Whole-folder replacement of a store: a kill at any moment leaves the old store or the new one, never a mix.

:func:`replacing_folder` hands the writer an empty temporary folder beside the store (``.<name>.partial-<pid>-*``,
in the same parent, so relative provenance paths written into it stay right) and, once the writer returns, puts it
in place in one step: a plain rename when there is no store yet, else an atomic exchange of the two folders
(Linux ``renameat2(RENAME_EXCHANGE)``) after which the temporary name holds the old store and is removed. Where the
system has no exchange (other kernels, some network file systems), the old store is renamed aside first
(``.<name>.old-<pid>-*``), leaving a moment with no store at the path but never a mixed one. A failed writer removes
its temporary folder; the temporaries of a killed one (``.partial`` or ``.old``, whose process is gone) are removed
by the next write of the same store. One writer per store at a time.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from m3d2.builder.lifeline import pid_alive
from m3d2.errors import InputError

_UMASK = os.umask(0)
os.umask(_UMASK)
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2
STORE_FILES = ("meta.json", "index.parquet")  # with any *.npy: what a store folder may hold (and .*.tmp files)


def stale_temporaries(root: str | os.PathLike) -> list[Path]:
    """The temporary folders left beside the store ``root`` by writers that are no longer running."""
    root = Path(root)
    found = []
    for tag in ("partial", "old"):
        for p in root.parent.glob(f".{root.name}.{tag}-*"):
            pid = p.name[len(f".{root.name}.{tag}-") :].split("-", 1)[0]
            if p.is_dir() and not (pid.isdigit() and _alive(int(pid))):
                found.append(p)
    return sorted(found)


def _alive(pid: int) -> bool:
    """Whether the writer ``pid`` still runs; this process starting a new write counts as gone."""
    return pid != os.getpid() and pid_alive(pid)


def _foreign_entries(root: Path) -> list[str]:
    """Names in ``root`` that no store writer makes (a swap would delete them)."""
    made = [p for p in root.iterdir() if p.name in STORE_FILES or p.suffix == ".npy"]
    made += [p for p in root.glob(".*") if p.suffix in (".tmp", ".raw")]  # temporaries of older writers
    return sorted(p.name for p in set(root.iterdir()) - set(made))


def exchange(a: Path, b: Path) -> bool:
    """Swap the two existing paths ``a`` and ``b`` in one step; False where the system cannot (nothing changed)."""
    if not sys.platform.startswith("linux"):
        return False
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(a))


@contextlib.contextmanager
def replacing_folder(root: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty folder to write a store into; on success it becomes ``root`` as a whole (module docstring).

    ``root`` may be absent, or a store folder (its files are what store writers make); a folder with other files
    is refused (the swap would delete them)."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: a file, not a store folder")
    if root.is_dir() and (foreign := _foreign_entries(root)):
        raise InputError(f"{root}: holds files that are not a store's ({', '.join(foreign[:3])}); a new store "
                         "replaces the whole folder: choose another output folder")
    root.parent.mkdir(parents=True, exist_ok=True)
    for stale in stale_temporaries(root):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.partial-{os.getpid()}-", dir=root.parent))
    try:
        os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp makes a 0700 folder; give the usual permissions
        yield tmp
        _put_in_place(tmp, root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # the failed write, or the old store after the exchange


def _put_in_place(tmp: Path, root: Path) -> None:
    if not root.exists():
        os.rename(tmp, root)
    elif not exchange(tmp, root):
        old = Path(tempfile.mkdtemp(prefix=f".{root.name}.old-{os.getpid()}-", dir=root.parent))
        os.rename(root, old / "store")
        os.rename(tmp, root)
        shutil.rmtree(old, ignore_errors=True)
