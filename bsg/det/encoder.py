"""BEV encoder (paper sec. 3.1 "voxel sampling"): BEVFormer's static spatial cross-attention.

Each of the ``bev_h * bev_w`` BEV queries owns a pillar of ``Z`` reference points at fixed heights. The
points are projected into the six cameras; around each projection the query samples the image features
at ``num_offsets`` learned offsets (deformable attention, bilinear ``grid_sample``), weights the
``Z * num_offsets`` samples with learned attention weights (points that are behind the camera or outside the
image get none), and averages over the cameras that see at least one of its points. A layer is
self-attention over the BEV queries, spatial cross-attention, FFN, each followed by a residual and LayerNorm.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from bsg.det.projection import bev_cell_centres, height_anchors, project_to_cameras, reference_points


def deformable_init(attn: nn.Module, num_heads: int, groups: int, num_points: int) -> None:
    """Deformable-DETR initialisation of ``attn.sampling_offsets`` (output ``(heads, groups, points, 2)``),
    ``attention_weights``, ``value_proj`` and ``output_proj``: the offsets start on a ring (one direction per head,
    radius k + 1 cells for the k-th point, the same in every group), the attention starts uniform."""
    nh, G, K = num_heads, groups, num_points
    nn.init.zeros_(attn.sampling_offsets.weight)
    theta = torch.arange(nh, dtype=torch.float32) * (2 * math.pi / nh)
    ring = torch.stack([theta.cos(), theta.sin()], -1)  # (nh, 2)
    ring = ring / ring.abs().max(-1, keepdim=True).values
    bias = ring[:, None, None, :] * torch.arange(1, K + 1, dtype=torch.float32)[None, None, :, None]
    with torch.no_grad():
        attn.sampling_offsets.bias.copy_(bias.expand(nh, G, K, 2).reshape(-1))
    nn.init.zeros_(attn.attention_weights.weight)
    nn.init.zeros_(attn.attention_weights.bias)
    nn.init.xavier_uniform_(attn.value_proj.weight)
    nn.init.zeros_(attn.value_proj.bias)
    nn.init.xavier_uniform_(attn.output_proj.weight)
    nn.init.zeros_(attn.output_proj.bias)


class SpatialCrossAttention(nn.Module):
    """Deformable cross-attention from BEV queries to multi-camera features through projected pillars."""

    def __init__(self, dim: int, num_heads: int, num_z: int, num_offsets: int):
        super().__init__()
        self.num_heads, self.num_z, self.num_offsets = num_heads, num_z, num_offsets
        self.sampling_offsets = nn.Linear(dim, num_heads * num_z * num_offsets * 2)
        self.attention_weights = nn.Linear(dim, num_heads * num_z * num_offsets)
        self.value_proj = nn.Linear(dim, dim)
        self.output_proj = nn.Linear(dim, dim)
        self._reset_parameters()

    def _reset_parameters(self):
        deformable_init(self, self.num_heads, self.num_z, self.num_offsets)

    def forward(self, query: torch.Tensor, feats: torch.Tensor, ref_uv: torch.Tensor, ref_valid: torch.Tensor):
        """query (B, Q, D) with positional encoding added; feats (B, N, D, Hf, Wf); ref_uv (B, N, Q, Z, 2)
        projections in normalised image coordinates ``[0, 1)^2``; ref_valid (B, N, Q, Z). Returns (B, Q, D)."""
        B, Q, D = query.shape
        N, Hf, Wf = feats.shape[1], feats.shape[3], feats.shape[4]
        nh, Z, K = self.num_heads, self.num_z, self.num_offsets
        dh = D // nh

        offsets = self.sampling_offsets(query).view(B, Q, nh, Z, K, 2)
        offsets = offsets / torch.tensor([Wf, Hf], dtype=offsets.dtype, device=offsets.device)  # cells -> [0, 1)
        loc = ref_uv[:, :, :, None, :, None, :] + offsets[:, None]  # (B, N, Q, nh, Z, K, 2)

        # Attention over the Z * K samples of one camera; a sample whose reference point the camera does not
        # see gets no weight, and a camera that sees none of the query's points contributes nothing.
        logits = self.attention_weights(query).view(B, 1, Q, nh, Z, K).expand(B, N, Q, nh, Z, K)
        point_ok = ref_valid[:, :, :, None, :, None].expand(B, N, Q, nh, Z, K)
        logits = logits.masked_fill(~point_ok, float("-inf")).reshape(B, N, Q, nh, Z * K)
        weights = torch.softmax(logits, dim=-1).nan_to_num(0.0)  # all-masked rows -> 0

        value = self.value_proj(feats.permute(0, 1, 3, 4, 2))  # (B, N, Hf, Wf, D)
        value = value.view(B, N, Hf, Wf, nh, dh).permute(0, 1, 4, 5, 2, 3).reshape(B * N * nh, dh, Hf, Wf)
        grid = (2 * loc - 1).permute(0, 1, 3, 2, 4, 5, 6).reshape(B * N * nh, Q, Z * K, 2)
        sampled = F.grid_sample(value, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        sampled = sampled.view(B, N, nh, dh, Q, Z * K)

        w = weights.permute(0, 1, 3, 2, 4)[:, :, :, None]  # (B, N, nh, 1, Q, Z*K)
        per_camera = (sampled * w).sum(-1)  # (B, N, nh, dh, Q)
        cameras = ref_valid.any(-1).sum(1).clamp_min(1).to(query.dtype)  # (B, Q) cameras seeing the query
        out = per_camera.sum(1).permute(0, 3, 1, 2).reshape(B, Q, D) / cameras[..., None]  # (B, Q, D)
        return self.output_proj(out)


class FFN(nn.Module):
    def __init__(self, dim: int, hidden: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(dim, hidden), nn.ReLU(inplace=True), nn.Dropout(dropout), nn.Linear(hidden, dim)
        )

    def forward(self, x):
        return self.net(x)


class EncoderLayer(nn.Module):
    """Self-attention over BEV queries -> spatial cross-attention -> FFN (post-norm, as BEVFormer)."""

    def __init__(self, dim: int, num_heads: int, ffn_dim: int, dropout: float, num_z: int, num_offsets: int):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(dim, num_heads, dropout=dropout, batch_first=True)
        self.cross_attn = SpatialCrossAttention(dim, num_heads, num_z, num_offsets)
        self.ffn = FFN(dim, ffn_dim, dropout)
        self.norms = nn.ModuleList([nn.LayerNorm(dim) for _ in range(3)])
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, pos, feats, ref_uv, ref_valid):
        q = x + pos
        x = self.norms[0](x + self.dropout(self.self_attn(q, q, x, need_weights=False)[0]))
        x = self.norms[1](x + self.dropout(self.cross_attn(x + pos, feats, ref_uv, ref_valid)))
        return self.norms[2](x + self.dropout(self.ffn(x)))


class BEVEncoder(nn.Module):
    """Camera features -> BEV features B (B, bev_h * bev_w, D), one row per grid cell (row-major, see
    :func:`bsg.det.projection.bev_cell_centres` for the cell centres in the ego frame)."""

    def __init__(
        self,
        dim: int,
        bev_h: int,
        bev_w: int,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        num_z: int,
        z_range: tuple[float, float],
        num_offsets: int,
        num_layers: int,
        num_heads: int,
        ffn_dim: int,
        dropout: float,
        depth_eps: float = 1e-5,
    ):
        super().__init__()
        self.bev_h, self.bev_w, self.num_z, self.depth_eps = bev_h, bev_w, num_z, depth_eps
        self.bev_embed = nn.Embedding(bev_h * bev_w, dim)
        self.row_embed = nn.Embedding(bev_h, dim // 2)  # learned positional encoding (BEVFormer)
        self.col_embed = nn.Embedding(bev_w, dim // 2)
        centres = bev_cell_centres(bev_h, bev_w, x_range, y_range)
        self.register_buffer("cell_centres", centres, persistent=False)  # (Q, 2) ego metres
        self.register_buffer("ref_points", reference_points(centres, height_anchors(num_z, z_range)), persistent=False)
        self.layers = nn.ModuleList(
            [EncoderLayer(dim, num_heads, ffn_dim, dropout, num_z, num_offsets) for _ in range(num_layers)]
        )

    def positional_encoding(self) -> torch.Tensor:
        """(Q, D): row embedding (y) concatenated with column embedding (x)."""
        rows = self.row_embed.weight[:, None, :].expand(self.bev_h, self.bev_w, -1)
        cols = self.col_embed.weight[None, :, :].expand(self.bev_h, self.bev_w, -1)
        return torch.cat([rows, cols], dim=-1).reshape(self.bev_h * self.bev_w, -1)

    def forward(self, feats: torch.Tensor, K: torch.Tensor, cam2ego: torch.Tensor, image_hw: tuple[int, int]):
        """feats (B, N, D, Hf, Wf); K (B, N, 3, 3) for ``image_hw``; cam2ego (B, N, 4, 4). Returns (B, Q, D)."""
        B, N = feats.shape[:2]
        Q, Z = self.ref_points.shape[:2]
        uv, valid = project_to_cameras(self.ref_points.reshape(Q * Z, 3), K, cam2ego, image_hw, self.depth_eps)
        uv, valid = uv.view(B, N, Q, Z, 2), valid.view(B, N, Q, Z)
        x = self.bev_embed.weight[None].expand(B, Q, -1)
        pos = self.positional_encoding()[None]
        for layer in self.layers:
            x = layer(x, pos, feats, uv, valid)
        return x
