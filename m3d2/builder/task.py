"""The unit of work of a build: one scan, its split, the output folder and the config; and its input files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from m3d2.builder.config import BuildConfig
from m3d2.io.layout import ScanPaths


@dataclass(frozen=True)
class ScanTask:
    """One scan to build into ``out``; ``previous`` is its entry in the existing manifest (or None);
    ``progress`` shows a bar over the scan's viewpoints (only sensible in the main process); ``verify_images``
    decodes every JPEG (a check only: the output bytes do not depend on it)."""

    scan: str
    split: str
    out: str
    config: BuildConfig
    previous: dict | None = None
    progress: bool = False
    verify_images: bool = False


def connectivity_path(cfg: BuildConfig, scan: str) -> Path | None:
    """``<connectivity>/<scan>_connectivity.json``, or None when the build uses the .house panoramas."""
    return None if cfg.connectivity is None else Path(cfg.connectivity) / f"{scan}_connectivity.json"


def input_files(cfg: BuildConfig, scan: str) -> dict[str, tuple[Path, Path]]:
    """The non-image inputs of a scan: name -> (path, folder its manifest record is relative to)."""
    paths = ScanPaths(Path(cfg.scans), scan)
    files = {"house": (paths.house, paths.scans_root), "ply": (paths.ply, paths.scans_root),
             "conf": (paths.conf, paths.scans_root)}
    conn = connectivity_path(cfg, scan)
    if conn is not None:
        files["connectivity"] = (conn, conn.parent)
    return files
