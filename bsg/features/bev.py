"""The BEV feature store: B_t (bev_h * bev_w, D) of every viewpoint, what ``bsg extract-bev`` writes.

A :class:`~bsg.features.store.MemmapStore` of kind ``bev`` with one shared array::

    cell_centres.npy   (Q, 2) float32 ego-frame (x, y) of the grid cells in metres, the same for every viewpoint
                       (the ego frame is world-aligned; cell i = h * bev_w + w: row h along y, column w along x)

``meta.json`` adds the grid (bev_h, bev_w, x_range, y_range), the detector's config and git revision.
Size per viewpoint: Q * D * itemsize bytes (11 * 11 * 256 * 2 = 61,952 B = 60.5 KiB in float16; twice that
in float32).
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np

from bsg.features.store import MemmapStore, write_store
from m3d2.errors import FormatError


def write_bev_store(
    root: str | os.PathLike,
    keys: list[tuple[str, str]],
    batches: Iterable[np.ndarray],
    cell_centres: np.ndarray,
    dtype: str,
    meta: dict,
) -> None:
    """Stream ``batches`` of (b, Q, D) features, in the order of ``keys``, into a BEV store at ``root``."""
    q = int(cell_centres.shape[0])

    def checked():
        for batch in batches:
            if batch.ndim != 3 or batch.shape[1] != q:
                raise ValueError(f"BEV batch of shape {batch.shape}, expected (b, {q}, D)")
            yield batch

    write_store(root, "bev", keys, checked(), dtype, meta, {"cell_centres": cell_centres})


class BevStore(MemmapStore):
    """``store.get(scan, viewpoint)`` is a read-only (Q, D) view; ``cell_centres`` (Q, 2) ego metres."""

    kind, label = "bev", "BEV"
    shared_names = ("cell_centres",)
    writer = "bsg extract-bev"

    def __init__(self, root: str | os.PathLike):
        super().__init__(root)
        self.cell_centres = self.shared["cell_centres"]
        if self.cell_centres.ndim != 2 or self.cell_centres.shape[1] != 2:
            raise FormatError(self.root / "cell_centres.npy", None, "shape", "(Q, 2) cell centres",
                              tuple(self.cell_centres.shape))
        q = self.cell_centres.shape[0]
        if self.features.ndim != 3 or self.features.shape[1] != q:
            raise FormatError(self.root / "features.npy", None, "shape", f"(V, {q}, D) to match cell_centres.npy",
                              tuple(self.features.shape))
        grid = self.meta.get("grid")
        if grid is not None:
            try:
                cells = int(grid["bev_h"]) * int(grid["bev_w"])
            except (TypeError, KeyError, ValueError):
                raise FormatError(self.root / "meta.json", None, "grid", "bev_h and bev_w", grid) from None
            if cells != q:
                raise FormatError(self.root / "meta.json", None, "grid", f"bev_h x bev_w = {q} cells as in "
                                  f"cell_centres.npy (write it again with '{self.writer}')", grid)

    @property
    def grid(self) -> tuple[int, int]:
        """(bev_h, bev_w) of the grid."""
        g = self.meta.get("grid", {})
        return int(g["bev_h"]), int(g["bev_w"])
