"""Panoramic view features: one (V, D) array per viewpoint plus the world direction of each view.

Angles follow the simulator (:mod:`bsg.nav.graph`): heading 0 faces +y and grows clockwise (seen from above)
towards +x, ``heading = atan2(dx, dy)`` (in (-pi, pi] for :class:`PanoStore`, [0, 2 pi) for DUET's table);
elevation is positive up, ``atan2(dz, hypot(dx, dy))``; radians.

Two sources, one API (``get``, ``angles``, ``keys``, ``__contains__``, ``feature_shape``):

:class:`PanoStore`, what ``bsg extract-pano`` writes: a :class:`~bsg.features.store.MemmapStore` of kind ``pano``
    holding the 18 raw Matterport views (view ``v = camera * 6 + yaw``: camera 0 looks up, 1 is horizontal, 2
    looks down; yaw 0..5 is the .conf order, 60 degrees apart). The raw cameras point differently at every
    viewpoint, so the angles are per viewpoint, in a second memory-mapped array of the same row order::

        angles.npy   (N, V, 2) float32 [heading, elevation] of each view's optical axis (OpenCV camera +z), world

    Size per viewpoint: V * D * itemsize + V * 8 bytes (18 * 32 * 4 + 144 = 2,448 B for the tiny detector in
    float32; 18 * 256 * 2 + 144 = 9,360 B for a 256-wide backbone in float16).
:class:`DuetPanoStore`, the published DUET / VLN-HAMT features: an HDF5 file with one (36, D) dataset per key
    ``<scan>_<viewpoint>``, view ``i`` at heading ``(i mod 12) * 30`` degrees and elevation
    ``(i div 12 - 1) * 30`` degrees (:func:`duet_angles`), read lazily through the optional ``h5py``.

:func:`open_pano_store` picks the class from the path; :func:`nearest_view` gives a candidate direction its view.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from bsg.features.store import MemmapStore, load_array, write_store
from m3d2.errors import FormatError, InputError
from m3d2.io.tasks import split_scan_viewpoint

DUET_VIEWS = 36
_DUET_STEP = np.deg2rad(30.0)


def axis_angles(directions: np.ndarray) -> np.ndarray:
    """(..., 3) world directions (need not be unit) -> (..., 2) float32 [heading, elevation] in radians."""
    d = np.asarray(directions, dtype=np.float64)
    heading = np.arctan2(d[..., 0], d[..., 1])
    elevation = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
    return np.stack([heading, elevation], axis=-1).astype(np.float32)


def camera_angles(cam_to_world: np.ndarray) -> np.ndarray:
    """(..., 4, 4) OpenCV camera-to-world poses -> (..., 2) float32 [heading, elevation] of the optical axis
    (camera +z expressed in the world: the third column of the rotation)."""
    return axis_angles(np.asarray(cam_to_world, dtype=np.float64)[..., :3, 2])


def duet_angles() -> np.ndarray:
    """(36, 2) float32 [heading, elevation] of the DUET views: view i at ((i mod 12) * 30, (i div 12 - 1) * 30) deg."""
    i = np.arange(DUET_VIEWS)
    return np.stack([(i % 12) * _DUET_STEP, (i // 12 - 1) * _DUET_STEP], axis=1).astype(np.float32)


def unit_vectors(angles: np.ndarray) -> np.ndarray:
    """(..., 2) [heading, elevation] -> (..., 3) world unit vectors (x, y, z); inverse of :func:`axis_angles`."""
    a = np.asarray(angles, dtype=np.float64)
    h, e = a[..., 0], a[..., 1]
    return np.stack([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)], axis=-1)


def nearest_view(view_angles: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(K,) int64 index of the view (rows of ``view_angles`` (V, 2)) whose direction makes the smallest angle
    with each of ``directions`` (K, 2); both [heading, elevation] in radians. Ties go to the lower index."""
    views, dirs = np.asarray(view_angles), np.asarray(directions)
    if views.ndim != 2 or views.shape[1] != 2 or len(views) == 0 or dirs.ndim != 2 or dirs.shape[1] != 2:
        raise ValueError(f"nearest_view: expected view_angles (V>0, 2) and directions (K, 2), got {views.shape} "
                         f"and {dirs.shape}")
    cos = unit_vectors(dirs) @ unit_vectors(views).T  # (K, V): the largest cosine is the smallest angle
    return np.argmax(cos, axis=1).astype(np.int64)


def write_pano_store(
    root: str | os.PathLike,
    keys: list[tuple[str, str]],
    batches: Iterable[np.ndarray],
    angles: np.ndarray,
    dtype: str,
    meta: dict,
) -> dict:
    """Stream ``batches`` of (b, V, D) features, in the order of ``keys``, into a pano store at ``root``;
    ``angles`` (N, V, 2) are the views' [heading, elevation] in the same order. Returns meta."""
    angles = np.asarray(angles, dtype=np.float32)
    if angles.shape[0] != len(keys) or angles.ndim != 3 or angles.shape[2] != 2:
        raise ValueError(f"pano angles of shape {angles.shape}, expected ({len(keys)}, V, 2)")
    v = angles.shape[1]

    def checked():
        for batch in batches:
            if batch.ndim != 3 or batch.shape[1] != v:
                raise ValueError(f"pano batch of shape {batch.shape}, expected (b, {v}, D)")
            yield batch

    return write_store(root, "pano", keys, checked(), dtype, {**meta, "views": v}, {"angles": angles})


class PanoStore(MemmapStore):
    """``get(scan, vp)`` -> read-only (V, D) view features; ``angles(scan, vp)`` -> (V, 2) float32 radians."""

    kind, label = "pano", "panoramic"
    writer = "bsg extract-pano"

    def __init__(self, root: str | os.PathLike):
        super().__init__(root)
        path = self.root / "angles.npy"
        if not path.is_file():
            raise InputError(f"{self.root}: not a {self.label} store (missing angles.npy; write one with "
                             f"'{self.writer}')")
        self.view_angles = load_array(path)
        n = self.features.shape[0]
        if self.features.ndim != 3 or self.view_angles.shape != (n, self.features.shape[1], 2):
            raise FormatError(path, None, "shape", f"(N, V, 2) to match features.npy {tuple(self.features.shape)}",
                              tuple(self.view_angles.shape))
        if "views" in self.meta and self.meta["views"] != self.features.shape[1]:
            raise FormatError(self.root / "meta.json", None, "views", f"{self.features.shape[1]} as in features.npy "
                              f"(write it again with '{self.writer}')", self.meta["views"])

    def angles(self, scan: str, viewpoint: str) -> np.ndarray:
        try:
            return self.view_angles[self._rows[(scan, viewpoint)]]
        except KeyError:
            raise InputError(f"{self.root}: no {self.label} features for scan/viewpoint {scan}/{viewpoint}") from None


def _import_h5py(where):
    try:
        return importlib.import_module("h5py")
    except ImportError:
        raise InputError(f"{where}: reading DUET HDF5 features needs h5py: pip install '.[h5]'") from None


class DuetPanoStore:
    """DUET-format HDF5 view features (see the module docstring), read lazily: the file is opened on first use
    in each process (so the store pickles into DataLoader workers) and one dataset is read per ``get``.

    ``dim`` keeps the first ``dim`` columns (DUET's files may append more, e.g. class logits, after the feature).
    """

    def __init__(self, path: str | os.PathLike, dim: int | None = None):
        self.path = Path(path)
        h5py = _import_h5py(self.path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such HDF5 file (DUET view features)")
        try:
            with h5py.File(self.path, "r") as f:
                shapes = {name: f[name].shape for name in f.keys() if isinstance(f[name], h5py.Dataset)}
        except (OSError, KeyError, ValueError, RuntimeError) as e:
            raise FormatError(self.path, None, "file", "an HDF5 file", str(e).split("\n")[0]) from None
        self._names = {}
        for name, shape in shapes.items():
            key = split_scan_viewpoint(name)
            if key is None:
                raise FormatError(self.path, None, name, "a dataset named '<scan>_<viewpoint>'")
            if len(shape) != 2 or shape[0] != DUET_VIEWS:
                raise FormatError(self.path, None, name, f"shape ({DUET_VIEWS}, D)", shape)
            self._names[key] = name
        widths = {s[1] for s in shapes.values()}
        if len(widths) > 1:
            raise FormatError(self.path, None, "shape", "the same (36, D) for every dataset", sorted(widths))
        if not self._names:
            raise FormatError(self.path, None, "datasets", "at least one '<scan>_<viewpoint>' dataset", "none")
        width = widths.pop()
        if dim is not None and not 0 < dim <= width:
            raise InputError(f"{self.path}: dim {dim} outside 1..{width} (the datasets' width)")
        self.dim = width if dim is None else int(dim)
        self._angles = duet_angles()
        self._angles.setflags(write=False)
        self._file = None

    def __getstate__(self):
        return {**self.__dict__, "_file": None}

    @property
    def feature_shape(self) -> tuple[int, ...]:
        return (DUET_VIEWS, self.dim)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, key) -> bool:
        return tuple(key) in self._names

    def keys(self) -> list[tuple[str, str]]:
        return list(self._names)

    def _name(self, scan: str, viewpoint: str) -> str:
        try:
            return self._names[(scan, viewpoint)]
        except KeyError:
            raise InputError(f"{self.path}: no DUET features for scan/viewpoint {scan}/{viewpoint}") from None

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        name = self._name(scan, viewpoint)
        try:
            if self._file is None:
                self._file = _import_h5py(self.path).File(self.path, "r")
            features = np.asarray(self._file[name][:, : self.dim])
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:  # a damaged file read lazily
            raise FormatError(self.path, None, name, f"a readable ({DUET_VIEWS}, {self.dim}) dataset",
                              (str(e).splitlines() or [type(e).__name__])[0]) from None
        if features.dtype.kind != "f":
            raise FormatError(self.path, None, name, "float features", features.dtype.name)
        return features

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        return self.get(*key)

    def angles(self, scan: str, viewpoint: str) -> np.ndarray:
        """The fixed (36, 2) table of :func:`duet_angles` (read-only), for any known key."""
        self._name(scan, viewpoint)
        return self._angles

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def open_pano_store(path: str | os.PathLike) -> PanoStore | DuetPanoStore:
    """A store folder (``bsg extract-pano``) -> :class:`PanoStore`; a ``.h5`` / ``.hdf5`` file -> DUET."""
    p = Path(path)
    if p.is_dir():
        return PanoStore(p)
    if p.suffix.lower() in (".h5", ".hdf5"):
        return DuetPanoStore(p)
    raise InputError(f"{p}: not a panoramic store (expected a folder written by 'bsg extract-pano' or a DUET "
                     f".h5 / .hdf5 file)")
