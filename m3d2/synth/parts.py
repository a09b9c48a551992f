"""Mesh parts: the primitives the procedural objects are made of (boxes, cylinders, spheres).

Every part is a small triangle mesh with one albedo colour. Objects are lists of parts in an
object-local frame (footprint centred on x = y = 0, resting on z = 0, facing +y), placed in the world
with :func:`place_parts`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from m3d2.geometry import rotation_z


@dataclass
class Part:
    """A triangle mesh with one albedo colour: ``vertices`` (V, 3) float64 metres, ``faces`` (F, 3) int."""

    vertices: np.ndarray
    faces: np.ndarray
    color: np.ndarray  # (3,) RGB in [0, 1]

    @property
    def area(self) -> float:
        tri = self.vertices[self.faces]
        return float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)


def _translate(center) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = center
    return T


def box(size, center, color) -> Part:
    """Axis-aligned box of full ``size`` (3,) centred at ``center`` (3,)."""
    m = trimesh.creation.box(extents=np.asarray(size, dtype=np.float64), transform=_translate(center))
    return Part(np.asarray(m.vertices), np.asarray(m.faces), np.asarray(color, dtype=np.float64))


def cylinder(radius, height, bottom, color, sections=12) -> Part:
    """Vertical cylinder standing on ``bottom`` (3,)."""
    center = np.asarray(bottom, dtype=np.float64) + [0, 0, height / 2]
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=_translate(center))
    return Part(np.asarray(m.vertices), np.asarray(m.faces), np.asarray(color, dtype=np.float64))


def sphere(radius, center, color, subdivisions=1, squash=1.0) -> Part:
    """Icosphere of ``radius`` at ``center``; ``squash`` scales its height."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v = np.asarray(m.vertices) * [1.0, 1.0, squash] + np.asarray(center, dtype=np.float64)
    return Part(v, np.asarray(m.faces), np.asarray(color, dtype=np.float64))


def place_parts(parts: list[Part], yaw: float, position) -> list[Part]:
    """Rotate parts about +z by ``yaw`` and translate by ``position`` (3,)."""
    R = rotation_z(yaw)
    t = np.asarray(position, dtype=np.float64)
    return [Part(p.vertices @ R.T + t, p.faces, p.color) for p in parts]


def local_extent(parts: list[Part]) -> tuple[np.ndarray, np.ndarray]:
    """Tight axis-aligned bounds (lo, hi) of parts in their own frame."""
    v = np.concatenate([p.vertices for p in parts])
    return v.min(axis=0), v.max(axis=0)
