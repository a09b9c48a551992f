"""The four Parquet tables of one scan (schemas in :mod:`m3d2.shards.schema`) and their deterministic bytes."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from m3d2.builder.boxes import ObjectBoxes
from m3d2.builder.viewpoints import ScanViewpoints
from m3d2.shards.schema import BOX_COLUMNS, BOXES, CAMERAS, NUM_CAMERAS, OBJECTS, VIEWPOINTS


def parquet_bytes(table: pa.Table) -> bytes:
    """The Parquet file of ``table``: zstd, statistics on; the bytes depend only on the table (pyarrow writes
    no timestamps, only its version string and the Arrow schema)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def _box_columns(boxes: np.ndarray) -> dict:
    return {c: boxes[:, i] for i, c in enumerate(BOX_COLUMNS)}


def objects_table(scan: str, objects: ObjectBoxes) -> pa.Table:
    n = len(objects)
    return pa.table({
        "scan": [scan] * n, "object_id": objects.object_ids.astype(np.int32), "class_name": objects.class_names,
        "class_id": objects.class_ids.astype(np.int32), "category": objects.categories,
        "region": objects.regions.astype(np.int32), **_box_columns(objects.boxes),
        "num_points": objects.num_points.astype(np.int32),
    }, schema=OBJECTS)  # fmt: skip


def boxes_table(scan: str, vps: ScanViewpoints, objects: ObjectBoxes, visible: np.ndarray,
                annotated: np.ndarray) -> pa.Table:
    """Rows of every (viewpoint, object) with ``annotated[v, m]``, viewpoint-major then object id;
    ``visible`` (V, M) bitmasks. Ego boxes are the world boxes shifted by the viewpoint position."""
    vi, mi = np.nonzero(annotated)
    boxes = objects.boxes[mi].copy()
    boxes[:, :3] -= vps.positions[vi]
    distance = np.linalg.norm(boxes[:, :3], axis=1)
    return pa.table({
        "scan": [scan] * len(vi), "viewpoint": [vps.names[v] for v in vi],
        "object_id": objects.object_ids[mi].astype(np.int32), "class_name": [objects.class_names[m] for m in mi],
        "class_id": objects.class_ids[mi].astype(np.int32), **_box_columns(boxes),
        "visible_cams": visible[vi, mi].astype(np.uint8), "distance": distance,
    }, schema=BOXES)  # fmt: skip


def viewpoints_table(scan: str, vps: ScanViewpoints, num_boxes: np.ndarray) -> pa.Table:
    V = len(vps)
    heights = pa.array(vps.heights, mask=np.isnan(vps.heights), type=pa.float64())
    return pa.table({
        "scan": [scan] * V, "viewpoint": vps.names, "x": vps.positions[:, 0], "y": vps.positions[:, 1],
        "z": vps.positions[:, 2], "height": heights, "num_boxes": num_boxes.astype(np.int32),
        "index": np.arange(V, dtype=np.int32),
    }, schema=VIEWPOINTS)  # fmt: skip


def cameras_table(scan: str, vps: ScanViewpoints, image_sizes: list[int], image_digests: list[str]) -> pa.Table:
    """One row per (viewpoint, camera) in that order; ``image_sizes`` / ``image_digests`` follow it."""
    V = len(vps)
    n = V * NUM_CAMERAS
    K = pa.FixedSizeListArray.from_arrays(pa.array(vps.K.reshape(-1)), 9)
    cam2ego = pa.FixedSizeListArray.from_arrays(pa.array(vps.cam2ego.reshape(-1)), 16)
    return pa.table({
        "scan": [scan] * n, "viewpoint": [name for name in vps.names for _ in range(NUM_CAMERAS)],
        "camera": np.tile(np.arange(NUM_CAMERAS, dtype=np.int32), V),
        "image": [im for row in vps.images for im in row], "image_bytes": np.asarray(image_sizes, dtype=np.int64),
        "image_sha256": image_digests, "width": vps.sizes[..., 0].reshape(-1).astype(np.int32),
        "height": vps.sizes[..., 1].reshape(-1).astype(np.int32), "K": K, "cam2ego": cam2ego,
    }, schema=CAMERAS)  # fmt: skip
