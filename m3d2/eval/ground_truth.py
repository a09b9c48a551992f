"""Read and check the ground truth of one split of a build.

A build folder holds the Parquet datasets ``viewpoints/`` (scan, viewpoint, ...) and ``boxes/`` (scan,
viewpoint, class_name, cx, cy, cz, dx, dy, dz, yaw, ...), both hive-partitioned by ``split`` (see the
builder). Boxes are in the ego frame of their viewpoint in the :mod:`m3d2.geometry` convention.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds

from m3d2.annotations import class_names
from m3d2.errors import FormatError, InputError
from m3d2.eval.checksums import checksum_record
from m3d2.shards.schema import BOX_COLUMNS


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The viewpoints and boxes of one split of a build.

    ``scans``, ``viewpoints`` (V,) name every viewpoint of the split (with or without boxes);
    ``box_viewpoint`` (N,) indexes them; ``class_name`` (N,); ``boxes`` (N, 7) ego frame of their viewpoint.
    ``record`` holds the input paths and checksums (of the whole tables, all splits).
    """

    split: str
    scans: np.ndarray
    viewpoints: np.ndarray
    box_viewpoint: np.ndarray
    class_name: np.ndarray
    boxes: np.ndarray
    record: dict = field(default_factory=dict)

    @functools.cached_property
    def viewpoint_index(self) -> dict[tuple[str, str], int]:
        """``(scan, viewpoint) -> index`` into ``scans`` / ``viewpoints``."""
        return {key: i for i, key in enumerate(zip(self.scans.tolist(), self.viewpoints.tolist()))}


def _dataset(root: Path, table: str, columns: tuple[str, ...]) -> ds.Dataset:
    folder = root / table
    if not folder.is_dir():
        raise InputError(f"{root} is not a build folder: missing {table}/ (Parquet dataset partitioned by split)")
    dataset = ds.dataset(folder, format="parquet", partitioning="hive")
    if dataset.files:
        for c in (*columns, "split"):
            if c not in dataset.schema.names:
                raise FormatError(folder, None, c, f"a column of the {table} table")
    return dataset


def _read_split(dataset: ds.Dataset, columns: tuple[str, ...], split: str) -> pa.Table:
    if not dataset.files:
        return pa.table({c: pa.array([], pa.string()) for c in columns})
    return dataset.to_table(columns=list(columns), filter=ds.field("split") == split)


def load_ground_truth(root: str | os.PathLike, split: str) -> GroundTruth:
    """Read and check the viewpoints and boxes of ``split`` from the build folder ``root``.

    Raises InputError for a missing folder or an unknown split, FormatError for a missing column, a repeated
    viewpoint, a box of an unknown class or viewpoint, a non-finite box or a size <= 0.
    """
    root = Path(root)
    vp_ds = _dataset(root, "viewpoints", ("scan", "viewpoint"))
    box_ds = _dataset(root, "boxes", ("scan", "viewpoint", "class_name", *BOX_COLUMNS))
    splits = sorted(set(vp_ds.to_table(columns=["split"])["split"].to_pylist())) if vp_ds.files else []
    if split not in splits:
        raise InputError(f"split '{split}' has no viewpoints in {root} (available: {', '.join(splits) or 'none'})")

    vps = _read_split(vp_ds, ("scan", "viewpoint"), split)
    scans = np.asarray(vps["scan"].to_pylist(), dtype=object)
    viewpoints = np.asarray(vps["viewpoint"].to_pylist(), dtype=object)
    keys = list(zip(scans.tolist(), viewpoints.tolist()))
    index = {k: i for i, k in enumerate(keys)}
    if len(index) != len(keys):
        dup = next(k for i, k in enumerate(keys) if index[k] != i)
        raise FormatError(root / "viewpoints", None, "viewpoint", "each (scan, viewpoint) once", "/".join(dup))

    boxes_table = _read_split(box_ds, ("scan", "viewpoint", "class_name", *BOX_COLUMNS), split)
    n = boxes_table.num_rows
    boxes = np.stack([boxes_table[c].to_numpy().astype(np.float64) for c in BOX_COLUMNS], 1) if n else np.zeros((0, 7))
    names = np.asarray(boxes_table["class_name"].to_pylist(), dtype=object)
    box_scan, box_vp = boxes_table["scan"].to_pylist(), boxes_table["viewpoint"].to_pylist()
    box_viewpoint = np.fromiter((index.get(k, -1) for k in zip(box_scan, box_vp)), np.int64, n)

    where = root / "boxes"
    known = set(class_names())
    bad = [i for i, c in enumerate(names.tolist()) if c not in known]
    if bad:
        raise FormatError(where, None, "class_name", "a name from annotations/classes.csv", names[bad[0]])
    if (box_viewpoint < 0).any():
        i = int(np.argmax(box_viewpoint < 0))
        raise FormatError(where, None, "viewpoint", f"a viewpoint of split '{split}'", f"{box_scan[i]}/{box_vp[i]}")
    if not np.isfinite(boxes).all():
        i = int(np.argmax(~np.isfinite(boxes).all(1)))
        raise FormatError(where, None, "cx..yaw", "finite numbers", boxes[i].tolist())
    if (boxes[:, 3:6] <= 0).any():
        i = int(np.argmax((boxes[:, 3:6] <= 0).any(1)))
        raise FormatError(where, None, "dx, dy, dz", "sizes > 0", boxes[i, 3:6].tolist())

    record = {"root": str(root), "viewpoints": checksum_record(root / "viewpoints"), "boxes": checksum_record(where)}
    manifest = root / "manifest.json"
    if manifest.is_file():
        record["manifest"] = checksum_record(manifest)
    return GroundTruth(split, scans, viewpoints, box_viewpoint, names, boxes, record)
