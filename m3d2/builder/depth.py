"""``m3d2 build --with-depth``: read each camera's depth PNG and stream the scan's ``depth`` table.

The PNGs are passed through byte for byte, like the colour JPEGs: checked (chunk structure, single-channel 16-bit,
the size of the ``.house`` I line; fully decoded only with ``--verify-images``), never re-encoded. The table
(:data:`m3d2.shards.schema.DEPTH`) is written one viewpoint at a time as one Parquet row group each, so a worker
holds one viewpoint's PNGs, not the scan's.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from m3d2.builder.viewpoints import ScanViewpoints
from m3d2.errors import FormatError
from m3d2.io.atomic import atomic_write
from m3d2.shards.depth import check_depth_png, decode_depth_png
from m3d2.shards.fingerprint import HashingStream, sha256_bytes
from m3d2.shards.schema import DEPTH, NUM_CAMERAS

# zstd like the other tables (it still takes a third to a half off the PNGs the generator writes); no dictionary
# and no min/max statistics for the PNG column (every value is distinct and large).
_KEY_COLUMNS = [f.name for f in DEPTH if f.name != "png"]
PARQUET_OPTIONS = {"compression": "zstd", "use_dictionary": _KEY_COLUMNS, "write_statistics": _KEY_COLUMNS}


def read_depth_png(path: Path, size: tuple[int, int], verify: bool = False) -> bytes:
    """The bytes of the depth PNG ``path`` whose header says it is a single-channel 16-bit PNG of ``size`` =
    (width, height); FormatError naming the file otherwise. ``verify`` also decodes it."""
    try:
        data = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError) as e:
        raise FormatError(path, None, "file", "an existing depth image (--with-depth)", "missing") from e
    check_depth_png(path, data, size)
    if verify:
        decode_depth_png(data, path)
    return data


class DepthTable:
    """The depth table of one scan being written (see :func:`depth_table_writer`)."""

    def __init__(self, stream: HashingStream, scan: str, vps: ScanViewpoints):
        self.stream, self.scan, self.vps = stream, scan, vps
        self.writer = pq.ParquetWriter(stream, DEPTH, **PARQUET_OPTIONS)
        self.digests: list[str] = []
        self.sizes: list[int] = []
        self.next_viewpoint = 0

    def write_viewpoint(self, v: int, pngs: list[bytes]) -> None:
        """Append viewpoint ``v``'s six PNGs (cameras 0..5) as one row group; viewpoints come in order."""
        if v != self.next_viewpoint or len(pngs) != NUM_CAMERAS:
            raise ValueError(f"depth table: expected viewpoint {self.next_viewpoint} with {NUM_CAMERAS} PNGs, "
                             f"got viewpoint {v} with {len(pngs)}")
        digests = [sha256_bytes(p) for p in pngs]
        self.digests += digests
        self.sizes += [len(p) for p in pngs]
        self.writer.write_table(pa.table({
            "scan": [self.scan] * NUM_CAMERAS, "viewpoint": [self.vps.names[v]] * NUM_CAMERAS,
            "camera": np.arange(NUM_CAMERAS, dtype=np.int32), "image": list(self.vps.depth_images[v]),
            "image_bytes": np.asarray(self.sizes[-NUM_CAMERAS:], dtype=np.int64), "image_sha256": digests,
            "png": pngs,
        }, schema=DEPTH))  # fmt: skip
        self.next_viewpoint += 1

    def record(self, path: str | os.PathLike, root: str | os.PathLike) -> dict:
        """The manifest record of the finished file."""
        return self.stream.record(path, root)


@contextlib.contextmanager
def depth_table_writer(path: str | os.PathLike, scan: str, vps: ScanViewpoints) -> Iterator[DepthTable]:
    """Write the depth table of ``scan`` to ``path`` atomically: the body calls ``write_viewpoint`` for every
    viewpoint in order; on an exception the file is not created. The bytes depend only on the PNGs and keys."""
    with atomic_write(path, "wb") as f:
        table = DepthTable(HashingStream(f), scan, vps)
        try:
            yield table
        finally:
            table.writer.close()
        if table.next_viewpoint != len(vps):
            raise ValueError(f"depth table: {table.next_viewpoint} of {len(vps)} viewpoints written")
