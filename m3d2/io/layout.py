"""Where files live in a Matterport3D ``v1/scans`` tree and in a world folder (what ``m3d2 synth`` writes).

World folder layout (real users arrange the official files the same way)::

    DIR/v1/scans/<scan>/house_segmentations/<scan>.house, <scan>.ply
    DIR/v1/scans/<scan>/undistorted_camera_parameters/<scan>.conf
    DIR/v1/scans/<scan>/undistorted_color_images/<pano>_i<cam>_<yaw>.jpg
    DIR/v1/scans/<scan>/undistorted_depth_images/<pano>_d<cam>_<yaw>.png
    DIR/connectivity/<scan>_connectivity.json, scans.txt
    DIR/tasks/R2R_<split>.json, REVERIE_<split>.json, BBoxes.json
    DIR/splits/<split>.txt
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class ScanPaths:
    """Paths of one scan below a ``v1/scans`` folder."""

    scans_root: Path
    scan: str

    @property
    def root(self) -> Path:
        return Path(self.scans_root) / self.scan

    @property
    def house(self) -> Path:
        return self.root / "house_segmentations" / f"{self.scan}.house"

    @property
    def ply(self) -> Path:
        return self.root / "house_segmentations" / f"{self.scan}.ply"

    @property
    def conf(self) -> Path:
        return self.root / "undistorted_camera_parameters" / f"{self.scan}.conf"

    @property
    def color_dir(self) -> Path:
        return self.root / "undistorted_color_images"

    @property
    def depth_dir(self) -> Path:
        return self.root / "undistorted_depth_images"


@dataclass(frozen=True)
class WorldPaths:
    """Paths of a world folder (``m3d2 synth --out DIR``, or the official files arranged alike)."""

    root: Path

    def __init__(self, root: str | os.PathLike):
        object.__setattr__(self, "root", Path(root))

    @property
    def scans_root(self) -> Path:
        return self.root / "v1" / "scans"

    def scan(self, scan: str) -> ScanPaths:
        return ScanPaths(self.scans_root, scan)

    @property
    def connectivity_dir(self) -> Path:
        return self.root / "connectivity"

    def connectivity(self, scan: str) -> Path:
        return self.connectivity_dir / f"{scan}_connectivity.json"

    @property
    def tasks_dir(self) -> Path:
        return self.root / "tasks"

    def task(self, dataset: str, split: str) -> Path:
        """``dataset`` is R2R, REVERIE or R4R."""
        return self.tasks_dir / f"{dataset}_{split}.json"

    @property
    def answers_dir(self) -> Path:
        """The hidden splits' reference paths: the official test files give only each path's start (a leaderboard
        scores them); ``m3d2 synth`` writes the full entries here, outside ``tasks/``, so that the test split of a
        procedural world can be scored locally while the navigator, which reads ``tasks/``, never sees them."""
        return self.root / "answers"

    def answer(self, dataset: str, split: str) -> Path:
        """``answers/<dataset>_<split>.json``: ``split``'s entries with their full paths (the task file's format)."""
        return self.answers_dir / f"{dataset}_{split}.json"

    @property
    def bboxes(self) -> Path:
        return self.tasks_dir / "BBoxes.json"

    @property
    def bbox_dir(self) -> Path:
        """The official REVERIE ``BBox/`` folder of per-viewpoint files (read when ``BBoxes.json`` is absent)."""
        return self.tasks_dir / "BBox"

    @property
    def bboxes_source(self) -> Path:
        """``tasks/BBoxes.json``, else the official ``tasks/BBox/`` folder when only it exists."""
        if not self.bboxes.exists() and self.bbox_dir.is_dir():
            return self.bbox_dir
        return self.bboxes

    @property
    def splits_dir(self) -> Path:
        return self.root / "splits"
