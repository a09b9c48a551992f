"""Exact rotated 3D IoU of yaw-only boxes, vectorised over pairs (pure numpy, no I/O).

Boxes follow :mod:`m3d2.geometry`: ``(cx, cy, cz, dx, dy, dz, yaw)`` rows, gravity centre, full extents
(metres, all > 0), yaw in radians about +z. Canonical form is not required: the IoU of a box is the same
after ``yaw + pi`` or after swapping ``dx, dy`` and turning by 90 degrees.

The BEV intersection of two rectangles is found by Sutherland-Hodgman clipping of the first rectangle by the
four half-planes of the second, for all pairs at once; its area (shoelace) times the vertical overlap is the
intersection volume. Parallel, touching and nested boxes need no special case: a vertex on a clipping line
counts as inside, so touching boxes give a degenerate polygon of zero area.
"""

from __future__ import annotations

import numpy as np

# Pairs per vectorised step: small enough for the temporaries (a few MB) to stay in cache.
_CHUNK = 1 << 12


def _as_boxes(boxes) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 7:
        raise ValueError(f"expected boxes of shape (N, 7), got {b.shape}")
    return b


def _next(values: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The value of the next vertex, cyclic over the ``count[k]`` valid slots of row k (axis 1)."""
    out = np.roll(values, -1, axis=1)
    rows = np.flatnonzero(count > 0)
    out[rows, count[rows] - 1] = values[rows, 0]
    return out


def _clip(verts: np.ndarray, count: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip convex polygons by one half-plane each.

    ``verts`` (K, V, 2) holds ``count[k]`` valid vertices first, in order; ``dist`` (K, V) is the signed
    distance of each vertex to the clipping line, >= 0 inside. Returns the clipped polygons in the same
    layout (a convex polygon gains at most one vertex; the width follows the largest count).
    """
    K, V = dist.shape
    valid = np.arange(V)[None] < count[:, None]  # (K, V)
    dist_next = _next(dist, count)
    inside = dist >= 0
    keep = valid & inside
    crossing = valid & (inside != (dist_next >= 0))  # here dist - dist_next != 0
    # Output order per edge i: its start vertex if kept, then the crossing point if any.
    per_edge = keep.astype(np.int64) + crossing
    start = np.cumsum(per_edge, 1) - per_edge  # (K, V) output slot of edge i's first point
    new_count = per_edge.sum(1)
    out = np.zeros((K, max(int(new_count.max(initial=0)), 1), 2))
    rows, cols = np.nonzero(keep)
    out[rows, start[rows, cols]] = verts[rows, cols]
    rows, cols = np.nonzero(crossing)
    p, q = verts[rows, cols], _next(verts, count)[rows, cols]
    d, d_next = dist[rows, cols], dist_next[rows, cols]
    out[rows, start[rows, cols] + keep[rows, cols]] = p + (d / (d - d_next))[:, None] * (q - p)
    return out, new_count


def _shoelace(verts: np.ndarray, count: np.ndarray) -> np.ndarray:
    """(K,) areas of polygons stored as in :func:`_clip` (counter-clockwise gives positive area)."""
    verts_next = _next(verts, count)
    cross = verts[..., 0] * verts_next[..., 1] - verts_next[..., 0] * verts[..., 1]  # (K, V)
    valid = np.arange(verts.shape[1])[None] < count[:, None]
    return np.abs(0.5 * np.where(valid, cross, 0.0).sum(1))


def bev_corners(boxes: np.ndarray, centred: bool = False) -> np.ndarray:
    """(K, 4, 2) x-y corners of (K, 7) boxes in the order of :func:`m3d2.geometry.box_corners`' bottom face
    (counter-clockwise from ``(-dx/2, -dy/2)``), computed without the 3D corners; relative to each box's
    centre if ``centred``."""
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    sx = np.array([-0.5, 0.5, 0.5, -0.5])[None] * boxes[:, 3:4]  # (K, 4) local x of the corners
    sy = np.array([-0.5, -0.5, 0.5, 0.5])[None] * boxes[:, 4:5]
    x, y = c[:, None] * sx - s[:, None] * sy, s[:, None] * sx + c[:, None] * sy
    if not centred:
        x, y = x + boxes[:, 0:1], y + boxes[:, 1:2]
    return np.stack([x, y], -1)


def _bev_intersection_chunk(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    origin = a[:, :2]  # work relative to the centre of a: keeps precision for tiny boxes far from 0
    verts = bev_corners(a, centred=True)  # (K, 4, 2), counter-clockwise
    count = np.full(len(a), 4)
    cx, cy = b[:, 0] - origin[:, 0], b[:, 1] - origin[:, 1]  # centre of b
    c, s = np.cos(b[:, 6]), np.sin(b[:, 6])  # b's x axis (c, s), y axis (-s, c)
    for nx, ny, half in ((c, s, b[:, 3]), (-c, -s, b[:, 3]), (-s, c, b[:, 4]), (s, -c, b[:, 4])):
        px, py = verts[..., 0] - cx[:, None], verts[..., 1] - cy[:, None]
        dist = half[:, None] / 2 - (px * nx[:, None] + py * ny[:, None])  # (K, V), >= 0 inside
        verts, count = _clip(verts, count, dist)
    return _shoelace(verts, count)


def paired_bev_intersection(boxes_a, boxes_b) -> np.ndarray:
    """(K,) BEV (x-y) intersection areas in m^2 of the pairs ``boxes_a[k]``, ``boxes_b[k]`` (both (K, 7))."""
    a, b = _as_boxes(boxes_a), _as_boxes(boxes_b)
    if len(a) != len(b):
        raise ValueError(f"paired boxes need equal lengths, got {len(a)} and {len(b)}")
    # Pairs whose circumscribed circles do not overlap cannot intersect (touching circles: one point at most).
    reach = 0.5 * (np.hypot(a[:, 3], a[:, 4]) + np.hypot(b[:, 3], b[:, 4]))
    near = np.flatnonzero(np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]) < reach)
    out = np.zeros(len(a))
    for start in range(0, len(near), _CHUNK):
        idx = near[start : start + _CHUNK]
        out[idx] = _bev_intersection_chunk(a[idx], b[idx])
    return out


def paired_bev_iou(boxes_a, boxes_b) -> np.ndarray:
    """(K,) BEV IoU of the pairs ``boxes_a[k]``, ``boxes_b[k]`` (both (K, 7))."""
    a, b = _as_boxes(boxes_a), _as_boxes(boxes_b)
    inter = paired_bev_intersection(a, b)
    union = a[:, 3] * a[:, 4] + b[:, 3] * b[:, 4] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def paired_box_iou_3d(boxes_a, boxes_b) -> np.ndarray:
    """(K,) 3D IoU of the pairs ``boxes_a[k]``, ``boxes_b[k]`` (both (K, 7)): BEV intersection area times
    vertical overlap, over the union volume."""
    a, b = _as_boxes(boxes_a), _as_boxes(boxes_b)
    top = np.minimum(a[:, 2] + a[:, 5] / 2, b[:, 2] + b[:, 5] / 2)
    bottom = np.maximum(a[:, 2] - a[:, 5] / 2, b[:, 2] - b[:, 5] / 2)
    height = np.maximum(top - bottom, 0.0)
    inter = np.zeros(len(a))
    overlap = np.flatnonzero(height > 0)
    inter[overlap] = paired_bev_intersection(a[overlap], b[overlap]) * height[overlap]
    union = a[:, 3:6].prod(1) + b[:, 3:6].prod(1) - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def _all_pairs(fn, boxes_a, boxes_b, max_pairs: int = 1 << 20) -> np.ndarray:
    """Evaluate a paired IoU ``fn`` on every (a, b) pair, in row blocks of at most ``max_pairs`` pairs."""
    a, b = _as_boxes(boxes_a), _as_boxes(boxes_b)
    n, m = len(a), len(b)
    out = np.zeros((n, m))
    if n == 0 or m == 0:
        return out
    rows = max(1, max_pairs // m)
    for start in range(0, n, rows):
        block = a[start : start + rows]
        out[start : start + len(block)] = fn(np.repeat(block, m, 0), np.tile(b, (len(block), 1))).reshape(-1, m)
    return out


def box_iou_3d(boxes_a, boxes_b) -> np.ndarray:
    """(N, M) 3D IoU matrix of (N, 7) and (M, 7) boxes (see the module docstring for the convention)."""
    return _all_pairs(paired_box_iou_3d, boxes_a, boxes_b)


def bev_iou(boxes_a, boxes_b) -> np.ndarray:
    """(N, M) BEV IoU matrix (rotated rectangles in the x-y plane) of (N, 7) and (M, 7) boxes."""
    return _all_pairs(paired_bev_iou, boxes_a, boxes_b)
