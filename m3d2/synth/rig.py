"""The panorama camera rig: 3 cameras (up, horizontal, down) x 6 yaw stops, like the Matterport Pro camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REAL_SIZE = (1280, 1024)  # width, height of the real undistorted images
PITCHES_DEG = (41.0, 0.0, -42.0)  # camera 0 looks up, 1 is horizontal, 2 looks down
CAMERA_DZ = (0.07, 0.0, -0.07)  # vertical offsets of the three cameras from the panorama centre
CAMERA_FORWARD = 0.03  # the cameras sit a little in front of the rotation axis
NUM_YAWS = 6


@dataclass(frozen=True)
class RigCamera:
    """One of the 18 cameras of a panorama: ``K`` (3, 3) and ``cam_to_world`` (4, 4), OpenCV camera."""

    camera: int
    yaw: int
    K: np.ndarray
    cam_to_world: np.ndarray


def sample_intrinsics(rng: np.random.Generator, width: int, height: int) -> list[np.ndarray]:
    """Per-camera intrinsics like the real ones (fx ~ 1076 at 1280 x 1024), scaled to ``width`` x ``height``."""
    sx, sy = width / REAL_SIZE[0], height / REAL_SIZE[1]
    out = []
    for _ in range(3):
        f = rng.uniform(1068.0, 1084.0)
        K = np.array(
            [
                [f * sx, 0.0, (640.0 + rng.uniform(-8, 8)) * sx],
                [0.0, (f + rng.uniform(-1.5, 1.5)) * sy, (512.0 + rng.uniform(-8, 8)) * sy],
                [0.0, 0.0, 1.0],
            ]
        )
        out.append(K)
    return out


def camera_rotation(heading: float, pitch: float) -> np.ndarray:
    """(3, 3) OpenCV camera-to-world rotation looking along ``heading`` (radians from +x, counter-clockwise
    about +z) tilted up by ``pitch``: columns are the camera's right, down and forward axes in the world."""
    c, s = np.cos(heading), np.sin(heading)
    forward = np.array([np.cos(pitch) * c, np.cos(pitch) * s, np.sin(pitch)])
    right = np.array([s, -c, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def panorama_rig(
    rng: np.random.Generator, center: np.ndarray, intrinsics: list[np.ndarray]
) -> tuple[float, list[RigCamera]]:
    """The 18 cameras of a panorama at ``center`` (3,). Returns the rig's heading offset (radians) and the
    cameras in (camera, yaw) order. Yaw stop ``k`` looks along ``offset + k * 60 degrees``."""
    offset = float(rng.uniform(0, 2 * np.pi))
    cams = []
    for cam in range(3):
        pitch = np.deg2rad(PITCHES_DEG[cam] + rng.uniform(-0.5, 0.5))
        for k in range(NUM_YAWS):
            heading = offset + k * np.pi / 3
            R = camera_rotation(heading, pitch)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = (
                center + CAMERA_FORWARD * np.array([np.cos(heading), np.sin(heading), 0.0]) + [0, 0, CAMERA_DZ[cam]]
            )
            cams.append(RigCamera(cam, k, intrinsics[cam], T))
    return offset, cams


def pixel_directions(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H * W, 3) float32 camera-frame directions through pixel centres (row-major), z component 1."""
    u = np.arange(width, dtype=np.float64) + 0.5
    v = np.arange(height, dtype=np.float64) + 0.5
    uu, vv = np.meshgrid(u, v)
    pix = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
    return (pix @ np.linalg.inv(K).T).astype(np.float32)


def pixel_rays(K: np.ndarray, cam_to_world: np.ndarray, width: int, height: int, directions=None) -> np.ndarray:
    """(H * W, 6) float32 rays (origin, direction) through pixel centres, row-major. Directions have camera
    z component 1, so a ray parameter t equals the z-depth. ``directions`` may pass a cached
    :func:`pixel_directions` of the same K and size."""
    if directions is None:
        directions = pixel_directions(K, width, height)
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = cam_to_world[:3, 3]
    rays[:, 3:] = directions @ cam_to_world[:3, :3].T.astype(np.float32)
    return rays
