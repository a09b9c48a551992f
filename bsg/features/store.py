"""Memory-mapped per-viewpoint feature stores: one array per ``(scan, viewpoint)``, O(1) lookup, streamed writes.

Layout of a store folder::

    features.npy     (V, *shape) float16 or float32; row v = viewpoint v of the index (np.load(mmap_mode="r"))
    index.parquet    scan (str), viewpoint (str), row (int64), sorted as the writer was given the keys
    meta.json        kind (bev | pano | ...), shape, dtype, bytes_per_viewpoint, and what wrote it
    <name>.npy       arrays shared by every viewpoint that the kind needs (the BEV cell centres, the view angles)

:func:`write_store` writes it (every file atomically; the features stream batch by batch, so a store larger than
memory can be written), :class:`MemmapStore` reads it and implements the :class:`~bsg.features.base.FeatureStore`
protocol. Nothing inside a store is an absolute path, so a store folder can be moved or copied to another machine.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import atomic_write, write_text_atomic


def write_store(
    root: str | os.PathLike,
    kind: str,
    keys: list[tuple[str, str]],
    batches: Iterable[np.ndarray],
    dtype: str,
    meta: dict,
    shared: Mapping[str, np.ndarray] | None = None,
) -> dict:
    """Stream ``batches`` of (b, *shape) features, in the order of ``keys``, into a store at ``root``.

    ``shared`` arrays are saved as ``<name>.npy``. ``features.npy`` is renamed into place once every row is there;
    the index, the shared arrays and ``meta.json`` (last: its presence marks a complete store) follow. Returns meta.
    """
    root = Path(root)
    n, written, shape = len(keys), 0, None
    with atomic_write(root / "features.npy", "wb") as f:
        for batch in batches:
            batch = np.ascontiguousarray(batch, dtype=dtype)
            if shape is None:
                shape = (n, *batch.shape[1:])
                header = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
                          "shape": shape}
                np.lib.format.write_array_header_1_0(f, header)
            if batch.shape[1:] != shape[1:]:
                raise ValueError(f"{kind} batch of shape {batch.shape}, expected (b, {', '.join(map(str, shape[1:]))})")
            f.write(batch.tobytes())
            written += len(batch)
        if written != n:
            raise ValueError(f"{written} {kind} rows written for {n} keys")
    index = pa.table({"scan": [k[0] for k in keys], "viewpoint": [k[1] for k in keys],
                      "row": pa.array(np.arange(n, dtype=np.int64))})
    with atomic_write(root / "index.parquet", "wb") as f:
        pq.write_table(index, f)
    for name, array in (shared or {}).items():
        with atomic_write(root / f"{name}.npy", "wb") as f:
            np.save(f, np.asarray(array, dtype=np.float32))
    per = int(np.prod(shape[1:])) * np.dtype(dtype).itemsize
    info = {"kind": kind, "shape": list(shape), "dtype": np.dtype(dtype).name, "bytes_per_viewpoint": per, **meta}
    write_text_atomic(root / "meta.json", json.dumps(info, indent=2, sort_keys=True) + "\n")
    return info


def read_index(root: Path) -> dict[tuple[str, str], int]:
    """``index.parquet`` of a store: (scan, viewpoint) -> row."""
    index = pq.read_table(root / "index.parquet").to_pydict()
    return {(sc, v): r for sc, v, r in zip(index["scan"], index["viewpoint"], index["row"])}


class KeyedStore:
    """What every store answers from its key index ``self._rows`` and its ``self.features`` array."""

    _rows: dict[tuple[str, str], int]
    features: np.ndarray

    @property
    def feature_shape(self) -> tuple[int, ...]:
        return tuple(self.features.shape[1:])

    def __len__(self) -> int:
        return len(self._rows)

    def __contains__(self, key) -> bool:
        return tuple(key) in self._rows

    def keys(self) -> list[tuple[str, str]]:
        return list(self._rows)


class MemmapStore(KeyedStore):
    """Read a store written by :func:`write_store`: ``store.get(scan, viewpoint)`` (or ``store[scan, viewpoint]``)
    is a read-only view of the memory-mapped row (nothing is read until used).

    ``kind`` (when given) must match the store's; ``shared`` names the ``<name>.npy`` arrays the kind needs,
    loaded into ``self.shared``.
    """

    kind: str | None = None
    label = "feature"  # how messages name the kind
    shared_names: tuple[str, ...] = ()
    writer = "bsg"

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        needed = ("features.npy", "index.parquet", "meta.json") + tuple(f"{n}.npy" for n in self.shared_names)
        for name in needed:
            if not (self.root / name).is_file():
                raise InputError(f"{self.root}: not a {self.label} store (missing {name}; write one "
                                 f"with '{self.writer}')")
        self.meta = json.loads((self.root / "meta.json").read_text())
        found = self.meta.get("kind", "bev")  # stores written before kinds existed are BEV stores
        if self.kind is not None and found != self.kind:
            raise InputError(f"{self.root}: a store of kind {found}, expected kind {self.kind} "
                             f"(written by '{self.writer}')")
        self.features = np.load(self.root / "features.npy", mmap_mode="r")
        self.shared = {n: np.load(self.root / f"{n}.npy") for n in self.shared_names}
        self._rows = read_index(self.root)
        if len(self._rows) != self.features.shape[0]:
            raise FormatError(self.root / "index.parquet", None, "row", f"{self.features.shape[0]} unique keys",
                              len(self._rows))

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        try:
            return self.features[self._rows[(scan, viewpoint)]]
        except KeyError:
            raise InputError(f"{self.root}: no {self.label} features for scan/viewpoint {scan}/{viewpoint}") from None

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        return self.get(*key)
