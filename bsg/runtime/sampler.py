"""The resumable distributed sample order shared by the training loops."""

from __future__ import annotations

import torch
from torch.utils.data import Sampler


class ResumableSampler(Sampler[int]):
    """DistributedSampler's order (a permutation per ``seed + epoch``, padded by wrap-around to a multiple of
    ``world``, rank ``r`` taking every ``world``-th index from ``r``) that can start part-way through an
    epoch, so a resumed run sees exactly the samples an uninterrupted one would."""

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1, shuffle: bool = True):
        self.n, self.seed, self.rank, self.world, self.shuffle = n, seed, rank, world, shuffle
        self.per_rank = -(-n // world)
        self.epoch, self.start = 0, 0

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        self.epoch, self.start = epoch, start

    def __iter__(self):
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed + self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        order = (order * (-(-self.per_rank * self.world // max(self.n, 1))))[: self.per_rank * self.world]
        return iter(order[self.rank :: self.world][self.start :])

    def __len__(self) -> int:
        return self.per_rank - self.start
