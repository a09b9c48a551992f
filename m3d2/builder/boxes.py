"""Oriented boxes of the target objects of a house: PCA of the mesh vertices (the paper's method) or the O lines.

An object's faces are the mesh faces whose ``segment_id`` equals its ``.house`` O index. PCA box: the
principal axis of the x, y distribution of the object's surface gives the yaw (area-weighted, which equals the
PCA of the vertices of a uniformly meshed surface and is not tilted by small parts with many vertices; for a
nearly square or round footprint, where that axis is unstable, the minimum-area enclosing rectangle gives it);
the extents are the tight ranges of the vertices along the two box axes and along z, the centre the middle of
those ranges (so the box encloses every vertex). ``house`` box: :meth:`m3d2.io.house.HouseObject.box`. Boxes are world
frame, canonical (:func:`m3d2.geometry.canonical_boxes`).

Objects of the 17 classes that get no box are counted by reason (:data:`SKIP_REASONS`); objects of other
mpcat40 classes (wall, floor, curtain, ...) are counted by mpcat40 name, they are not errors.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from m3d2.annotations import class_by_mpcat40
from m3d2.geometry import canonical_boxes
from m3d2.io.house import House
from m3d2.io.ply import HouseMesh, faces_by_segment

BOX_SOURCES = ("pca", "house")
SKIP_REASONS = ("no_faces", "too_few_vertices", "degenerate")


@dataclass
class ObjectBoxes:
    """The boxed objects of one house, ordered by object id.

    ``object_ids`` (M,) int64 O indices; ``class_ids`` (M,) int64; ``class_names``, ``categories`` (M,) str;
    ``regions`` (M,) int64; ``boxes`` (M, 7) float64 world frame canonical; ``num_points`` (M,) int64 distinct
    vertices of the object's faces. ``skipped`` counts target objects without a box by reason,
    ``non_target`` every other object by mpcat40 name (``none`` for objects without a category).
    """

    object_ids: np.ndarray
    class_ids: np.ndarray
    class_names: list
    categories: list
    regions: np.ndarray
    boxes: np.ndarray
    num_points: np.ndarray
    skipped: dict = field(default_factory=dict)
    non_target: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.object_ids)


# Principal variances closer than this ratio leave the PCA axis unstable (a square or round footprint).
ISOTROPY = 0.8


def min_area_yaw(xy: np.ndarray) -> float | None:
    """Yaw of the minimum-area rectangle enclosing (N, 2) points (one of the convex hull's edge directions),
    or None when the points span no area."""
    try:
        hull = xy[ConvexHull(xy).vertices]
    except QhullError:
        return None
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.arctan2(edges[:, 1], edges[:, 0])  # (H,)
    c, s = np.cos(angles), np.sin(angles)
    u = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]  # (H, H) along each edge
    v = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    area = np.ptp(u, axis=1) * np.ptp(v, axis=1)
    return float(angles[int(np.argmin(area))])


def surface_covariance(triangles: np.ndarray) -> np.ndarray:
    """(2, 2) covariance of the x, y of points spread uniformly over the surface of (K, 3, 3) triangles (exact
    second moments: a triangle with vertices v_i and area A contributes A / 12 (sum v_i v_i^T + s s^T), s = sum
    v_i). Zero-area input falls back to the covariance of the vertices."""
    tri = np.asarray(triangles, dtype=np.float64)
    xy = tri[:, :, :2] - tri[:, :, :2].reshape(-1, 2).mean(axis=0)  # (K, 3, 2), centred for precision
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2  # (K,)
    total = area.sum()
    if not total > 0:
        flat = xy.reshape(-1, 2)
        return np.cov(flat.T, bias=True)
    s = xy.sum(axis=1)  # (K, 2)
    second = np.einsum("kvi,kvj->kij", xy, xy) + np.einsum("ki,kj->kij", s, s)  # (K, 2, 2), times A / 12
    mean = (area[:, None] * s).sum(axis=0) / (3 * total)
    return np.einsum("k,kij->ij", area, second) / (12 * total) - np.outer(mean, mean)


def pca_box(points: np.ndarray, triangles: np.ndarray | None = None) -> np.ndarray:
    """(7,) canonical box enclosing (N, 3) ``points``: yaw from the principal axis of the x, y distribution,
    tight ranges along that axis, its perpendicular and z, centre in the middle of the ranges.

    The distribution is the surface of ``triangles`` (K, 3, 3) when given (area-weighted, so a small densely
    meshed part such as a handle does not tilt the axis), else the points themselves. When the two principal
    variances are within :data:`ISOTROPY` of each other the principal axis is set by noise, so the yaw of the
    minimum-area enclosing rectangle is used instead (exact for a square footprint; for a round one any yaw
    encloses it equally well)."""
    p = np.asarray(points, dtype=np.float64)
    xy = p[:, :2] - p[:, :2].mean(axis=0)
    cov = surface_covariance(triangles) if triangles is not None else xy.T @ xy / len(xy)
    vals, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    yaw = float(np.arctan2(vecs[1, 1], vecs[0, 1]))
    if vals[0] > ISOTROPY * vals[1]:
        fallback = min_area_yaw(xy)
        yaw = yaw if fallback is None else fallback
    axes = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])  # rows: box x, box y
    local = p[:, :2] @ axes.T  # (N, 2) coordinates along the box axes
    lo = np.r_[local.min(axis=0), p[:, 2].min()]
    hi = np.r_[local.max(axis=0), p[:, 2].max()]
    mid = (lo + hi) / 2
    centre_xy = axes.T @ mid[:2]
    return canonical_boxes(np.r_[centre_xy, mid[2], hi - lo, yaw])[0]


def object_boxes(house: House, mesh: HouseMesh, source: str = "pca", min_vertices: int = 4,
                 min_extent: float = 0.01) -> ObjectBoxes:
    """Boxes of the objects of the 17 classes (see the module docstring).

    Skip reasons, checked in this order: ``no_faces`` (no mesh face carries the object's index; also for
    ``source="house"``, so both sources box the same objects), ``too_few_vertices`` (fewer than
    ``min_vertices`` distinct vertices), ``degenerate`` (an extent below ``min_extent`` metres).
    """
    if source not in BOX_SOURCES:
        raise ValueError(f"box source must be one of {BOX_SOURCES}, got {source!r}")
    classes = class_by_mpcat40()
    groups = faces_by_segment(mesh)
    skipped, non_target = Counter(), Counter()
    rows = []
    for obj in house.objects:
        cat = house.object_category(obj)
        info = classes.get(cat.mpcat40_index) if cat is not None else None
        if info is None:
            non_target[cat.mpcat40_name if cat is not None else "none"] += 1
            continue
        faces = groups.get(obj.index)
        if faces is None or len(faces) == 0:
            skipped["no_faces"] += 1
            continue
        vertex_ids = np.unique(faces)
        if len(vertex_ids) < min_vertices:
            skipped["too_few_vertices"] += 1
            continue
        if source == "pca":
            box = pca_box(mesh.vertices[vertex_ids], mesh.vertices[faces])
        else:
            box = obj.box()
        if (box[3:6] < min_extent).any():
            skipped["degenerate"] += 1
            continue
        rows.append((obj.index, info.class_id, info.name, cat.mapping_name, obj.region, box, len(vertex_ids)))
    return ObjectBoxes(
        object_ids=np.array([r[0] for r in rows], dtype=np.int64),
        class_ids=np.array([r[1] for r in rows], dtype=np.int64),
        class_names=[r[2] for r in rows],
        categories=[r[3] for r in rows],
        regions=np.array([r[4] for r in rows], dtype=np.int64),
        boxes=np.array([r[5] for r in rows], dtype=np.float64).reshape(-1, 7),
        num_points=np.array([r[6] for r in rows], dtype=np.int64),
        skipped={k: skipped[k] for k in SKIP_REASONS if skipped[k]},
        non_target=dict(sorted(non_target.items())),
    )
