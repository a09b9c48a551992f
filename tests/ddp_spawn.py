"""Gloo process groups in tests that fail instead of hanging: ranks spawned on free loopback ports, each with a
deadline after which it prints every thread's stack and exits, and the parent killing what is left."""

from __future__ import annotations

import faulthandler
import os
import socket
import time

import pytest
import torch.multiprocessing as mp

DEADLINE_S = 300  # a rank's whole life; the two-process tests take under a minute on 2 cores


def free_ports(n: int) -> list[int]:
    """``n`` distinct ports free on 127.0.0.1 now (all bound at once, so they differ)."""
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def join_env(rank: int, world: int, port: int) -> None:
    """The variables torchrun sets, for a group whose master is this machine's loopback address."""
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank)
    )


def _guarded(rank, fn, deadline_s, args):
    faulthandler.dump_traceback_later(deadline_s, exit=True)  # a hung rank shows where, then exits 1
    try:
        fn(rank, *args)
    finally:
        faulthandler.cancel_dump_traceback_later()


def _probe(rank, port):
    import torch
    import torch.distributed as dist

    join_env(rank, 2, port)
    from bsg.runtime.distributed import init_distributed, shutdown

    info = init_distributed(torch.device("cpu"))
    t = torch.ones(1)
    dist.all_reduce(t)
    assert t.item() == 2.0
    shutdown(info)


_GLOO: list[bool] = []


def require_gloo(deadline_s: float = 90) -> None:
    """Skip the calling test when two local processes cannot form a gloo group at all on this machine (the bare
    rendezvous and one all-reduce, through the runtime's own set-up, within ``deadline_s``): a property of the
    machine's network, not of the code under test. Probed once per session."""
    if not _GLOO:
        try:
            spawn(_probe, (free_ports(1)[0],), nprocs=2, deadline_s=deadline_s)
            _GLOO.append(True)
        except BaseException as e:  # noqa: BLE001 - pytest.fail raises an OutcomeException, not an Exception
            _GLOO.append(False)
            print(f"gloo probe failed: {type(e).__name__}: {e}")
    if not _GLOO[0]:
        pytest.skip("two local processes cannot form a gloo group on this machine (probe failed, see stdout)")


def spawn(fn, args: tuple, nprocs: int, deadline_s: float = DEADLINE_S) -> None:
    """``mp.spawn(fn, args, nprocs)`` that raises when a rank fails and fails the test when the ranks are not done
    within ``deadline_s`` (their stacks are on stderr), never leaving a process behind."""
    ctx = mp.spawn(_guarded, args=(fn, deadline_s, args), nprocs=nprocs, join=False)
    end = time.monotonic() + deadline_s + 30
    try:
        while not ctx.join(timeout=1.0):
            if time.monotonic() > end:
                pytest.fail(f"{nprocs} gloo ranks still running after {deadline_s + 30:.0f} s (stacks on stderr)")
    finally:
        for p in ctx.processes:
            if p.is_alive():
                p.kill()
            p.join(5)
