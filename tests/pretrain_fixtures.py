"""An object store made up for the pretraining tests: the world's BBoxes.json objects, deterministic per viewpoint."""

from __future__ import annotations

import zlib

import numpy as np

from bsg.nav.world import NavWorld


class FakeObjects:
    """Per viewpoint: its BBoxes.json objects (REVERIE's targets among them) plus two more, each with a feature, a
    world heading / elevation and one of the 17 class ids drawn from the viewpoint's code."""

    def __init__(self, world: NavWorld, dim: int = 8):
        boxes = world.bboxes()
        self._f, self._meta = {}, {}
        for scan in world.scans():
            for vp in world.graph(scan).ids:
                rng = np.random.default_rng(zlib.crc32(f"obj/{scan}/{vp}".encode()))
                ids = sorted(boxes.get((scan, vp), {})) + [10_000, 10_001]
                m = len(ids)
                angles = np.stack([rng.uniform(-np.pi, np.pi, m), rng.uniform(-0.5, 0.5, m)], -1)
                self._f[(scan, vp)] = rng.normal(size=(m, dim)).astype(np.float32)
                self._meta[(scan, vp)] = (
                    np.asarray(ids, dtype=np.int64),
                    angles.astype(np.float32),
                    rng.integers(0, 17, m).astype(np.int64),
                )
        self.feature_shape = (dim,)

    def keys(self):
        return self._f.keys()

    def get(self, scan, vp):
        return self._f[(scan, vp)]

    def objects(self, scan, vp):
        return self._meta[(scan, vp)]
