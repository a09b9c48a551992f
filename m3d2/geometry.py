"""Frames, cameras and boxes: the conventions every other module relies on.

World
    Matterport3D world: right-handed, z up, metres.
Camera
    OpenCV camera: x right, y down, z forward. Pixel ``(u, v)`` has its origin at the top-left
    corner of the image; pixel column ``c`` covers ``u in [c, c+1)`` so its centre is ``u = c + 0.5``.
    A point ``X_cam`` projects to ``(u, v) = (fx X/Z + cx, fy Y/Z + cy)``. A point is inside the image
    when ``0 <= u < W`` and ``0 <= v < H`` and ``Z > 0``.
    The Matterport ``.conf`` files store an OpenGL camera (looking down -z, y up); :func:`opengl_to_opencv`
    is the one place that converts between the two.
Ego frame of a viewpoint
    Origin at the panorama camera centre (the ``.house`` P line position), axes parallel to the world
    axes (the BEV grid is world-aligned, not rotated by heading).
Boxes
    7-DoF ``(cx, cy, cz, dx, dy, dz, yaw)``: gravity centre, full extents along the box's own x, y, z,
    ``yaw`` the rotation about +z from +x to the box's x axis. Canonical form: ``dx >= dy`` and
    ``yaw in [-pi/2, pi/2)``; :func:`canonical_boxes` produces it. Exporters convert to other conventions.
"""

from __future__ import annotations

import numpy as np

# Right-multiplying a camera-to-world matrix by this flips the camera's y and z axes.
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_to_opencv(cam_to_world: np.ndarray) -> np.ndarray:
    """Convert (..., 4, 4) OpenGL camera-to-world poses (``.conf``) to OpenCV camera-to-world poses.

    The conversion is its own inverse, so it also maps OpenCV poses back to OpenGL ones.
    """
    return np.asarray(cam_to_world, dtype=np.float64) @ GL_TO_CV


def rotation_z(yaw) -> np.ndarray:
    """(..., 3, 3) rotation matrices about +z by ``yaw`` radians."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def wrap_half_pi(yaw) -> np.ndarray:
    """Wrap angles to ``[-pi/2, pi/2)`` (a box is symmetric under a half turn)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return (yaw + np.pi / 2) % np.pi - np.pi / 2


def canonical_boxes(boxes: np.ndarray) -> np.ndarray:
    """Return (N, 7) boxes in canonical form: ``dx >= dy`` (swap and turn by 90 degrees) and
    ``yaw in [-pi/2, pi/2)``. The set of points each box covers is unchanged."""
    b = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    swap = b[:, 4] > b[:, 3]
    b[swap, 3], b[swap, 4] = b[swap, 4].copy(), b[swap, 3].copy()
    b[swap, 6] += np.pi / 2
    b[:, 6] = wrap_half_pi(b[:, 6])
    return b


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corners of (N, 7) boxes. Order: bottom face counter-clockwise seen from above
    starting at (-dx/2, -dy/2), then the top face in the same order."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    signs = np.array(
        [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
        dtype=np.float64,
    )
    local = signs[None] * b[:, None, 3:6] / 2  # (N, 8, 3)
    rot = rotation_z(b[:, 6])  # (N, 3, 3)
    return np.einsum("nij,nkj->nki", rot, local) + b[:, None, :3]


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points."""
    points = np.asarray(points, dtype=np.float64)
    return points @ T[:3, :3].T + T[:3, 3]


def project_points(K: np.ndarray, cam_to_world: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) world points with an OpenCV camera. Returns (N, 2) pixels ``(u, v)`` and (N,)
    depths ``Z`` (camera z; points with ``Z <= 0`` get meaningless pixels)."""
    cam = transform_points(invert_rigid(cam_to_world), points)
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam @ np.asarray(K, dtype=np.float64).T)[:, :2] / z[:, None]
    return uv, z


def inside_image(uv: np.ndarray, depth: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N,) mask of projections inside the image with positive depth (see the module docstring)."""
    u, v = uv[:, 0], uv[:, 1]
    return (depth > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)


def ego_from_world(origin: np.ndarray) -> np.ndarray:
    """The 4x4 world-to-ego transform of a viewpoint whose panorama centre is ``origin`` (3,)."""
    T = np.eye(4)
    T[:3, 3] = -np.asarray(origin, dtype=np.float64)
    return T
