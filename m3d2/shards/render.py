"""Pictures of one viewpoint: a bird's-eye view of the boxes and camera frusta beside the six images with the
projected box outlines (a matplotlib Figure rendered by Agg, OpenCV for drawing on the images).

BEV: the ego frame seen from above, x to the right, y up, metres; each box is its footprint in its class colour
with a tick from the centre to the middle of its +x face (the heading); each camera's horizontal field of view
is a wedge from its centre. Images: box edges projected with K and cam2ego, clipped at a near plane; boxes
whose centre the camera sees (``visible_cams`` bit) are drawn thick, the others thin.
"""

from __future__ import annotations

import cv2
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from m3d2.annotations import load_classes
from m3d2.geometry import box_corners, invert_rigid

# Corner pairs of the 12 box edges (m3d2.geometry.box_corners order).
EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))
NEAR = 0.05  # metres


def project_edges(K: np.ndarray, cam2ego: np.ndarray, boxes: np.ndarray) -> list[np.ndarray]:
    """Per box, (E, 2, 2) pixel segments of its edges in front of the camera (clipped at z = NEAR)."""
    ego2cam = invert_rigid(cam2ego)
    out = []
    for corners in box_corners(boxes):
        cam = corners @ ego2cam[:3, :3].T + ego2cam[:3, 3]  # (8, 3)
        segs = []
        for a, b in EDGES:
            p, q = cam[a], cam[b]
            if p[2] < NEAR and q[2] < NEAR:
                continue
            if p[2] < NEAR or q[2] < NEAR:  # move the point behind the near plane onto it
                t = (NEAR - p[2]) / (q[2] - p[2])
                r = p + t * (q - p)
                p, q = (r, q) if p[2] < NEAR else (p, r)
            uv = np.array([p, q]) @ K.T
            segs.append(uv[:, :2] / uv[:, 2:3])
        out.append(np.array(segs).reshape(-1, 2, 2))
    return out


def _pixel(uv: np.ndarray) -> tuple[int, int]:
    """Integer pixel for OpenCV drawing (far-away points are clamped; clipLine cuts them to the image)."""
    u, v = np.clip(np.round(uv), -1e6, 1e6)
    return int(u), int(v)


def draw_camera_image(image: np.ndarray, K: np.ndarray, cam2ego: np.ndarray, boxes: np.ndarray,
                      class_ids: np.ndarray, seen: np.ndarray, min_width: int = 480) -> np.ndarray:
    """A copy of the (H, W, 3) RGB ``image``, upscaled to at least ``min_width`` pixels wide, with the box
    outlines drawn; ``seen`` (N,) bool marks the boxes whose centre this camera sees."""
    scale = max(1, int(np.ceil(min_width / image.shape[1])))
    canvas = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST) if scale > 1 else image.copy()
    canvas = np.ascontiguousarray(canvas)
    H, W = canvas.shape[:2]
    Ks = np.diag([scale, scale, 1.0]) @ K  # pixel u -> u * scale (top-left origin)
    classes = load_classes()
    for segs, c, s in zip(project_edges(Ks, cam2ego, boxes), class_ids, seen):
        color = tuple(int(x) for x in classes[int(c)].color)
        for p, q in segs:
            ok, p, q = cv2.clipLine((0, 0, W, H), _pixel(p), _pixel(q))
            if ok:
                cv2.line(canvas, p, q, color, 2 if s else 1, cv2.LINE_AA)
    return canvas


def draw_bev(ax, boxes: np.ndarray, class_ids: np.ndarray, K: np.ndarray, cam2ego: np.ndarray,
             sizes: np.ndarray, extent: float, frustum: float = 1.5) -> None:
    """Boxes (N, 7) and the six camera wedges on matplotlib axes, ego frame, +-``extent`` metres."""
    classes = load_classes()
    for b, c in zip(boxes, class_ids):
        color = classes[int(c)].color_hex
        foot = box_corners(b[None])[0, :4, :2]
        ax.add_patch(Polygon(foot, closed=True, facecolor=color, edgecolor=color, alpha=0.35, lw=1.5))
        ax.add_patch(Polygon(foot, closed=True, fill=False, edgecolor=color, lw=1.5))
        front = b[:2] + b[3] / 2 * np.array([np.cos(b[6]), np.sin(b[6])])
        ax.plot([b[0], front[0]], [b[1], front[1]], color=color, lw=1.5)
    for k in range(len(K)):
        centre = cam2ego[k, :3, 3]
        Kinv = np.linalg.inv(K[k])
        w, cy = sizes[k, 0], K[k, 1, 2]
        rays = [cam2ego[k, :3, :3] @ (Kinv @ np.array([u, cy, 1.0])) for u in (0.0, float(w))]
        ends = [centre[:2] + frustum * r[:2] / np.linalg.norm(r[:2]) for r in rays]
        ax.add_patch(Polygon([centre[:2], ends[0], ends[1]], closed=True, facecolor="0.6", edgecolor="0.3",
                             alpha=0.25, lw=0.8))
        mid = centre[:2] + 1.15 * frustum * (rays[0][:2] / np.linalg.norm(rays[0][:2])
                                             + rays[1][:2] / np.linalg.norm(rays[1][:2])) / 2
        ax.text(mid[0], mid[1], f"i1_{k}", ha="center", va="center", fontsize=8, color="0.2")
    ax.plot([0], [0], marker="+", color="k", ms=10)
    ax.add_patch(Polygon([[-5, -5], [5, -5], [5, 5], [-5, 5]], closed=True, fill=False, ls="--", ec="0.5", lw=0.8))
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.set_xlabel("ego x (m)")
    ax.set_ylabel("ego y (m)")


def viewpoint_figure(sample, sizes: np.ndarray, extent: float | None = None):
    """A matplotlib figure of a :class:`m3d2.shards.ViewpointSample` (with images): BEV left, the six
    annotated images right. ``sizes`` (6, 2) image (width, height)."""
    boxes, class_ids = sample.boxes, sample.class_ids
    if extent is None:
        reach = np.abs(boxes[:, :2]).max() + boxes[:, 3].max() / 2 if len(boxes) else 0.0
        extent = float(np.clip(np.ceil(reach + 0.5), 6.0, 15.0))
    fig = Figure(figsize=(20, 8), dpi=100)  # no pyplot: no global backend or figure state
    grid = fig.add_gridspec(2, 5, width_ratios=[2.4, 1, 1, 1, 0.01], wspace=0.08, hspace=0.15)
    ax = fig.add_subplot(grid[:, 0])
    draw_bev(ax, boxes, class_ids, sample.K, sample.cam2ego, sizes, extent)
    present = sorted(set(class_ids.tolist()))
    classes = load_classes()
    handles = [Polygon([[0, 0]], closed=True, facecolor=classes[c].color_hex, alpha=0.6, label=classes[c].name)
               for c in present]
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=2, framealpha=0.8)
    ax.set_title(f"{sample.scan} / {sample.viewpoint} ({sample.split}): {len(boxes)} boxes, BEV", fontsize=10)
    for k in range(len(sample.K)):
        seen = (sample.visible_cams >> k & 1).astype(bool)
        img = draw_camera_image(sample.images[k], sample.K[k], sample.cam2ego[k], boxes, class_ids, seen)
        a = fig.add_subplot(grid[k // 3, 1 + k % 3])
        a.imshow(img)
        a.set_title(f"i1_{k}: {int(seen.sum())} centres seen", fontsize=9)
        a.axis("off")
    return fig
