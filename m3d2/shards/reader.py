"""Random access to the viewpoints of a build: six decoded images, calibrations and boxes per viewpoint.

The ``viewpoints``, ``cameras`` and ``boxes`` tables are read once into numpy arrays indexed by
``(scan, viewpoint)``; :meth:`ShardReader.sample` is then O(1) plus the decoding of six JPEGs, which are read
from the source ``--scans`` folder (the ``cameras.image`` paths; ``scans_root=`` when the scans are somewhere
else than where the manifest says, e.g. after copying a build to another machine). A ``--with-depth`` build
also gives each camera's depth PNG, read from the build's ``depth`` table (one Parquet row group per viewpoint,
so O(1) too): ``sample(..., depth=True).depth_png`` and :meth:`ViewpointSample.depth_metres`. A reader holds no
open files, so it pickles (DataLoader workers).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from m3d2.errors import FormatError, InputError
from m3d2.io.images import read_color
from m3d2.shards.depth import decode_depth_png
from m3d2.shards.manifest import read_manifest, scans_folder
from m3d2.shards.schema import BOX_COLUMNS, DEPTH_TABLE, NUM_CAMERAS


@dataclass(frozen=True, eq=False)
class ViewpointSample:
    """One viewpoint of a build.

    ``position`` (3,) float64 world position of the panorama centre (= ego origin). ``images`` (6, H, W, 3)
    uint8 RGB of cameras i1_0..i1_5 or None; ``K`` (6, 3, 3) float64 (pixels, top-left origin); ``cam2ego``
    (6, 4, 4) float64 OpenCV camera -> ego. ``boxes`` (N, 7) float64 ego frame ``(cx, cy, cz, dx, dy, dz, yaw)``
    canonical; ``class_ids`` (N,) int64 (annotations/classes.csv); ``object_ids`` (N,) int64 .house O indices;
    ``visible_cams`` (N,) uint8 bitmask of the cameras that see each box centre. ``depth_png``: the six source
    depth PNGs (bytes: 16-bit z-depth, 0.25 mm units, 0 = no reading) when asked for (``depth=True``, a
    ``--with-depth`` build), else None; :meth:`depth_metres` decodes them, naming the file of a corrupt one from
    ``depth_sources`` (the source PNG and the build file holding its copy) when the reader gave them.
    """

    scan: str
    viewpoint: str
    split: str
    position: np.ndarray
    images: np.ndarray | None
    K: np.ndarray
    cam2ego: np.ndarray
    boxes: np.ndarray
    class_ids: np.ndarray
    object_ids: np.ndarray
    visible_cams: np.ndarray
    depth_png: tuple[bytes, ...] | None = None
    depth_sources: tuple[str, ...] | None = None

    def depth_metres(self) -> np.ndarray:
        """(6, H, W) float32 z-depth in metres of cameras i1_0..i1_5 (PNG units / 4000, 0 = no reading)."""
        if self.depth_png is None:
            raise InputError(f"{self.scan}/{self.viewpoint}: the sample holds no depth (read it with "
                             "sample(..., depth=True) from a build made with 'm3d2 build --with-depth')")
        where = self.depth_sources or [f"depth PNG of {self.scan}/{self.viewpoint} camera i1_{k}"
                                       for k in range(len(self.depth_png))]
        return np.stack([decode_depth_png(png, w) for png, w in zip(self.depth_png, where)])


def _read_table(root: Path, table: str) -> pa.Table:
    folder = root / table
    if not folder.is_dir():
        raise FormatError(folder, None, "table", f"a Parquet dataset folder '{table}/' (a build folder)", "missing")
    return ds.dataset(folder, format="parquet", partitioning="hive").to_table()


def _sorted(table: pa.Table, keys: list[str]) -> pa.Table:
    return table.sort_by([(k, "ascending") for k in keys]) if table.num_rows else table


def _strings(table: pa.Table, column: str) -> np.ndarray:
    return np.asarray(table[column].to_pylist(), dtype=object)


class ShardReader:
    """Read a build folder ``root`` (written by ``m3d2 build``); images come from ``scans_root`` (default: the
    ``--scans`` folder recorded in the manifest, relative to the build folder)."""

    def __init__(self, root: str | os.PathLike, scans_root: str | os.PathLike | None = None):
        self.root = Path(root)
        manifest = read_manifest(self.root)
        self.scans_root = Path(scans_root) if scans_root is not None else scans_folder(self.root, manifest)

        vps = _sorted(_read_table(self.root, "viewpoints"), ["scan", "viewpoint"])
        self._scan, self._viewpoint = _strings(vps, "scan"), _strings(vps, "viewpoint")
        self._split = _strings(vps, "split")
        self._position = np.stack([vps[c].to_numpy() for c in ("x", "y", "z")], axis=1).astype(np.float64)
        keys = list(zip(self._scan.tolist(), self._viewpoint.tolist()))
        self._index = {k: i for i, k in enumerate(keys)}
        if len(self._index) != len(keys):
            raise FormatError(self.root / "viewpoints", None, "viewpoint", "each (scan, viewpoint) once", "repeats")
        V = len(keys)

        cams = _sorted(_read_table(self.root, "cameras"), ["scan", "viewpoint", "camera"])
        rows = self._rows(cams, "cameras")
        expected_rows, expected_cams = np.repeat(np.arange(V), NUM_CAMERAS), np.tile(np.arange(NUM_CAMERAS), V)
        if not (np.array_equal(rows, expected_rows) and np.array_equal(cams["camera"].to_numpy(), expected_cams)):
            raise FormatError(self.root / "cameras", None, "camera", f"cameras 0..{NUM_CAMERAS - 1} of every viewpoint",
                              f"{cams.num_rows} rows for {V} viewpoints")
        self._K = np.asarray(cams["K"].combine_chunks().flatten(), dtype=np.float64).reshape(V, NUM_CAMERAS, 3, 3)
        self._cam2ego = np.asarray(cams["cam2ego"].combine_chunks().flatten(), dtype=np.float64).reshape(
            V, NUM_CAMERAS, 4, 4)
        self._images = _strings(cams, "image").reshape(V, NUM_CAMERAS)
        self._sizes = np.stack([cams["width"].to_numpy(), cams["height"].to_numpy()], axis=1).astype(
            np.int64).reshape(V, NUM_CAMERAS, 2)

        boxes = _sorted(_read_table(self.root, "boxes"), ["scan", "viewpoint", "object_id"])
        box_rows = self._rows(boxes, "boxes")
        self._boxes = (np.stack([boxes[c].to_numpy() for c in BOX_COLUMNS], axis=1).astype(np.float64)
                       if boxes.num_rows else np.zeros((0, 7)))
        self._class_ids = boxes["class_id"].to_numpy().astype(np.int64)
        self._object_ids = boxes["object_id"].to_numpy().astype(np.int64)
        self._visible = boxes["visible_cams"].to_numpy().astype(np.uint8)
        # boxes are sorted like the viewpoints, so each viewpoint's boxes are one slice
        self._start = np.searchsorted(box_rows, np.arange(V), side="left")
        self._stop = np.searchsorted(box_rows, np.arange(V), side="right")

        self.has_depth = bool(manifest["config"].get("with_depth", False))
        self._depth_file: list[str] | None = None  # per viewpoint: its scan's depth file and row group
        self._depth_group: np.ndarray | None = None
        if self.has_depth:
            self._index_depth(V)

    def _index_depth(self, V: int) -> None:
        """Find each viewpoint's row group in the depth files (row group g = the g-th viewpoint of the scan, its
        cameras 0..5); FormatError when the depth table does not hold every viewpoint that way."""
        folder = self.root / DEPTH_TABLE
        if not folder.is_dir():
            raise FormatError(folder, None, "table", "the depth table of a --with-depth build", "missing")
        files, groups = [""] * V, np.full(V, -1, dtype=np.int64)
        for fragment in ds.dataset(folder, format="parquet", partitioning="hive").get_fragments():
            keys = fragment.to_table(columns=["scan", "viewpoint", "camera"])
            rows, cams = self._rows(keys, DEPTH_TABLE), keys["camera"].to_numpy()
            sizes = [fragment.metadata.row_group(g).num_rows for g in range(fragment.metadata.num_row_groups)]
            starts = np.arange(len(sizes)) * NUM_CAMERAS
            if (any(n != NUM_CAMERAS for n in sizes) or len(rows) != len(starts) * NUM_CAMERAS
                    or not np.array_equal(cams, np.tile(np.arange(NUM_CAMERAS), len(sizes)))
                    or not np.array_equal(rows, np.repeat(rows[starts], NUM_CAMERAS))):
                raise FormatError(fragment.path, None, "row groups", f"one per viewpoint with its cameras "
                                  f"0..{NUM_CAMERAS - 1}", f"{len(sizes)} row groups of {len(rows)} rows")
            for g, v in enumerate(rows[starts].tolist()):
                files[v], groups[v] = fragment.path, g
        if (groups < 0).any():
            i = int(np.argmax(groups < 0))
            raise FormatError(folder, None, "viewpoint", "depth entries for every viewpoint",
                              f"none for {self._scan[i]}/{self._viewpoint[i]}")
        self._depth_file, self._depth_group = files, groups

    def _rows(self, table: pa.Table, name: str) -> np.ndarray:
        """Viewpoint row of every row of ``table``; FormatError for a (scan, viewpoint) not in viewpoints."""
        pairs = zip(table["scan"].to_pylist(), table["viewpoint"].to_pylist())
        rows = np.fromiter((self._index.get(k, -1) for k in pairs), dtype=np.int64, count=table.num_rows)
        if (rows < 0).any():
            i = int(np.argmax(rows < 0))
            raise FormatError(self.root / name, None, "viewpoint", "a viewpoint of the viewpoints table",
                              f"{table['scan'][i]}/{table['viewpoint'][i]}")
        return rows

    def __len__(self) -> int:
        return len(self._index)

    def splits(self) -> list[str]:
        return sorted(set(self._split.tolist()))

    def keys(self, split: str | None = None, min_boxes: int = 0) -> list[tuple[str, str]]:
        """Sorted ``(scan, viewpoint)`` of ``split`` (all splits when None) with at least ``min_boxes`` boxes."""
        n = self._stop - self._start
        mask = n >= min_boxes
        if split is not None:
            mask &= self._split == split
        return [(self._scan[i], self._viewpoint[i]) for i in np.flatnonzero(mask)]

    def sample(self, scan: str, viewpoint: str, images: bool = True, depth: bool = False) -> ViewpointSample:
        """The sample of one viewpoint (see :class:`ViewpointSample`); ``images=False`` skips the JPEGs,
        ``depth=True`` adds the six depth PNGs (InputError on a build made without ``--with-depth``)."""
        i = self._row(scan, viewpoint)
        depth_png, depth_sources = self._depth_rows(scan, viewpoint) if depth else (None, None)
        sl = slice(self._start[i], self._stop[i])
        pixels = None
        if images:
            paths = [self.scans_root / p for p in self._images[i]]
            for path in paths:
                if not path.is_file():
                    raise InputError(f"{path}: source image of {scan}/{viewpoint} not found; the images are read "
                                     f"from the scans folder {self.scans_root} (pass the folder where the scans "
                                     "are now: --scans DIR, or ShardReader(..., scans_root=DIR))")
            pixels = np.stack([read_color(p) for p in paths])
        return ViewpointSample(
            scan=scan, viewpoint=viewpoint, split=self._split[i], position=self._position[i].copy(), images=pixels,
            K=self._K[i].copy(), cam2ego=self._cam2ego[i].copy(), boxes=self._boxes[sl].copy(),
            class_ids=self._class_ids[sl].copy(), object_ids=self._object_ids[sl].copy(),
            visible_cams=self._visible[sl].copy(), depth_png=depth_png, depth_sources=depth_sources,
        )

    def _row(self, scan: str, viewpoint: str) -> int:
        i = self._index.get((scan, viewpoint))
        if i is None:
            raise InputError(f"{self.root}: no viewpoint {scan}/{viewpoint} in the build")
        return i

    def image_paths(self, scan: str, viewpoint: str) -> list[Path]:
        """The six source JPEG paths of a viewpoint."""
        return [self.scans_root / p for p in self._images[self._row(scan, viewpoint)]]

    def depth_png(self, scan: str, viewpoint: str) -> tuple[bytes, ...]:
        """The six depth PNGs of a viewpoint (cameras i1_0..i1_5), the source files' bytes, from the build's
        depth table; InputError when the build was made without ``--with-depth``."""
        return self._depth_rows(scan, viewpoint)[0]

    def _depth_rows(self, scan: str, viewpoint: str) -> tuple[tuple[bytes, ...], tuple[str, ...]]:
        """:meth:`depth_png` and, per PNG, ``<source PNG> (copied into <depth file>)`` for error messages."""
        i = self._row(scan, viewpoint)
        if not self.has_depth:
            raise InputError(f"{self.root}: the build has no depth (it was made without --with-depth); rebuild it "
                             "with 'm3d2 build --with-depth' to read depth")
        path, group = self._depth_file[i], int(self._depth_group[i])
        table = pq.ParquetFile(path).read_row_group(group, columns=["viewpoint", "camera", "image", "png"])
        expected = ([viewpoint] * NUM_CAMERAS, list(range(NUM_CAMERAS)))
        if (table["viewpoint"].to_pylist(), table["camera"].to_pylist()) != expected:
            raise FormatError(path, None, f"row group {group}", f"the cameras of {scan}/{viewpoint}",
                              "other rows (the file changed after the reader opened the build)")
        sources = tuple(f"{self.scans_root / image} (copied into {path})" for image in table["image"].to_pylist())
        return tuple(table["png"].to_pylist()), sources

    def depth_metres(self, scan: str, viewpoint: str) -> np.ndarray:
        """(6, H, W) float32 z-depth in metres of a viewpoint's cameras (see :meth:`ViewpointSample.depth_metres`)."""
        return self.sample(scan, viewpoint, images=False, depth=True).depth_metres()

    def image_sizes(self, scan: str, viewpoint: str) -> np.ndarray:
        """(6, 2) int64 ``(width, height)`` of the six images of a viewpoint."""
        return self._sizes[self._row(scan, viewpoint)].copy()

    def iter_split(self, split: str | None = None, images: bool = True,
                   depth: bool = False) -> Iterator[ViewpointSample]:
        """Samples of ``split`` (all when None) in key order."""
        for scan, vp in self.keys(split):
            yield self.sample(scan, vp, images=images, depth=depth)

    def __iter__(self) -> Iterator[ViewpointSample]:
        return self.iter_split(None)
