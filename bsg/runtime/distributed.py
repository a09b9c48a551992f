"""``torchrun`` support: process-group set-up from the environment, rank helpers (gloo on CPU, nccl on GPU)."""

from __future__ import annotations

import ipaddress
import os
import socket
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    rank: int
    world: int
    local_rank: int

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device: torch.device) -> DistInfo:
    """Join the process group that ``torchrun`` describes (``WORLD_SIZE`` > 1 in the environment); a single
    process otherwise. The backend is nccl for CUDA devices, gloo for the CPU."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo(0, 1, 0)
    if not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if backend == "gloo" and "GLOO_SOCKET_IFNAME" not in os.environ:
            loopback = loopback_interface(os.environ.get("MASTER_ADDR", ""))
            if loopback:
                os.environ["GLOO_SOCKET_IFNAME"] = loopback
        dist.init_process_group(backend=backend)
    return DistInfo(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def loopback_interface(master_addr: str) -> str | None:
    """The loopback interface's name when ``master_addr`` is a loopback address, else None. Gloo otherwise talks
    over the interface this host's name resolves to, which in a container can be one whose connections to itself
    never complete (the ranks then wait for each other forever); a loopback master puts every rank on this host."""
    try:
        is_loopback = master_addr == "localhost" or ipaddress.ip_address(master_addr).is_loopback
    except ValueError:
        return None
    if not is_loopback:
        return None
    names = [name for _, name in socket.if_nameindex()]
    return next((n for n in names if n in ("lo", "lo0")), None)


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when available (the process's ``LOCAL_RANK`` GPU under torchrun), else the CPU."""
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))


def barrier(info: DistInfo) -> None:
    if info.world > 1:
        dist.barrier()


def mean_over_ranks(values: dict[str, float], info: DistInfo) -> dict[str, float]:
    """Average scalar logs over the processes (identity for one process)."""
    if info.world == 1 or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64)
    dist.all_reduce(t)
    return {k: float(v) / info.world for k, v in zip(keys, t.tolist())}


def shutdown(info: DistInfo) -> None:
    if info.world > 1 and dist.is_initialized():
        dist.destroy_process_group()
