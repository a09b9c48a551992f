"""The BEV grid, its 3D reference points (pillars of height anchors) and their projection into the cameras;
the inverse (pixels at camera depths to ego points) and the cell holding an ego point, for LSS's frustums.

Frames and conventions are m3d2.geometry's: ego frame (z up, world-aligned, metres), OpenCV cameras
(x right, y down, z forward), pixels ``(u, v)`` with origin at the top-left corner and pixel column ``c``
centred at ``u = c + 0.5``; a point is seen when its depth is positive and ``0 <= u < W``, ``0 <= v < H``.
"""

from __future__ import annotations

import torch


def bev_cell_centres(
    bev_h: int, bev_w: int, x_range: tuple[float, float], y_range: tuple[float, float]
) -> torch.Tensor:
    """(bev_h * bev_w, 2) ego ``(x, y)`` of the grid-cell centres, row-major: cell ``i = h * bev_w + w``
    has ``x = x_lo + (w + 0.5) * cell_w`` and ``y = y_lo + (h + 0.5) * cell_h``."""
    xs = torch.linspace(0.5, bev_w - 0.5, bev_w, dtype=torch.float64) / bev_w * (x_range[1] - x_range[0]) + x_range[0]
    ys = torch.linspace(0.5, bev_h - 0.5, bev_h, dtype=torch.float64) / bev_h * (y_range[1] - y_range[0]) + y_range[0]
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")  # (bev_h, bev_w)
    return torch.stack([xx, yy], dim=-1).reshape(-1, 2).float()


def height_anchors(num_z: int, z_range: tuple[float, float]) -> torch.Tensor:
    """(num_z,) heights uniform in ``z_range``, centred in equal bins as BEVFormer's pillars
    (Z = 4 over [-1, 2] m gives -0.625, 0.125, 0.875, 1.625)."""
    return torch.linspace(0.5, num_z - 0.5, num_z) / num_z * (z_range[1] - z_range[0]) + z_range[0]


def reference_points(cell_centres: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """(Q, 2) cell centres and (Z,) heights -> (Q, Z, 3) ego points, one pillar per BEV cell."""
    Q, Z = cell_centres.shape[0], anchors.shape[0]
    xy = cell_centres[:, None, :].expand(Q, Z, 2)
    z = anchors[None, :, None].expand(Q, Z, 1)
    return torch.cat([xy, z], dim=-1)


def project_to_cameras(
    points: torch.Tensor, K: torch.Tensor, cam2ego: torch.Tensor, image_hw: tuple[int, int], eps: float = 1e-5
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project ego points into every camera of every viewpoint.

    points: (P, 3) ego frame, the same for every viewpoint, or (B, P, 3) per viewpoint; K: (B, N, 3, 3) for the
    network's image size; cam2ego: (B, N, 4, 4) OpenCV camera -> ego. Returns ``uv`` (B, N, P, 2) pixel
    coordinates divided by (W, H), so the image is ``[0, 1)^2``, and ``valid`` (B, N, P): depth > eps and inside
    the image.
    """
    H, W = image_hw
    R, t = cam2ego[..., :3, :3], cam2ego[..., :3, 3]  # (B, N, 3, 3), (B, N, 3)
    points = points[None, None] if points.dim() == 2 else points[:, None]  # (1 or B, 1, P, 3)
    # ego -> camera is R^T (x - t); with row vectors that is (x - t) @ R.
    cam = torch.einsum("bnpj,bnjk->bnpk", points - t[:, :, None, :], R)  # (B, N, P, 3)
    depth = cam[..., 2]
    pix = torch.einsum("bnpj,bnkj->bnpk", cam, K)  # (B, N, P, 3) = K @ X_cam
    uv = pix[..., :2] / depth.clamp_min(eps)[..., None]
    uv = uv / torch.tensor([W, H], dtype=uv.dtype, device=uv.device)
    valid = (depth > eps) & (uv[..., 0] >= 0) & (uv[..., 0] < 1) & (uv[..., 1] >= 0) & (uv[..., 1] < 1)
    return uv, valid


def unproject_to_ego(
    pixels: torch.Tensor, depths: torch.Tensor, K: torch.Tensor, cam2ego: torch.Tensor
) -> torch.Tensor:
    """The inverse of :func:`project_to_cameras`: the ego points seen at given pixels and camera depths.

    pixels: (P, 2) ``(u, v)`` in pixels of the image ``K`` refers to (not normalised); depths: (D,) camera z in
    metres (the depth of ``m3d2.geometry.project_points``, not the distance along the ray); K: (B, N, 3, 3);
    cam2ego: (B, N, 4, 4). Returns (B, N, D, P, 3) ego points ``cam2ego (d K^-1 (u, v, 1))``.
    """
    homog = torch.cat([pixels, torch.ones_like(pixels[:, :1])], dim=-1)  # (P, 3)
    rays = torch.einsum("bnij,pj->bnpi", torch.linalg.inv(K), homog)  # (B, N, P, 3), camera z = 1
    cam = depths[None, None, :, None, None] * rays[:, :, None]  # (B, N, D, P, 3)
    R, t = cam2ego[..., :3, :3], cam2ego[..., :3, 3]
    return torch.einsum("bnij,bndpj->bndpi", R, cam) + t[:, :, None, None, :]


def bev_cell_index(
    points: torch.Tensor,
    bev_h: int,
    bev_w: int,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    z_range: tuple[float, float],
) -> torch.Tensor:
    """(..., 3) ego points -> (...) int64 index of the BEV cell holding each point, row-major as
    :func:`bev_cell_centres` (``h * bev_w + w``, cells half-open ``[lo, hi)``), and -1 for a point outside the
    grid or outside ``z_range`` (``[z_lo, z_hi)``)."""
    col = ((points[..., 0] - x_range[0]) * (bev_w / (x_range[1] - x_range[0]))).floor()
    row = ((points[..., 1] - y_range[0]) * (bev_h / (y_range[1] - y_range[0]))).floor()
    z = points[..., 2]
    inside = (col >= 0) & (col < bev_w) & (row >= 0) & (row < bev_h) & (z >= z_range[0]) & (z < z_range[1])
    return torch.where(inside, row.long() * bev_w + col.long(), torch.full_like(col, -1, dtype=torch.long))
