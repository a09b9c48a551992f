"""The Matterport3D camera file ``undistorted_camera_parameters/<scan>.conf``: intrinsics and poses per image.

Layout::

    dataset matterport
    n_images <n>
    depth_directory undistorted_depth_images
    color_directory undistorted_color_images
    intrinsics_matrix <fx> 0 <cx>  0 <fy> <cy>  0 0 1
    scan <depth.png> <color.jpg> <16 numbers: row-major camera-to-world>
    ...

Each ``intrinsics_matrix`` applies to the ``scan`` lines after it (real files repeat it before each block of 6).
Poses are kept exactly as in the file: an OpenGL camera (looks down -z, y up) in the z-up world, metres;
:func:`m3d2.geometry.opengl_to_opencv` converts them to the project's OpenCV camera.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import write_text_atomic
from m3d2.io.text import decode, read_bytes

# A pose whose rotation R has |R^T R - I| or |det R - 1| above this is not a rigid transform.
RIGID_TOLERANCE = 1e-3
_HEADER_KEYS = ("dataset", "n_images", "depth_directory", "color_directory")


def _check_name(value, where: str) -> str:
    if not isinstance(value, str) or not value or any(c.isspace() for c in value):
        raise InputError(f"{where}: expected a non-empty str without whitespace, got {value!r}")
    return value


def _check_matrix(value, shape: tuple, where: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: expected a {shape} array of numbers, got {value!r}") from e
    if arr.shape != shape or not np.isfinite(arr).all():
        raise InputError(f"{where}: expected a finite {shape} array, got shape {arr.shape}")
    return arr


@dataclass(eq=False)
class ConfScan:
    """One ``scan`` line: image file names (no folder), ``K`` (3, 3) float64 in pixels and ``cam_to_world``
    (4, 4) float64, the OpenGL camera-to-world pose exactly as stored. ``==`` compares exactly."""

    depth_name: str
    color_name: str
    K: np.ndarray
    cam_to_world: np.ndarray

    def __post_init__(self):
        self.depth_name = _check_name(self.depth_name, "ConfScan.depth_name")
        self.color_name = _check_name(self.color_name, "ConfScan.color_name")
        self.K = _check_matrix(self.K, (3, 3), "ConfScan.K")
        self.cam_to_world = _check_matrix(self.cam_to_world, (4, 4), "ConfScan.cam_to_world")

    def __eq__(self, other) -> bool:
        if not isinstance(other, ConfScan):
            return NotImplemented
        return (self.depth_name == other.depth_name and self.color_name == other.color_name
                and np.array_equal(self.K, other.K) and np.array_equal(self.cam_to_world, other.cam_to_world))

    __hash__ = None


@dataclass
class CameraConf:
    """A whole ``.conf`` file; ``n_images`` is ``len(scans)``."""

    scans: list = field(default_factory=list)
    dataset: str = "matterport"
    depth_directory: str = "undistorted_depth_images"
    color_directory: str = "undistorted_color_images"

    def __post_init__(self):
        self.scans = list(self.scans)
        for i, scan in enumerate(self.scans):
            if not isinstance(scan, ConfScan):
                raise InputError(f"CameraConf.scans[{i}]: expected a ConfScan, got {type(scan).__name__}")
        for key in ("dataset", "depth_directory", "color_directory"):
            _check_name(getattr(self, key), f"CameraConf.{key}")

    def by_color_name(self) -> dict[str, ConfScan]:
        """``{color_name: scan}``."""
        return {scan.color_name: scan for scan in self.scans}


def _numbers(path, lineno: int, field_name: str, tokens: list[str]) -> np.ndarray:
    values = []
    for t in tokens:
        try:
            v = float(t)
        except ValueError:
            v = math.nan
        if "_" in t or not math.isfinite(v):
            raise FormatError(path, lineno, field_name, "finite numbers", t)
        values.append(v)
    return np.array(values, dtype=np.float64)


def is_rigid(pose: np.ndarray, tol: float = RIGID_TOLERANCE) -> bool:
    """Whether the (4, 4) pose's rotation block is orthonormal with determinant +1 within ``tol``."""
    R = pose[:3, :3]
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tol and abs(np.linalg.det(R) - 1.0) <= tol)


def read_conf(path: str | os.PathLike) -> CameraConf:
    """Read a ``.conf`` file; malformed lines raise FormatError naming line and field."""
    text = decode(path, read_bytes(path, ".conf file"), "ascii").replace("\r\n", "\n").replace("\r", "\n")
    header, header_line, scans, K = {}, {}, [], None
    for lineno, line in enumerate(text.split("\n"), start=1):
        tok = line.split()
        if not tok:
            continue
        key = tok[0]
        if key in _HEADER_KEYS:
            if len(tok) != 2:
                raise FormatError(path, lineno, key, f"'{key} <value>' (2 tokens)", line.strip())
            if key in header:
                raise FormatError(path, lineno, key, "one such line", f"a repeat of line {header_line[key]}")
            if scans or K is not None:
                raise FormatError(path, lineno, key, "header lines before the first intrinsics_matrix", key)
            header[key], header_line[key] = tok[1], lineno
        elif key == "intrinsics_matrix":
            if len(tok) != 10:
                raise FormatError(path, lineno, key, "9 numbers", len(tok) - 1)
            K = _numbers(path, lineno, key, tok[1:]).reshape(3, 3)
            if not np.array_equal(K[2], [0, 0, 1]) or K[0, 0] <= 0 or K[1, 1] <= 0:
                raise FormatError(path, lineno, key, "'fx 0 cx 0 fy cy 0 0 1' with fx, fy > 0", " ".join(tok[1:]))
        elif key == "scan":
            if K is None:
                raise FormatError(path, lineno, "scan", "an intrinsics_matrix line before the first scan", "scan")
            if len(tok) != 19:
                raise FormatError(path, lineno, "scan", "depth name, colour name and 16 numbers (19 tokens)",
                                  len(tok))
            pose = _numbers(path, lineno, "scan cam_to_world", tok[3:]).reshape(4, 4)
            if not np.array_equal(pose[3], [0, 0, 0, 1]):
                raise FormatError(path, lineno, "scan cam_to_world", "a last row '0 0 0 1'", " ".join(tok[15:]))
            if not is_rigid(pose):
                raise FormatError(path, lineno, "scan cam_to_world", f"a rigid pose (rotation orthonormal with det 1 "
                                  f"within {RIGID_TOLERANCE})", " ".join(tok[3:15]))
            scans.append(ConfScan(tok[1], tok[2], K.copy(), pose))
        else:
            raise FormatError(path, lineno, "keyword", "one of " + ", ".join(_HEADER_KEYS)
                              + ", intrinsics_matrix, scan", key)
    for key in _HEADER_KEYS:
        if key not in header:
            raise FormatError(path, None, key, f"a '{key}' line", "none")
    n = header["n_images"]
    if not (n.isdigit() and len(n) <= 18) or int(n) != len(scans):
        raise FormatError(path, header_line["n_images"], "n_images", f"{len(scans)} (the number of scan lines)", n)
    return CameraConf(scans=scans, dataset=header["dataset"], depth_directory=header["depth_directory"],
                      color_directory=header["color_directory"])


def format_conf(conf: CameraConf) -> str:
    """The text of ``conf``: an ``intrinsics_matrix`` line (after a blank line) before each run of scans that
    share one K; floats as the shortest repr that round-trips."""
    lines = [f"dataset {conf.dataset}", f"n_images {len(conf.scans)}", f"depth_directory {conf.depth_directory}",
             f"color_directory {conf.color_directory}"]
    K = None
    for scan in conf.scans:
        if K is None or not np.array_equal(K, scan.K):
            K = scan.K
            lines += ["", "intrinsics_matrix " + " ".join(map(repr, K.ravel().tolist()))]
        numbers = " ".join(map(repr, scan.cam_to_world.ravel().tolist()))
        lines.append(f"scan {scan.depth_name} {scan.color_name} {numbers}")
    return "\n".join(lines) + "\n"


def write_conf(path: str | os.PathLike, conf: CameraConf) -> None:
    """Write ``conf`` atomically; it reads back equal to ``conf``."""
    write_text_atomic(path, format_conf(conf))
