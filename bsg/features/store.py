"""Memory-mapped per-viewpoint feature stores: one array per ``(scan, viewpoint)``, O(1) lookup, streamed writes.

Layout of a store folder::

    features.npy     (V, *shape) float16 or float32; row v = viewpoint v of the index (np.load(mmap_mode="r"))
    index.parquet    scan (str), viewpoint (str), row (int64), sorted as the writer was given the keys
    meta.json        kind (bev | pano | ...), shape, dtype, bytes_per_viewpoint, and what wrote it
    <name>.npy       arrays shared by every viewpoint that the kind needs (the BEV cell centres, the view angles)

:func:`write_store` writes it (the features stream batch by batch, so a store larger than memory can be written;
the whole folder replaces the old store in one step), :class:`MemmapStore` reads it and implements the
:class:`~bsg.features.base.FeatureStore` protocol; opening a store checks ``meta.json`` against the arrays (shape,
dtype, rows), so a store mixed by hand or by a crash is an error naming the file and field, not a wrong shape deep in
a model. Nothing inside a store is an absolute path, so a store folder can be moved or copied to another machine.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bsg.features.folder import replacing_folder
from m3d2.errors import FormatError, InputError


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

    ``shared`` arrays are saved as ``<name>.npy``. The whole store is written into a temporary folder beside
    ``root`` and replaces it in one step (:func:`~bsg.features.folder.replacing_folder`): a reader sees the old
    store or the new one, never a mix. Returns meta.
    """
    n, written, shape = len(keys), 0, None
    with replacing_folder(root) as tmp:
        with open(tmp / "features.npy", "wb") as f:
            for batch in batches:
                batch = np.ascontiguousarray(batch, dtype=dtype)
                if shape is None:
                    shape = (n, *batch.shape[1:])
                    header = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
                              "shape": shape}
                    np.lib.format.write_array_header_1_0(f, header)
                if batch.shape[1:] != shape[1:]:
                    raise ValueError(f"{kind} batch of shape {batch.shape}, expected (b, "
                                     f"{', '.join(map(str, shape[1:]))})")
                f.write(batch.tobytes())
                written += len(batch)
        if written != n:
            raise ValueError(f"{written} {kind} rows written for {n} keys")
        write_index(tmp, keys)
        for name, array in (shared or {}).items():
            np.save(tmp / f"{name}.npy", np.asarray(array, dtype=np.float32))
        per = int(np.prod(shape[1:])) * np.dtype(dtype).itemsize
        info = {"kind": kind, "shape": list(shape), "dtype": np.dtype(dtype).name, "bytes_per_viewpoint": per, **meta}
        (tmp / "meta.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return info


def write_index(folder: Path, keys: list[tuple[str, str]]) -> None:
    """``index.parquet``: scan, viewpoint and row ``i`` of each key, in the order given."""
    index = pa.table({"scan": [k[0] for k in keys], "viewpoint": [k[1] for k in keys],
                      "row": pa.array(np.arange(len(keys), dtype=np.int64))})
    pq.write_table(index, folder / "index.parquet")


def read_meta(root: Path) -> dict:
    """``meta.json`` of a store folder as a dict; FormatError when it is not a JSON object."""
    path = root / "meta.json"
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise FormatError(path, None, "json", "a JSON object", type(e).__name__) from None
    if not isinstance(meta, dict):
        raise FormatError(path, None, "json", "a JSON object", type(meta).__name__)
    return meta


def load_array(path: Path, mmap: bool = True) -> np.ndarray:
    """A ``.npy`` array of a store (memory-mapped unless ``mmap`` is False); FormatError when it is not one."""
    try:
        return np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except Exception as e:  # numpy's header parser lets its tokenizer's errors through (TokenError, SyntaxError, ...)
        raise FormatError(path, None, "array", "a .npy array", (str(e).splitlines() or [type(e).__name__])[0]) from None


def read_index(root: Path, rows: int | None = None) -> dict[tuple[str, str], int]:
    """``index.parquet`` of a store: (scan, viewpoint) -> row; every row in ``0..rows - 1`` and every key once."""
    path = root / "index.parquet"
    try:
        table = pq.read_table(path, columns=["scan", "viewpoint", "row"])
    except (pa.ArrowException, OSError, KeyError, ValueError) as e:
        raise FormatError(path, None, "table", "a Parquet table of scan, viewpoint, row",
                          (str(e).splitlines() or [type(e).__name__])[0]) from None
    for name, ok in (("scan", pa.types.is_string), ("viewpoint", pa.types.is_string), ("row", pa.types.is_integer)):
        column = table.column(name)
        if not ok(column.type) or column.null_count:
            raise FormatError(path, None, name, "a string column without nulls" if name != "row" else
                              "an integer column without nulls", str(column.type))
    try:
        index = table.to_pydict()
    except (pa.ArrowException, UnicodeDecodeError, ValueError) as e:  # e.g. a string column of non-UTF-8 bytes
        raise FormatError(path, None, "table", "a Parquet table of scan, viewpoint, row", type(e).__name__) from None
    out = {(sc, v): r for sc, v, r in zip(index["scan"], index["viewpoint"], index["row"])}
    if len(out) != table.num_rows:
        raise FormatError(path, None, "scan, viewpoint", "every key once", f"{table.num_rows - len(out)} repeated")
    if rows is not None and table.num_rows and not (0 <= min(index["row"]) and max(index["row"]) < rows):
        raise FormatError(path, None, "row", f"rows 0..{rows - 1} of features.npy",
                          f"{min(index['row'])}..{max(index['row'])}")
    return out


def check_meta(root: Path, meta: dict, features: np.ndarray, writer: str) -> None:
    """``meta.json``'s shape and dtype (where recorded) against ``features.npy``: a mismatch is a mixed store."""
    found = {"shape": list(features.shape), "dtype": features.dtype.name}
    for field, value in found.items():
        if field in meta and meta[field] != value:
            raise FormatError(root / "meta.json", None, field, f"{value} as in features.npy (a store mixed from two "
                              f"writes: write it again with '{writer}')", meta[field])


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
        self.meta = read_meta(self.root)
        found = self.meta.get("kind", "bev")  # stores written before kinds existed are BEV stores
        if self.kind is not None and found != self.kind:
            raise InputError(f"{self.root}: a store of kind {found}, expected kind {self.kind} "
                             f"(written by '{self.writer}')")
        self.features = load_array(self.root / "features.npy")
        if self.features.ndim < 2 or self.features.dtype.kind != "f":
            raise FormatError(self.root / "features.npy", None, "array", "(V, ...) rows of float features",
                              f"{self.features.dtype.name} {tuple(self.features.shape)}")
        check_meta(self.root, self.meta, self.features, self.writer)
        self.shared = {n: load_array(self.root / f"{n}.npy", mmap=False) for n in self.shared_names}
        self._rows = read_index(self.root, self.features.shape[0])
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
