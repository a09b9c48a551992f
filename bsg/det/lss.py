"""LSS view transformer (Philion & Fidler 2020, "Lift, Splat, Shoot"): camera features -> BEV features by depth.

Lift: a 1x1 convolution on every camera feature cell gives ``D`` depth logits and a ``C``-channel context
vector; the softmax over the logits is a categorical depth distribution, and its outer product with the
context places the context along the cell's ray, weighted by depth. The ray goes through the cell's centre
pixel ``((j + 0.5) s_x, (i + 0.5) s_y)`` with ``s`` = image size / feature size (the backbone's convention,
:mod:`bsg.det.backbone`), and the point of bin ``k`` sits at the bin's centre depth, mapped to the ego frame
with ``K^-1`` and ``cam2ego`` (:func:`bsg.det.projection.unproject_to_ego`).

Splat: every frustum point adds its vector to the BEV cell holding it (:func:`bsg.det.projection.bev_cell_index`;
sum pooling by one scatter-add, :func:`voxel_pool`; points outside the grid or the z range are dropped). One
residual 3x3 convolution block and a LayerNorm on the 11 x 11 grid follow, so the BEV features have
BEVFormer's shape and scale and feed the same head, ``extract-bev`` and navigator.

Depth bins (camera z, metres, as ``m3d2.geometry.project_points`` and the depth images): bin ``k`` is
``[lo + k step, lo + (k + 1) step)`` for ``k < D = (hi - lo) / step``, its frustum point at the bin centre.
The distribution is returned as ``depth_probs``: a BEVDepth-style loss supervises it against depth images
binned the same way.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from bsg.det.projection import bev_cell_centres, bev_cell_index, unproject_to_ego


def depth_bin_centres(depth_range: tuple[float, float], depth_step: float) -> torch.Tensor:
    """(D,) centre depths of the bins ``[lo + k step, lo + (k + 1) step)`` covering ``depth_range``
    ((1, 10) by 0.5 gives 18 bins, 1.25 ... 9.75 m)."""
    lo, hi = depth_range
    n = round((hi - lo) / depth_step)
    return lo + (torch.arange(n, dtype=torch.float64) + 0.5) * depth_step


def feature_pixel_centres(feat_hw: tuple[int, int], image_hw: tuple[int, int]) -> torch.Tensor:
    """(Hf * Wf, 2) image pixels ``(u, v)`` of the feature-cell centres, row-major (cell ``i * Wf + j``)."""
    (Hf, Wf), (H, W) = feat_hw, image_hw
    u = (torch.arange(Wf, dtype=torch.float64) + 0.5) * (W / Wf)
    v = (torch.arange(Hf, dtype=torch.float64) + 0.5) * (H / Hf)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu, vv], dim=-1).reshape(-1, 2)


def voxel_pool(values: torch.Tensor, cells: torch.Tensor, num_cells: int) -> torch.Tensor:
    """Sum pooling of points into cells: values (B, P, C), cells (B, P) int64 in ``[0, num_cells)`` or -1
    (dropped). Returns (B, num_cells, C), ``out[b, q] = sum of values[b, p] over the p with cells[b, p] = q``.

    One ``index_add`` over the flattened batch; dropped points go to a spare row that is cut off, so there is no
    boolean indexing (no host synchronisation) and the gradient reaches every kept point."""
    B, P, C = values.shape
    offset = torch.arange(B, device=cells.device)[:, None] * num_cells
    index = torch.where(cells >= 0, cells + offset, B * num_cells).reshape(-1)  # (B * P,)
    out = values.new_zeros(B * num_cells + 1, C).index_add(0, index, values.reshape(B * P, C))
    return out[:-1].view(B, num_cells, C)


class LSSEncoder(nn.Module):
    """Camera features (B, N, C, Hf, Wf) -> ``bev`` (B, bev_h * bev_w, C), one row per grid cell (row-major,
    :func:`bsg.det.projection.bev_cell_centres`), and ``depth_probs`` (B, N, D, Hf, Wf).

    ``z_range`` is the height slab of the BEV volume (ego z, metres): frustum points outside it are dropped.
    """

    def __init__(
        self,
        dim: int,
        bev_h: int,
        bev_w: int,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        z_range: tuple[float, float],
        depth_range: tuple[float, float],
        depth_step: float,
    ):
        super().__init__()
        self.bev_h, self.bev_w = bev_h, bev_w
        self.x_range, self.y_range, self.z_range = tuple(x_range), tuple(y_range), tuple(z_range)
        bins = depth_bin_centres(depth_range, depth_step)
        self.register_buffer("depth_bins", bins.float(), persistent=False)  # (D,) metres, camera z
        self.register_buffer("cell_centres", bev_cell_centres(bev_h, bev_w, x_range, y_range), persistent=False)
        self.depth_net = nn.Conv2d(dim, len(bins) + dim, 1)  # LSS's depthnet: D depth logits, then C context
        groups = math.gcd(8, dim)
        self.bev_conv = nn.Sequential(
            nn.Conv2d(dim, dim, 3, padding=1, bias=False),
            nn.GroupNorm(groups, dim),
            nn.ReLU(inplace=True),
            nn.Conv2d(dim, dim, 3, padding=1),
        )
        self.norm = nn.LayerNorm(dim)

    def frustum_cells(self, K: torch.Tensor, cam2ego: torch.Tensor, image_hw, feat_hw) -> torch.Tensor:
        """(B, N, D, Hf, Wf) int64 BEV cell of every frustum point (-1: outside the grid or the z range), from
        K (B, N, 3, 3) for ``image_hw`` and cam2ego (B, N, 4, 4). Non-finite calibrations give -1 throughout
        (see :meth:`splat`)."""
        B, N = K.shape[:2]
        Hf, Wf = feat_hw
        pixels = feature_pixel_centres(feat_hw, image_hw).to(K)  # (Hf * Wf, 2)
        points = unproject_to_ego(pixels, self.depth_bins.to(K), K, cam2ego)  # (B, N, D, Hf * Wf, 3)
        cells = bev_cell_index(points, self.bev_h, self.bev_w, self.x_range, self.y_range, self.z_range)
        return cells.view(B, N, -1, Hf, Wf)

    def lift(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """feats (B, N, C, Hf, Wf) -> depth distribution (B, N, D, Hf, Wf) (softmax over D) and context
        (B, N, C, Hf, Wf), both float32."""
        B, N, C, Hf, Wf = feats.shape
        D = len(self.depth_bins)
        x = self.depth_net(feats.reshape(B * N, C, Hf, Wf))  # (B*N, D + C, Hf, Wf)
        depth = x[:, :D].float().softmax(dim=1).view(B, N, D, Hf, Wf)
        return depth, x[:, D:].float().view(B, N, C, Hf, Wf)

    def lift_views(self, feats, K, cam2ego, image_hw) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`lift` given the cameras; LSS's depth net does not look at them (BEVDepth's does:
        :class:`bsg.det.bevdepth.BEVDepthEncoder`)."""
        return self.lift(feats)

    def splat(self, depth: torch.Tensor, context: torch.Tensor, K, cam2ego, image_hw) -> torch.Tensor:
        """Sum of the frustum points ``depth[b, n, k, i, j] * context[b, n, :, i, j]`` per BEV cell:
        (B, Q, C), zero for a cell no point reaches, NaN for a viewpoint with a non-finite calibration."""
        B, N, D, Hf, Wf = depth.shape
        C = context.shape[2]
        # outer product (B, N, D, Hf, Wf, C): each cell's context spread over its ray (float32: sums of many points)
        frustum = depth[..., None] * context.permute(0, 1, 3, 4, 2)[:, :, None]
        with torch.no_grad():
            cells = self.frustum_cells(K, cam2ego, image_hw, (Hf, Wf))  # (B, N, D, Hf, Wf)
        bev = voxel_pool(frustum.reshape(B, -1, C), cells.reshape(B, -1), self.bev_h * self.bev_w)  # (B, Q, C)
        # a non-finite calibration must not pass for an empty grid: its viewpoint's BEV becomes NaN, so the
        # engine's non-finite-loss check stops the run as it does for BEVFormer
        bad = ~torch.isfinite(K.flatten(1)).all(1) | ~torch.isfinite(cam2ego.flatten(1)).all(1)  # (B,)
        return bev.masked_fill(bad[:, None, None], float("nan"))

    def forward(
        self, feats: torch.Tensor, K: torch.Tensor, cam2ego: torch.Tensor, image_hw: tuple[int, int]
    ) -> dict[str, torch.Tensor]:
        """feats (B, N, C, Hf, Wf); K (B, N, 3, 3) for ``image_hw``; cam2ego (B, N, 4, 4). Returns ``bev``
        (B, Q, C) and ``depth_probs`` (B, N, D, Hf, Wf), summing to 1 over D."""
        B, C = feats.shape[0], feats.shape[2]
        depth, context = self.lift_views(feats, K, cam2ego, image_hw)
        bev = self.splat(depth, context, K, cam2ego, image_hw)  # (B, Q, C)
        grid = bev.transpose(1, 2).reshape(B, C, self.bev_h, self.bev_w)  # (B, C, bev_h, bev_w): cell h * bev_w + w
        grid = grid + self.bev_conv(grid)
        bev = self.norm(grid.flatten(2).transpose(1, 2))  # (B, Q, C)
        return {"bev": bev, "depth_probs": depth}
