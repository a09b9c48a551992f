"""The shard layout of a build folder: the four Parquet tables, their columns and where their files live.

Each table is a Parquet dataset folder ``OUT/<table>/`` partitioned by split in the hive style, one file per
scan: ``OUT/<table>/split=<split>/<scan>.parquet`` (the ``split`` column comes from the folder name, so it is
not stored in the files). ``pyarrow.dataset.dataset(OUT/<table>, partitioning="hive")``, pandas and DuckDB
(``read_parquet('OUT/boxes/*/*.parquet', hive_partitioning = true)``) read them. Besides the tables a build
holds ``OUT/mcap/<scan>.mcap`` (Foxglove) and ``OUT/manifest.json``. A ``--with-depth`` build also holds the
companion table ``depth`` (same layout, :data:`DEPTH`), keyed like ``cameras``; builds without it have no
``OUT/depth/`` folder and the same four tables as before.

Frames and units (see :mod:`m3d2.geometry`): metres, radians; ``viewpoints`` and ``objects`` are in the world
frame, ``boxes`` and ``cameras.cam2ego`` in the ego frame of their viewpoint (origin at the panorama centre,
world-aligned axes); boxes are ``(cx, cy, cz, dx, dy, dz, yaw)``, gravity centre, full extents, canonical.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

BOX_COLUMNS = ("cx", "cy", "cz", "dx", "dy", "dz", "yaw")
NUM_CAMERAS = 6

VIEWPOINTS = pa.schema(
    [
        ("scan", pa.string()),
        ("viewpoint", pa.string()),
        ("x", pa.float64()),  # world position of the panorama camera centre (= ego origin)
        ("y", pa.float64()),
        ("z", pa.float64()),
        ("height", pa.float64()),  # camera height above the floor (connectivity), null when unknown
        ("num_boxes", pa.int32()),  # rows of this viewpoint in the boxes table (0 allowed)
        ("index", pa.int32()),  # position in the scan's sorted viewpoints = MCAP time in seconds
    ]
)
CAMERAS = pa.schema(
    [
        ("scan", pa.string()),
        ("viewpoint", pa.string()),
        ("camera", pa.int32()),  # 0..5: the yaw index k of the horizontal image i1_k
        ("image", pa.string()),  # source JPEG, relative to the --scans folder
        ("image_bytes", pa.int64()),
        ("image_sha256", pa.string()),
        ("width", pa.int32()),
        ("height", pa.int32()),
        ("K", pa.list_(pa.float64(), 9)),  # row-major 3x3 intrinsics, pixels, top-left origin
        ("cam2ego", pa.list_(pa.float64(), 16)),  # row-major 4x4, OpenCV camera -> ego frame
    ]
)
BOXES = pa.schema(
    [
        ("scan", pa.string()),
        ("viewpoint", pa.string()),
        ("object_id", pa.int32()),  # the .house O index
        ("class_name", pa.string()),
        ("class_id", pa.int32()),
        *[(c, pa.float64()) for c in BOX_COLUMNS],  # ego frame
        ("visible_cams", pa.uint8()),  # bit k set: camera i1_k sees the box centre
        ("distance", pa.float64()),  # panorama centre to box centre, metres
    ]
)
OBJECTS = pa.schema(
    [
        ("scan", pa.string()),
        ("object_id", pa.int32()),
        ("class_name", pa.string()),
        ("class_id", pa.int32()),
        ("category", pa.string()),  # the raw .house category mapping name
        ("region", pa.int32()),
        *[(c, pa.float64()) for c in BOX_COLUMNS],  # world frame
        ("num_points", pa.int32()),  # distinct mesh vertices of the object's faces
    ]
)
# --with-depth only: one row per cameras row, in the same order, one Parquet row group per viewpoint (row group i
# of a scan's file = its viewpoint of index i), so a reader fetches one viewpoint's six PNGs without the others.
DEPTH = pa.schema(
    [
        ("scan", pa.string()),
        ("viewpoint", pa.string()),
        ("camera", pa.int32()),  # 0..5 as in cameras
        ("image", pa.string()),  # source depth PNG, relative to the --scans folder
        ("image_bytes", pa.int64()),
        ("image_sha256", pa.string()),
        ("png", pa.binary()),  # the source file's bytes: 16-bit z-depth, 0.25 mm units (/ 4000 = metres), 0 = none
    ]
)
SCHEMAS = {"viewpoints": VIEWPOINTS, "cameras": CAMERAS, "boxes": BOXES, "objects": OBJECTS}
TABLES = tuple(SCHEMAS)  # the tables of every build
DEPTH_TABLE = "depth"
ALL_SCHEMAS = {**SCHEMAS, DEPTH_TABLE: DEPTH}
ALL_TABLES = tuple(ALL_SCHEMAS)  # every table a build folder can hold
MANIFEST = "manifest.json"
MCAP_DIR = "mcap"


def table_file(root: str | Path, table: str, split: str, scan: str) -> Path:
    """``root/<table>/split=<split>/<scan>.parquet``."""
    return Path(root) / table / f"split={split}" / f"{scan}.parquet"


def mcap_file(root: str | Path, scan: str) -> Path:
    """``root/mcap/<scan>.mcap``."""
    return Path(root) / MCAP_DIR / f"{scan}.mcap"


def scan_outputs(root: str | Path, split: str, scan: str, depth: bool = False) -> dict[str, Path]:
    """Every output file of one scan, keyed by table name (and ``mcap``); ``depth``: of a --with-depth build."""
    out = {t: table_file(root, t, split, scan) for t in (ALL_TABLES if depth else TABLES)}
    out["mcap"] = mcap_file(root, scan)
    return out


def build_temporaries(root: str | Path) -> list[Path]:
    """Temporary files of atomic writes left in the build folder by a killed build (manifest, tables, MCAPs)."""
    from m3d2.io.atomic import temporaries

    root = Path(root)
    folders = [root, root / MCAP_DIR, *(d for t in ALL_TABLES for d in sorted((root / t).glob("split=*")))]
    return sorted(p for folder in folders for p in temporaries(folder))
