"""The object store (REVERIE): per viewpoint its candidate objects, each a pooled feature plus id, direction, class.

A viewpoint has any number of objects (0 included), so the layout is ragged: the objects of every viewpoint are
concatenated in the order of the index, and ``offsets`` delimits each viewpoint's slice::

    features.npy     (M, D) float16 or float32, one row per object (np.load(mmap_mode="r"))
    offsets.npy      (N + 1,) int64: the objects of index row r are rows offsets[r]:offsets[r + 1]
    object_ids.npy   (M,) int64 the .house object index (REVERIE's objId, the BBoxes.json key)
    angles.npy       (M, 2) float32 [heading, elevation] of the box centre seen from the viewpoint, radians, world
                     frame, simulator convention (:mod:`bsg.features.pano`)
    class_ids.npy    (M,) int64 annotations/classes.csv ids, or -1 (:data:`NOT_A_CLASS`) for an object of none of
                     the 17 classes (``--candidates bboxes`` keeps every category); no other negative id
    index.parquet    scan, viewpoint, row (as :mod:`bsg.features.store`)
    meta.json        kind "objects", shape [M, D], dtype, objects, bytes_per_object, and what wrote it (written last;
                     ``bsg extract-objects`` records ``candidates``: "build" or "bboxes", with ``bboxes`` the file)

``bsg extract-objects`` writes it (:mod:`bsg.writers.objects`). Size: (D * itemsize + 28) bytes per object
plus 8 per viewpoint.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bsg.features.folder import replacing_folder
from bsg.features.store import KeyedStore, check_meta, load_array, read_index, read_meta, write_index
from m3d2.errors import FormatError, InputError

KIND = "objects"
NOT_A_CLASS = -1  # class id of an object whose category is none of the 17 classes of annotations/classes.csv
_ARRAYS = ("offsets", "object_ids", "angles", "class_ids")


@dataclass(frozen=True)
class ViewpointObjects:
    """The objects of one viewpoint: ``features`` (n, D), ``object_ids`` (n,) int64, ``angles`` (n, 2) float32,
    ``class_ids`` (n,) int64 (>= 0, or :data:`NOT_A_CLASS`); n may be 0."""

    features: np.ndarray
    object_ids: np.ndarray
    angles: np.ndarray
    class_ids: np.ndarray


def write_object_store(
    root: str | os.PathLike,
    keys: list[tuple[str, str]],
    items: Iterable[ViewpointObjects],
    dtype: str,
    meta: dict,
) -> dict:
    """Stream one :class:`ViewpointObjects` per key (in the order of ``keys``) into an object store at ``root``.

    The whole store is written into a temporary folder beside ``root`` and replaces it in one step
    (:func:`~bsg.features.folder.replacing_folder`). Returns meta.
    """
    with replacing_folder(root) as tmp:
        counts, ids, angles, classes, width = _stream_features(tmp, items, dtype)
        if len(counts) != len(keys):
            raise ValueError(f"{len(counts)} viewpoints of objects written for {len(keys)} keys")
        arrays = {
            "offsets": np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            "object_ids": np.concatenate(ids),
            "angles": np.concatenate(angles).reshape(-1, 2),
            "class_ids": np.concatenate(classes),
        }
        for name, array in arrays.items():
            np.save(tmp / f"{name}.npy", array)
        write_index(tmp, keys)
        m = int(sum(counts))
        info = {"kind": KIND, "shape": [m, width], "dtype": np.dtype(dtype).name, "objects": m,
                "bytes_per_object": width * np.dtype(dtype).itemsize + 28, **meta}
        (tmp / "meta.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return info


def _stream_features(folder: Path, items: Iterable[ViewpointObjects], dtype: str):
    """Write ``folder/features.npy`` from the items' features; (counts, ids, angles, classes, width) of the items.

    The features stream to a temporary file first (their count is known only at the end)."""
    counts, ids, angles, classes, width = [], [], [], [], None
    with tempfile.TemporaryFile(dir=folder, prefix=".features.", suffix=".raw") as raw:
        for item in items:
            f = np.ascontiguousarray(item.features, dtype=dtype)
            n = len(f)
            if f.ndim != 2 or (width is not None and f.shape[1] != width):
                raise ValueError(f"object features of shape {f.shape}, expected (n, {width or 'D'})")
            width = f.shape[1] if width is None else width
            for name, a, shape in (("object_ids", item.object_ids, (n,)), ("angles", item.angles, (n, 2)),
                                   ("class_ids", item.class_ids, (n,))):
                if np.shape(a) != shape:
                    raise ValueError(f"object {name} of shape {np.shape(a)}, expected {shape}")
            if n and np.min(item.class_ids) < NOT_A_CLASS:
                raise ValueError(f"object class id {int(np.min(item.class_ids))}: expected >= 0 or {NOT_A_CLASS} "
                                 "(none of the 17 classes)")
            raw.write(f.tobytes())
            counts.append(n)
            ids.append(np.asarray(item.object_ids, dtype=np.int64))
            angles.append(np.asarray(item.angles, dtype=np.float32))
            classes.append(np.asarray(item.class_ids, dtype=np.int64))
        if width is None:
            raise ValueError("no viewpoints to write")
        raw.seek(0)
        with open(folder / "features.npy", "wb") as out:
            header = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
                      "shape": (int(sum(counts)), width)}
            np.lib.format.write_array_header_1_0(out, header)
            while chunk := raw.read(1 << 24):
                out.write(chunk)
    return counts, ids, angles, classes, width


class ObjectStore(KeyedStore):
    """Read an object store: ``get(scan, vp)`` -> read-only (n, D) features (n may be 0);
    ``objects(scan, vp)`` -> (object_ids (n,) int64, angles (n, 2) float32, class_ids (n,) int64)."""

    label, writer = "object", "bsg extract-objects"

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        for name in ("features.npy", "index.parquet", "meta.json", *(f"{a}.npy" for a in _ARRAYS)):
            if not (self.root / name).is_file():
                raise InputError(f"{self.root}: not an {self.label} store (missing {name}; write one "
                                 f"with '{self.writer}')")
        self.meta = read_meta(self.root)
        if self.meta.get("kind") != KIND:
            raise InputError(f"{self.root}: a {self.meta.get('kind')} store, expected an {KIND} store "
                             f"(written by '{self.writer}')")
        self.features = load_array(self.root / "features.npy")
        if self.features.ndim != 2 or self.features.dtype.kind != "f":
            raise FormatError(self.root / "features.npy", None, "array", "(M, D) rows of float features",
                              f"{self.features.dtype.name} {tuple(self.features.shape)}")
        check_meta(self.root, self.meta, self.features, self.writer)
        a = {name: load_array(self.root / f"{name}.npy") for name in _ARRAYS}
        self.offsets, self.object_ids, self.object_angles, self.class_ids = (a[n] for n in _ARRAYS)
        m = self.features.shape[0]
        if (self.offsets.ndim != 1 or len(self.offsets) == 0 or self.offsets.dtype.kind not in "iu"
                or self.class_ids.dtype.kind not in "iu" or self.offsets[0] != 0 or np.any(np.diff(self.offsets) < 0)):
            raise FormatError(self.root / "offsets.npy", None, "array", "(N + 1,) non-decreasing integer offsets "
                              "from 0, and integer class ids", f"{self.offsets.dtype.name} {tuple(self.offsets.shape)}")
        self._rows = read_index(self.root, len(self.offsets) - 1)
        if (self.offsets.ndim != 1 or len(self.offsets) != len(self._rows) + 1 or self.offsets[-1] != m
                or self.object_ids.shape != (m,) or self.object_angles.shape != (m, 2) or self.class_ids.shape != (m,)):
            raise FormatError(self.root, None, "arrays", f"offsets ({len(self._rows) + 1},) ending at the "
                              f"{m} feature rows, and object_ids / angles / class_ids of {m} rows")
        if m and int(np.min(self.class_ids)) < NOT_A_CLASS:
            raise FormatError(self.root, None, "class_ids", f">= 0, or {NOT_A_CLASS} for none of the 17 classes",
                              int(np.min(self.class_ids)))

    def _slice(self, scan: str, viewpoint: str) -> slice:
        try:
            r = self._rows[(scan, viewpoint)]
        except KeyError:
            raise InputError(f"{self.root}: no {self.label} features for scan/viewpoint {scan}/{viewpoint}") from None
        return slice(int(self.offsets[r]), int(self.offsets[r + 1]))

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        return self.features[self._slice(scan, viewpoint)]

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        return self.get(*key)

    def objects(self, scan: str, viewpoint: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sl = self._slice(scan, viewpoint)
        return np.asarray(self.object_ids[sl]), np.asarray(self.object_angles[sl]), np.asarray(self.class_ids[sl])
