"""Tiny build folders in the builder's layout (viewpoints/ and boxes/ Parquet datasets, hive-partitioned by
split) and random scenes, for the m3d2.eval tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds

from m3d2.annotations import class_names

VIEWPOINT_SCHEMA = pa.schema(
    [("scan", pa.string()), ("viewpoint", pa.string()), ("split", pa.string())]
    + [(c, pa.float64()) for c in ("x", "y", "z", "height")]
)
BOX_SCHEMA = pa.schema(
    [("scan", pa.string()), ("viewpoint", pa.string()), ("object_id", pa.int32()), ("class_name", pa.string()),
     ("class_id", pa.int32())]
    + [(c, pa.float64()) for c in ("cx", "cy", "cz", "dx", "dy", "dz", "yaw")]
    + [("visible_cams", pa.uint8()), ("distance", pa.float64()), ("split", pa.string())]
)  # fmt: skip


def write_build(root: Path, viewpoints: list[tuple[str, str, str]], boxes: list[tuple]) -> Path:
    """Write ``root/viewpoints`` and ``root/boxes``.

    ``viewpoints``: ``(split, scan, viewpoint)``; ``boxes``: ``(split, scan, viewpoint, class_name, box7)``.
    """
    root = Path(root)
    vp = {
        "scan": [v[1] for v in viewpoints], "viewpoint": [v[2] for v in viewpoints],
        "split": [v[0] for v in viewpoints],
        **{c: np.zeros(len(viewpoints)) for c in ("x", "y", "z")}, "height": np.full(len(viewpoints), 1.5),
    }  # fmt: skip
    ds.write_dataset(
        pa.table(vp, schema=VIEWPOINT_SCHEMA), root / "viewpoints", format="parquet",
        partitioning=["split"], partitioning_flavor="hive",
    )  # fmt: skip
    ids = {n: i for i, n in enumerate(class_names())}
    b = np.array([row[4] for row in boxes], dtype=np.float64).reshape(-1, 7)
    table = {
        "scan": [r[1] for r in boxes], "viewpoint": [r[2] for r in boxes],
        "object_id": np.arange(len(boxes), dtype=np.int32), "class_name": [r[3] for r in boxes],
        "class_id": np.array([ids[r[3]] for r in boxes], dtype=np.int32),
        **{c: b[:, i] for i, c in enumerate(("cx", "cy", "cz", "dx", "dy", "dz", "yaw"))},
        "visible_cams": np.ones(len(boxes), dtype=np.uint8), "distance": np.linalg.norm(b[:, :2], axis=1),
        "split": [r[0] for r in boxes],
    }  # fmt: skip
    (root / "boxes").mkdir(parents=True, exist_ok=True)
    ds.write_dataset(
        pa.table(table, schema=BOX_SCHEMA), root / "boxes", format="parquet",
        partitioning=["split"], partitioning_flavor="hive", existing_data_behavior="overwrite_or_ignore",
    )  # fmt: skip
    return root


def random_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 7) plausible indoor boxes in an ego frame: centres in [-5, 5]^2, sizes 0.2-2 m, any yaw."""
    centre = np.c_[rng.uniform(-5, 5, (n, 2)), rng.uniform(-1.2, 0.8, n)]
    size = rng.uniform(0.2, 2.0, (n, 3))
    return np.c_[centre, size, rng.uniform(-np.pi, np.pi, n)]


def random_build(root: Path, seed: int = 0, n_viewpoints: int = 6, boxes_per_viewpoint: int = 5,
                 classes: tuple[str, ...] = ("chair", "table", "door", "sofa"), split: str = "val_unseen") -> Path:
    """A random build with one split (plus a small 'train' split that must never leak into the results)."""
    rng = np.random.default_rng(seed)
    vps = [(split, f"scan{i // 3:07d}xx", f"vp{i:03d}") for i in range(n_viewpoints)]
    vps += [("train", "trainscan00", "tvp0")]
    boxes = []
    for s, scan, vp in vps:
        for box in random_boxes(rng, boxes_per_viewpoint):
            boxes.append((s, scan, vp, classes[rng.integers(len(classes))], box))
    return write_build(root, vps, boxes)
