"""The viewpoints of a scan and their six horizontal cameras (``i1_0 .. i1_5``) with K and camera-to-ego.

Viewpoints are the included nodes of the connectivity graph when a connectivity file is given, else every
panorama of the ``.house`` file; they are sorted by name. The ego frame of a viewpoint has its origin at the
``.house`` panorama position and world-aligned axes, so ``cam2ego`` is the OpenCV camera-to-world of the
``.conf`` image (:func:`m3d2.geometry.opengl_to_opencv`) with that position subtracted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from m3d2.errors import FormatError
from m3d2.geometry import opengl_to_opencv
from m3d2.io.conf import CameraConf
from m3d2.io.connectivity import ConnectivityNode
from m3d2.io.house import House
from m3d2.io.images import HORIZONTAL_CAMERA, color_image_name
from m3d2.io.layout import ScanPaths
from m3d2.shards.schema import NUM_CAMERAS


@dataclass
class ScanViewpoints:
    """V viewpoints of one scan with their six horizontal cameras each.

    ``names`` (V,) sorted; ``positions`` (V, 3) world; ``heights`` (V,) camera height above the floor
    (NaN when unknown); ``K`` (V, 6, 3, 3); ``cam2world`` and ``cam2ego`` (V, 6, 4, 4) OpenCV cameras;
    ``sizes`` (V, 6, 2) int64 ``(width, height)``; ``images`` (V, 6) JPEG paths relative to the scans folder;
    ``depth_images`` (V, 6) the depth PNG paths of the same cameras (the ``.conf`` scan lines pair them), relative
    to the scans folder (read only by ``--with-depth`` builds).
    """

    names: list
    positions: np.ndarray
    heights: np.ndarray
    K: np.ndarray
    cam2world: np.ndarray
    cam2ego: np.ndarray
    sizes: np.ndarray
    images: list
    depth_images: list

    def __len__(self) -> int:
        return len(self.names)

    def camera_centres(self) -> np.ndarray:
        """(V, 6, 3) world positions of the camera centres."""
        return self.cam2world[:, :, :3, 3]


def viewpoint_names(house: House, nodes: list[ConnectivityNode] | None, where: str | os.PathLike) -> list[str]:
    """Sorted viewpoint names: included connectivity nodes (each must be a ``.house`` panorama) or all panoramas."""
    panoramas = {p.name for p in house.panoramas}
    if nodes is None:
        return sorted(panoramas)
    names = sorted(n.image_id for n in nodes if n.included)
    missing = [n for n in names if n not in panoramas]
    if missing:
        raise FormatError(where, None, "image_id", "the name of a panorama of the .house file", missing[0])
    return names


def scan_viewpoints(paths: ScanPaths, house: House, conf: CameraConf, nodes: list[ConnectivityNode] | None,
                    connectivity_path: str | os.PathLike | None = None) -> ScanViewpoints:
    """Collect the viewpoints and cameras of one scan (see the module docstring). A missing ``.conf`` scan line
    or ``.house`` I line for one of the six images raises FormatError naming the file and the image."""
    names = viewpoint_names(house, nodes, connectivity_path or paths.house)
    position = {p.name: np.asarray(p.position, dtype=np.float64) for p in house.panoramas}
    height = {n.image_id: n.height for n in nodes} if nodes is not None else {}
    by_color = conf.by_color_name()
    # I lines name their panorama by index (and by name); the index is the reference
    image_size = {(house.panoramas[im.panorama].name if im.panorama >= 0 else im.name, im.camera, im.yaw):
                  (im.width, im.height) for im in house.images}
    V = len(names)
    K = np.zeros((V, NUM_CAMERAS, 3, 3))
    cam2world = np.zeros((V, NUM_CAMERAS, 4, 4))
    sizes = np.zeros((V, NUM_CAMERAS, 2), dtype=np.int64)
    images, depth_images = [], []
    rel_color = paths.color_dir.relative_to(paths.scans_root)
    rel_depth = paths.depth_dir.relative_to(paths.scans_root)
    for v, name in enumerate(names):
        row, depth_row = [], []
        for k in range(NUM_CAMERAS):
            color = color_image_name(name, HORIZONTAL_CAMERA, k)
            scan_line = by_color.get(color)
            if scan_line is None:
                raise FormatError(paths.conf, None, "scan", f"a scan line for the image {color}", "none")
            size = image_size.get((name, HORIZONTAL_CAMERA, k))
            if size is None:
                raise FormatError(paths.house, None, "I", f"an I line for panorama {name} camera 1 yaw {k}", "none")
            K[v, k] = scan_line.K
            cam2world[v, k] = opengl_to_opencv(scan_line.cam_to_world)
            sizes[v, k] = size
            row.append((rel_color / color).as_posix())
            depth_row.append((rel_depth / scan_line.depth_name).as_posix())
        images.append(row)
        depth_images.append(depth_row)
    positions = np.array([position[n] for n in names], dtype=np.float64).reshape(V, 3)
    cam2ego = cam2world.copy()
    cam2ego[:, :, :3, 3] -= positions[:, None, :]
    heights = np.array([height.get(n, np.nan) for n in names], dtype=np.float64)
    return ScanViewpoints(names, positions, heights, K, cam2world, cam2ego, sizes, images, depth_images)
