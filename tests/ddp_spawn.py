"""Gloo process groups in tests that fail instead of hanging: ranks spawned on free loopback ports, each with a
deadline after which it prints every thread's stack and exits, and the parent killing what is left."""

from __future__ import annotations

import faulthandler
import functools
import os
import socket
import time

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from bsg.runtime.distributed import init_distributed, shutdown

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
    join_env(rank, 2, port)
    info = init_distributed(torch.device("cpu"))
    t = torch.ones(1)
    dist.all_reduce(t)
    assert t.item() == 2.0
    shutdown(info)


@functools.cache
def gloo_works(deadline_s: float = 90) -> bool:
    """Whether two local processes form a gloo group on this machine (the bare rendezvous and one all-reduce,
    through the runtime's own set-up, within ``deadline_s``): a property of the machine's network, probed once."""
    try:
        spawn(_probe, (free_ports(1)[0],), nprocs=2, deadline_s=deadline_s)
        return True
    except (Exception, pytest.fail.Exception) as e:  # pytest.fail's exception is not an Exception
        print(f"gloo probe failed: {type(e).__name__}: {e}")
        return False


def require_gloo() -> None:
    """Skip the calling test where :func:`gloo_works` is false, instead of failing on the machine's network."""
    if not gloo_works():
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
