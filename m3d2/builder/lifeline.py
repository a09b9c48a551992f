"""One writer per build folder, and a worker pool that dies with the build and stops in bounded time.

``build_lock(out)`` holds an exclusive lock (``flock``) on ``OUT/.m3d2-build.lock`` while a build runs, so a second
``m3d2 build`` into the same folder stops at once with a clear message instead of writing beside the first; the
kernel drops the lock when the holder dies, however it dies.

A killed build leaves no process behind: the pool's fork server, started inside :func:`servers_die_with_me`, is
killed by the kernel the moment the build process ends, and :func:`bind_to_parent`, the pool initializer, has the
kernel kill each worker with the fork server (a watch thread on the build process is the fallback where the kernel
cannot); multiprocessing's resource tracker then exits by itself, its last writer gone. :func:`stop_pool` ends a
pool within a few seconds whatever state it is in.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.process import BaseProcess
from pathlib import Path

from m3d2.errors import InputError

LOCK = ".m3d2-build.lock"
PR_SET_PDEATHSIG = 1  # linux/prctl.h
# Set, to the pid of the build process, only while that process starts the pool's server (servers_die_with_me).
SERVER_PARENT = "M3D2_POOL_SERVER_PARENT"
GRACE_S = 1.0  # how long stop_pool waits at each step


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


def die_with_parent() -> bool:
    """Have the kernel SIGKILL this process the moment its parent ends (Linux ``PR_SET_PDEATHSIG``; strictly, when
    the parent's thread that forked this process ends). Unlike a watch thread this needs no Python: it works while
    the process runs C code that holds the GIL. Ends this process at once if the parent is already gone; returns
    False where the kernel cannot do it (not Linux)."""
    parent = os.getppid()
    if not sys.platform.startswith("linux"):
        return False
    if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        return False
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)
    return True


@contextlib.contextmanager
def servers_die_with_me() -> Iterator[None]:
    """A pool server started inside this block (multiprocessing's fork server, with this module in its preload
    list) dies with this process: importing this module in a direct child of the process named by
    ``SERVER_PARENT`` calls :func:`die_with_parent`. Only from the main thread: the kernel's signal follows the
    thread that started the server, and another thread may end before the process (the server then keeps its
    default life: it ends after its last client)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = os.environ.get(SERVER_PARENT)
    os.environ[SERVER_PARENT] = str(os.getpid())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(SERVER_PARENT, None)
        else:
            os.environ[SERVER_PARENT] = before


def bind_to_parent(pid: int, period: float = 0.5) -> None:
    """Pool initializer: end this worker process as soon as the process ``pid`` (the main build process) ends.

    The kernel kills the worker when its parent ends (:func:`die_with_parent`): that parent is the fork server,
    which dies with the build process (:func:`servers_die_with_me`), or with the spawn start method the build
    process itself. A watch thread covers the rest (no prctl, a server started elsewhere): it waits on a pidfd of
    ``pid`` (Linux >= 5.3: readable when the process ends, even before it is reaped, and immune to pid reuse),
    else polls whether ``pid`` exists every ``period`` seconds; it cannot act while the worker's main thread holds
    the GIL in C code. The fork server alone would not end the workers: it outlives the build process while any
    worker runs (each worker holds the write end of its 'alive' pipe)."""
    die_with_parent()
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):  # no pidfd (not Linux, old kernel) or ``pid`` already gone
        fd = None

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])
        else:
            while pid_alive(pid):
                time.sleep(period)
        os._exit(1)

    if fd is None and not pid_alive(pid):
        os._exit(1)
    threading.Thread(target=watch, name="m3d2-parent-watch", daemon=True).start()


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (also one of another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_pool(pool: ProcessPoolExecutor, grace: float = GRACE_S) -> None:
    """Shut ``pool`` down within about ``4 * grace`` seconds, whatever its state: finished, broken by a dead
    worker, or left with scans running (the build stopped by an exception). Pending tasks are cancelled; each
    worker gets ``grace`` seconds to exit, then SIGTERM and ``grace`` seconds, then SIGKILL; the pool's manager
    thread gets ``grace`` seconds to finish once the workers are gone. ``shutdown(wait=True)`` has no bound: it
    runs every queued task, and a broken pool's clean-up waits for each worker to exit."""
    workers = list((pool._processes or {}).values())  # shutdown() drops the executor's reference to them
    manager = pool._executor_manager_thread
    pool.shutdown(wait=False, cancel_futures=True)
    for end in (None, BaseProcess.terminate, BaseProcess.kill):
        left = [p for p in workers if p.exitcode is None]
        if end is not None:
            for p in left:
                end(p)
        _join_all(left, grace)
    if manager is not None:
        manager.join(grace)


def _join_all(processes: list[BaseProcess], seconds: float) -> None:
    deadline = time.monotonic() + seconds
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))


def _bind_if_pool_server() -> None:
    """Run on import: in the pool server that the build process is starting (servers_die_with_me), die with it.
    The variable is removed, so the workers forked from the server do not see it."""
    if os.environ.pop(SERVER_PARENT, None) == str(os.getppid()):
        die_with_parent()


_bind_if_pool_server()
