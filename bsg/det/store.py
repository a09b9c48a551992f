"""The BEV feature store: B_t (bev_h * bev_w, D) of every viewpoint, memory-mapped, O(1) lookup by key.

Layout of a store folder::

    features.npy       (V, Q, D) float16 or float32, row v = viewpoint v of the index (np.load(mmap_mode="r"))
    index.parquet      scan (str), viewpoint (str), row (int64), sorted by (scan, viewpoint)
    cell_centres.npy   (Q, 2) float32 ego-frame (x, y) of the grid cells in metres, the same for every viewpoint
                       (the ego frame is world-aligned; cell i = h * bev_w + w, see bsg.det.projection)
    meta.json          shape, dtype, grid (bev_h, bev_w, x_range, y_range), checkpoint path, config, git revision

Size per viewpoint: Q * D * itemsize bytes (11 * 11 * 256 * 2 = 61,952 B = 60.5 KiB in float16; twice that
in float32).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import atomic_write, write_text_atomic


def write_bev_store(
    root: str | os.PathLike,
    keys: list[tuple[str, str]],
    batches: Iterable[np.ndarray],
    cell_centres: np.ndarray,
    dtype: str,
    meta: dict,
) -> None:
    """Stream ``batches`` of (b, Q, D) features, in the order of ``keys``, into a store at ``root``.

    ``features.npy`` is written through one atomic rename once every row is there; the index and metadata
    follow, each atomically.
    """
    root = Path(root)
    Q, n = int(cell_centres.shape[0]), len(keys)
    written, shape = 0, None
    with atomic_write(root / "features.npy", "wb") as f:
        for batch in batches:
            batch = np.ascontiguousarray(batch, dtype=dtype)
            if shape is None:
                shape = (n, Q, int(batch.shape[2]))
                header = {
                    "descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
                    "fortran_order": False,
                    "shape": shape,
                }
                np.lib.format.write_array_header_1_0(f, header)
            if batch.shape[1:] != shape[1:]:
                raise ValueError(f"BEV batch of shape {batch.shape}, expected (b, {Q}, {shape[2]})")
            f.write(batch.tobytes())
            written += len(batch)
        if written != n:
            raise ValueError(f"{written} BEV rows written for {n} keys")
    index = pa.table(
        {"scan": [k[0] for k in keys], "viewpoint": [k[1] for k in keys], "row": pa.array(np.arange(n, dtype=np.int64))}
    )
    with atomic_write(root / "index.parquet", "wb") as f:
        pq.write_table(index, f)
    with atomic_write(root / "cell_centres.npy", "wb") as f:
        np.save(f, np.asarray(cell_centres, dtype=np.float32))
    info = {
        "shape": list(shape),
        "dtype": np.dtype(dtype).name,
        "bytes_per_viewpoint": shape[1] * shape[2] * np.dtype(dtype).itemsize,
        **meta,
    }
    write_text_atomic(root / "meta.json", json.dumps(info, indent=2, sort_keys=True) + "\n")


class BevStore:
    """Read a store written by :func:`write_bev_store`: ``store[scan, viewpoint]`` is a read-only (Q, D) view
    of the memory-mapped features (nothing is read until used); ``cell_centres`` is (Q, 2) ego metres."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        for name in ("features.npy", "index.parquet", "cell_centres.npy", "meta.json"):
            if not (self.root / name).is_file():
                raise InputError(f"{self.root}: not a BEV store (missing {name}; write one with 'bsg extract-bev')")
        self.meta = json.loads((self.root / "meta.json").read_text())
        self.features = np.load(self.root / "features.npy", mmap_mode="r")  # (V, Q, D)
        self.cell_centres = np.load(self.root / "cell_centres.npy")
        index = pq.read_table(self.root / "index.parquet").to_pydict()
        self._rows = {(s, v): r for s, v, r in zip(index["scan"], index["viewpoint"], index["row"])}
        if len(self._rows) != self.features.shape[0] or self.features.shape[1] != self.cell_centres.shape[0]:
            raise FormatError(self.root / "index.parquet", None, "row", f"{self.features.shape[0]} unique keys")

    def __len__(self) -> int:
        return len(self._rows)

    def __contains__(self, key) -> bool:
        return tuple(key) in self._rows

    def keys(self) -> list[tuple[str, str]]:
        return list(self._rows)

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        try:
            return self.features[self._rows[tuple(key)]]
        except KeyError:
            raise InputError(f"{self.root}: no BEV features for scan/viewpoint {key[0]}/{key[1]}") from None
