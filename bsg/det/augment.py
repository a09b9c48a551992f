"""Exact geometric augmentation of a viewpoint: a turn of the ego frame about +z and a mirror y -> -y.

Both change the scene's coordinates, not its content, so images, intrinsics, poses and boxes stay consistent
(a box centre projects to the same pixel before and after a turn, to the mirrored pixel after a mirror):

- turn by ``angle``: the rig is a ring of cameras, so the images do not change; ``cam2ego`` is left-multiplied
  by the rotation, box centres are rotated and ``angle`` is added to the yaws.
- mirror: every image is flipped left-right (pixel ``u -> W - u`` in m3d2.geometry's continuous pixels), the
  cameras are mirrored with it (``K' = P K F``, ``cam2ego' = M cam2ego F`` with ``M = diag(1, -1, 1)`` on the
  ego frame, ``F = diag(-1, 1, 1)`` on the camera frame, ``P`` the pixel flip), so ``cam2ego'`` stays a proper
  rigid transform; box ``cy -> -cy`` and ``yaw -> -yaw``.

Boxes come back canonical (m3d2.geometry). Arrays: images (N, H, W, 3), K (N, 3, 3), cam2ego (N, 4, 4),
boxes (n, 7) in the ego frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from m3d2.geometry import canonical_boxes, rotation_z

CAMERA_FLIP = np.diag([-1.0, 1.0, 1.0, 1.0])  # F: camera x -> -x
EGO_MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])  # M: ego y -> -y


def turn_boxes(boxes: np.ndarray, angle: float) -> np.ndarray:
    """(n, 7) boxes in the ego frame turned by ``angle`` radians about +z: centres rotated, ``angle`` added to the
    yaws; canonical."""
    b = np.array(boxes, dtype=np.float64).reshape(-1, 7)
    b[:, :3] = b[:, :3] @ rotation_z(angle).T
    b[:, 6] += angle
    return canonical_boxes(b)


def mirror_boxes(boxes: np.ndarray) -> np.ndarray:
    """(n, 7) boxes mirrored in the ego x-z plane: ``cy -> -cy``, ``yaw -> -yaw``; canonical."""
    b = np.array(boxes, dtype=np.float64).reshape(-1, 7)
    b[:, 1], b[:, 6] = -b[:, 1], -b[:, 6]
    return canonical_boxes(b)


def turn_cameras(cam2ego: np.ndarray, angle: float) -> np.ndarray:
    """(..., 4, 4) camera poses with the ego frame turned by ``angle`` radians about +z."""
    T = np.eye(4)
    T[:3, :3] = rotation_z(angle)
    return T @ np.asarray(cam2ego, dtype=np.float64)


def mirror_cameras(K: np.ndarray, cam2ego: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3, 3) intrinsics and (..., 4, 4) poses of cameras whose ``width``-pixel images are flipped left-right,
    with the ego frame mirrored (y -> -y): ``K' = P K F``, ``cam2ego' = M cam2ego F``."""
    pixel_flip = np.array([[-1.0, 0.0, width], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    K_new = pixel_flip @ np.asarray(K, dtype=np.float64) @ CAMERA_FLIP[:3, :3]
    return K_new, EGO_MIRROR @ np.asarray(cam2ego, dtype=np.float64) @ CAMERA_FLIP


def rotate_viewpoint(cam2ego: np.ndarray, boxes: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Turn the ego frame by ``angle`` radians about +z. Returns the new cam2ego (N, 4, 4) and boxes (n, 7)."""
    return turn_cameras(cam2ego, angle), turn_boxes(boxes, angle)


def mirror_viewpoint(
    images: np.ndarray, K: np.ndarray, cam2ego: np.ndarray, boxes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mirror the viewpoint in the ego x-z plane (y -> -y). Returns images, K, cam2ego and boxes."""
    K_new, cam2ego_new = mirror_cameras(K, cam2ego, images.shape[2])
    return np.ascontiguousarray(images[:, :, ::-1]), K_new, cam2ego_new, mirror_boxes(boxes)


@dataclass(frozen=True)
class GeometricAugment:
    """Random turn uniform in ``[-max_rotation, max_rotation]`` degrees and mirror with probability
    ``mirror_prob``; the draw is a pure function of ``(seed, epoch, index)`` (same in every worker process,
    and on resume)."""

    max_rotation: float = 0.0
    mirror_prob: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        return self.max_rotation > 0 or self.mirror_prob > 0

    def draw(self, epoch: int, index: int) -> tuple[float, bool]:
        """The turn (radians) and whether to mirror, for item ``index`` of epoch ``epoch``."""
        rng = np.random.default_rng([self.seed, epoch, index])
        angle = math.radians(rng.uniform(-self.max_rotation, self.max_rotation))
        return angle, bool(rng.random() < self.mirror_prob)

    def __call__(self, images, K, cam2ego, boxes, epoch: int, index: int):
        angle, mirror = self.draw(epoch, index)
        if self.max_rotation > 0:
            cam2ego, boxes = rotate_viewpoint(cam2ego, boxes, angle)
        if mirror:
            images, K, cam2ego, boxes = mirror_viewpoint(images, K, cam2ego, boxes)
        return images, K, cam2ego, boxes
