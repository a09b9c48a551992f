"""One writer per build folder, and pool workers that die with the build.

``build_lock(out)`` holds an exclusive lock (``flock``) on ``OUT/.m3d2-build.lock`` while a build runs, so a second
``m3d2 build`` into the same folder stops at once with a clear message instead of writing beside the first; the
kernel drops the lock when the holder dies, however it dies. ``bind_to_parent`` is the pool initializer of the
worker processes: a watch thread ends a worker the moment the main build process ends (killed or not), so a killed
build leaves no worker writing into ``--out``.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from m3d2.errors import InputError

LOCK = ".m3d2-build.lock"


@contextlib.contextmanager
def build_lock(out: str | os.PathLike) -> Iterator[Path]:
    """Hold the build lock of the folder ``out`` (it must exist); InputError when another process holds it."""
    path = Path(out) / LOCK
    f = open(path, "a+b")  # noqa: SIM115 (held open for the whole build)
    try:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): no protection against a second writer
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as e:
                raise InputError(f"--out {out}: another 'm3d2 build' is writing into this folder (it holds {path}); "
                                 "wait for it to finish or stop it, then run this build again") from e
        yield path
    finally:
        f.close()


def bind_to_parent(pid: int, period: float = 0.5) -> None:
    """Pool initializer: end this worker process as soon as the process ``pid`` (the main build process) ends.

    A watch thread waits on a pidfd of ``pid`` (Linux >= 5.3: readable when the process ends, even before it is
    reaped, and immune to pid reuse), else polls whether ``pid`` exists every ``period`` seconds. The worker's
    own parent is no help: with the forkserver start method it is the fork server, which outlives the main
    process while any worker runs (each worker holds the fork server's 'alive' pipe), so PR_SET_PDEATHSIG on
    the parent would never fire."""
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):  # no pidfd (not Linux, old kernel) or ``pid`` already gone
        fd = None

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])
        else:
            while _exists(pid):
                time.sleep(period)
        os._exit(1)

    if fd is None and not _exists(pid):
        os._exit(1)
    threading.Thread(target=watch, name="m3d2-parent-watch", daemon=True).start()


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
