"""A procedural in-memory stand-in for ``m3d2.shards.ShardReader``: boxes drawn as shaded solids in six cameras.

Same API and sample fields as the shard reader (``keys(split)``, ``sample(scan, viewpoint, images)``), so the
training engine, tests and benchmarks run without a build. Every sample is a pure function of
``(seed, split, index)``. Cameras follow the Matterport rig: six horizontal OpenCV cameras 60 degrees apart
at the ego origin, horizontal field of view about 61.5 degrees (fx = 0.84 W).
"""

from __future__ import annotations

import cv2
import numpy as np

from m3d2.annotations import SPLITS, load_classes
from m3d2.geometry import box_corners, canonical_boxes, project_points
from m3d2.shards.reader import ViewpointSample

FACES = ((0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))  # box_corners order
SHADE = (0.45, 1.0, 0.85, 0.7, 0.6, 0.75)


def horizontal_rig(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """K (6, 3, 3) and cam2ego (6, 4, 4) of six horizontal cameras at yaw 0, 60, ..., 300 degrees."""
    fx = 0.84 * width
    K = np.array([[fx, 0, width / 2], [0, fx, height / 2], [0, 0, 1]], dtype=np.float64)
    cam2ego = np.zeros((6, 4, 4))
    for k in range(6):
        phi = np.deg2rad(60.0 * k)
        forward, right, down = [np.cos(phi), np.sin(phi), 0], [np.sin(phi), -np.cos(phi), 0], [0, 0, -1]
        cam2ego[k, :3, :3] = np.array([right, down, forward]).T
        cam2ego[k, 3, 3] = 1.0
    return np.repeat(K[None], 6, axis=0), cam2ego


class ToyReader:
    """``counts`` maps a split to its number of viewpoints (one scan per split)."""

    def __init__(
        self,
        counts: dict[str, int],
        image_size: tuple[int, int] = (64, 80),
        seed: int = 0,
        max_boxes: int = 4,
        classes: tuple[int, ...] | None = None,
        camera_height: float = 1.4,
    ):
        self.counts = dict(counts)
        self.height, self.width = image_size
        self.seed, self.max_boxes, self.camera_height = seed, max_boxes, camera_height
        self.classes = tuple(classes) if classes is not None else tuple(range(len(load_classes())))
        self.colors = np.array([c.color for c in load_classes()], dtype=np.float64)
        self.K, self.cam2ego = horizontal_rig(self.width, self.height)

    @staticmethod
    def scan_of(split: str) -> str:
        return f"toy{SPLITS.index(split)}{split.replace('_', '')[:7]:0<7}"

    def keys(self, split: str | None = None) -> list[tuple[str, str]]:
        splits = [split] if split is not None else list(self.counts)
        return sorted((self.scan_of(s), f"vp{j:05d}") for s in splits for j in range(self.counts.get(s, 0)))

    def sample(self, scan: str, viewpoint: str, images: bool = True) -> ViewpointSample:
        split = next(s for s in self.counts if self.scan_of(s) == scan)
        index = int(viewpoint[2:])
        rng = np.random.default_rng([self.seed, SPLITS.index(split), index])
        boxes, class_ids = self._scene(rng)
        uv = [project_points(self.K[k], self.cam2ego[k], boxes[:, :3]) for k in range(6)]
        visible = np.zeros(len(boxes), dtype=np.uint8)
        for k, (p, z) in enumerate(uv):
            inside = (z > 0) & (p[:, 0] >= 0) & (p[:, 0] < self.width) & (p[:, 1] >= 0) & (p[:, 1] < self.height)
            visible |= (inside.astype(np.uint8) << k).astype(np.uint8)
        return ViewpointSample(
            scan=scan,
            viewpoint=viewpoint,
            split=split,
            position=np.array([index * 2.0, 0.0, self.camera_height]),
            images=self._render(boxes, class_ids) if images else None,
            K=self.K.copy(),
            cam2ego=self.cam2ego.copy(),
            boxes=boxes,
            class_ids=class_ids,
            object_ids=np.arange(len(boxes), dtype=np.int64),
            visible_cams=visible,
        )

    def _scene(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        n = int(rng.integers(1, self.max_boxes + 1))
        angles = rng.permutation(12)[:n] * (2 * np.pi / 12) + rng.uniform(-0.2, 0.2, n)  # spread around
        radius = rng.uniform(1.6, 4.2, n)
        size = np.stack([rng.uniform(0.5, 1.4, n), rng.uniform(0.4, 1.0, n), rng.uniform(0.4, 1.5, n)], -1)
        cz = -self.camera_height + size[:, 2] / 2  # standing on the floor
        boxes = np.column_stack(
            [radius * np.cos(angles), radius * np.sin(angles), cz, size, rng.uniform(-np.pi / 2, np.pi / 2, n)]
        )
        class_ids = np.asarray(self.classes, dtype=np.int64)[rng.integers(0, len(self.classes), n)]
        return canonical_boxes(boxes), class_ids

    def _render(self, boxes: np.ndarray, class_ids: np.ndarray) -> np.ndarray:
        """(6, H, W, 3) uint8: wall above the horizon, floor below, boxes painted far to near."""
        H, W = self.height, self.width
        out = np.empty((6, H, W, 3), dtype=np.uint8)
        corners = box_corners(boxes)  # (n, 8, 3)
        for k in range(6):
            img = np.empty((H, W, 3), dtype=np.uint8)
            img[: H // 2], img[H // 2 :] = (205, 200, 190), (110, 100, 90)
            uv, z = project_points(self.K[k], self.cam2ego[k], corners.reshape(-1, 3))
            uv, z = uv.reshape(-1, 8, 2), z.reshape(-1, 8)
            faces = [
                (z[i, list(f)].mean(), i, j)
                for i in range(len(boxes))
                for j, f in enumerate(FACES)
                if z[i, list(f)].min() > 0.05
            ]
            for _, i, j in sorted(faces, reverse=True):
                poly = np.round((uv[i, list(FACES[j])] - 0.5) * 16).astype(np.int32)  # OpenCV: centres at integers
                color = tuple(float(c) for c in self.colors[class_ids[i]] * SHADE[j])
                cv2.fillConvexPoly(img, poly, color, lineType=cv2.LINE_AA, shift=4)
            out[k] = img
        return out
