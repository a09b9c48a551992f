"""``torchrun`` support: process-group set-up from the environment, rank helpers (gloo on CPU, nccl on GPU)."""

from __future__ import annotations

import ipaddress
import os
import socket
from dataclasses import dataclass

import torch
import torch.distributed as dist

from bsg.runtime.config import DEVICE_FORMS, is_device_name
from m3d2.errors import InputError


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


DEVICE_HELP = (
    "auto (default): the GPU when this torch sees CUDA (under torchrun the process's LOCAL_RANK GPU), else the "
    "CPU; or cpu, cuda, cuda:N, mps"
)


def add_device_argument(parser) -> None:
    """The ``--device`` flag of a command that runs a model (checked by :func:`resolve_device`)."""
    parser.add_argument("--device", default="auto", metavar="DEVICE", help=DEVICE_HELP)


def resolve_device(name: str, option: str = "--device") -> torch.device:
    """The torch device that ``name`` (one of :data:`~bsg.runtime.config.DEVICE_FORMS`) means on this machine:
    ``auto`` picks CUDA when available (the process's ``LOCAL_RANK`` GPU under torchrun), else the CPU; ``cuda``
    is the ``LOCAL_RANK`` GPU. A device this machine or this torch lacks is an :class:`InputError` naming
    ``option`` as the user gave it (a flag: ``--device cuda``; a config field: ``train.device=cuda``), the value
    and what is available; commands call this before they read data or write files."""
    given = f"{option} {name}" if option.startswith("-") else f"{option}={name}"
    use = f"use {option} " if option.startswith("-") else f"use {option}="
    cuda, mps = torch.cuda.is_available(), torch.backends.mps.is_available()
    count = torch.cuda.device_count() if cuda else 0
    if not is_device_name(name):
        here = ", ".join(["auto", "cpu", *(f"cuda:{i}" for i in range(count)), *(["mps"] if mps else [])])
        raise InputError(f"{given}: unknown device (expected {DEVICE_FORMS}; usable here: {here})")
    if name == "cpu" or (name == "auto" and not cuda):
        return torch.device("cpu")
    if name == "mps":
        if not mps:
            raise InputError(
                f"{given}: this torch sees no MPS (Apple GPU) device (torch {torch.__version__}); {use}cpu or auto"
            )
        return torch.device("mps")
    if not cuda:
        why = (
            f"this torch has no CUDA (torch {torch.__version__})"
            if torch.version.cuda is None
            else f"this torch (built for CUDA {torch.version.cuda}) sees no CUDA device"
        )
        raise InputError(f"{given}: {why}; {use}cpu or auto")
    if name.startswith("cuda:"):
        index = int(name.removeprefix("cuda:"))
        if index >= count:
            raise InputError(f"{given}: this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}")
        return torch.device("cuda", index)
    rank = int(os.environ.get("LOCAL_RANK", "0"))
    if rank >= count:
        raise InputError(
            f"{given}: this process's LOCAL_RANK is {rank} but this machine has {count} CUDA "
            f"device(s); start at most {count} processes per machine (torchrun --nproc_per_node)"
        )
    return torch.device("cuda", rank)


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
