"""Feature stores made up for navigator tests: deterministic per viewpoint, no detector needed."""

from __future__ import annotations

import zlib

import numpy as np

from bsg.nav.world import NavWorld

# A navigator small enough for the tests (--set overrides of nav_demo / pretrain_demo).
TINY_NAVIGATOR = [
    "model.hidden=32",
    "model.num_heads=4",
    "model.ffn_dim=64",
    "model.text_layers=1",
    "model.pano_layers=1",
    "model.bsg_layers=1",
    "model.dropout=0.0",
    "train.device=cpu",
]


def cell_grid(n: int = 11, half: float = 5.0) -> np.ndarray:
    c = (np.arange(n) + 0.5) / n * 2 * half - half
    yy, xx = np.meshgrid(c, c, indexing="ij")
    return np.stack([xx, yy], -1).reshape(-1, 2).astype(np.float32)


class FakeBev:
    """(121, D) per viewpoint: the cell coordinates (x, y) in the first two channels, a viewpoint code after."""

    def __init__(self, world: NavWorld, dim: int = 8):
        self.cell_centres = cell_grid()
        self._f = {}
        for scan in world.scans():
            for vp in world.graph(scan).ids:
                rng = np.random.default_rng(zlib.crc32(f"{scan}/{vp}".encode()))
                f = rng.normal(size=(len(self.cell_centres), dim)).astype(np.float32)
                f[:, :2] = self.cell_centres
                self._f[(scan, vp)] = f

    def keys(self):
        return self._f.keys()

    def get(self, scan, vp):
        return self._f[(scan, vp)]


class FakePano:
    """18 views per viewpoint (6 headings x 3 elevations) with a per-viewpoint code and the view's direction."""

    def __init__(self, world: NavWorld, dim: int = 8):
        h = np.tile(np.arange(6) * np.pi / 3, 3)
        e = np.repeat([-np.pi / 6, 0.0, np.pi / 6], 6)
        self._angles = np.stack([h, e], -1).astype(np.float32)
        self._f = {}
        for scan in world.scans():
            for vp in world.graph(scan).ids:
                rng = np.random.default_rng(zlib.crc32(f"pano/{scan}/{vp}".encode()))
                self._f[(scan, vp)] = rng.normal(size=(18, dim)).astype(np.float32)

    def keys(self):
        return self._f.keys()

    def get(self, scan, vp):
        return self._f[(scan, vp)]

    def angles(self, scan, vp):
        return self._angles
