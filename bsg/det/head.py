"""DETR-style 3D box head on the BEV features (paper sec. 3.3).

Object queries carry a reference point in the normalised box range; each decoder layer (self-attention,
cross-attention to the BEV cells, FFN) predicts 17 class logits and a box encoding
``(cx, cy, cz, log dx, log dy, log dz, sin yaw, cos yaw)`` whose centre refines the reference point
(DETR3D's iterative refinement). Outputs of every layer are returned for the auxiliary losses. The
cross-attention is global over the BEV cells, or (``attention="deformable"``) BEVFormer's: bilinear samples of
the BEV around the reference point (:class:`BEVDeformableAttention`). With ``image_attention`` each layer
also samples the camera features around the projections of its reference point (DETR3D's decoder, not in the
paper: the BEV cells are 0.91 m wide, the camera features are finer).

Queries start either as DETR3D's (learned embeddings, reference points uniform at random) or on the BEV grid
(``grid_z``): one query per cell and height, its reference point at the cell centre and that height, and
optionally (``bev_content``) the cell's BEV feature as its content, so the first layer already looks where
its query sits. Hungarian matching is the same in both cases.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from bsg.det.encoder import FFN, SpatialCrossAttention, deformable_init
from bsg.det.projection import project_to_cameras


def inverse_sigmoid(x: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    x = x.clamp(eps, 1 - eps)
    return torch.log(x / (1 - x))


class MLP(nn.Module):
    def __init__(self, d_in: int, hidden: int, d_out: int, layers: int = 2):
        super().__init__()
        dims = [d_in] + [hidden] * (layers - 1) + [d_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x):
        for i, layer in enumerate(self.layers):
            x = layer(x) if i == len(self.layers) - 1 else torch.relu(layer(x))
        return x


class BEVDeformableAttention(nn.Module):
    """Deformable attention from object queries to the BEV map around their reference points (BEVFormer's
    decoder: Deformable DETR with one feature level). Each head takes ``num_points`` bilinear samples of the
    projected BEV values at ``ref + offset`` (offsets in cells, predicted from the query) and sums them with softmax
    weights, so what a query reads moves continuously with its reference point."""

    def __init__(self, dim: int, num_heads: int, num_points: int, bev_h: int, bev_w: int):
        super().__init__()
        self.num_heads, self.num_points, self.bev_h, self.bev_w = num_heads, num_points, bev_h, bev_w
        self.sampling_offsets = nn.Linear(dim, num_heads * num_points * 2)
        self.attention_weights = nn.Linear(dim, num_heads * num_points)
        self.value_proj = nn.Linear(dim, dim)
        self.output_proj = nn.Linear(dim, dim)
        deformable_init(self, num_heads, 1, num_points)

    def forward(self, query: torch.Tensor, ref_xy: torch.Tensor, bev: torch.Tensor) -> torch.Tensor:
        """query (B, Q, D) with positional encoding added; ref_xy (B, Q, 2) in ``[0, 1]`` (x along the grid's
        columns, y along its rows, as :func:`bsg.det.projection.bev_cell_centres`); bev (B, bev_h * bev_w, D)
        row-major. Returns (B, Q, D)."""
        B, Q, D = query.shape
        nh, K, H, W = self.num_heads, self.num_points, self.bev_h, self.bev_w
        scale = torch.tensor([W, H], dtype=query.dtype, device=query.device)
        loc = ref_xy[:, :, None, None, :] + self.sampling_offsets(query).view(B, Q, nh, K, 2) / scale
        weights = torch.softmax(self.attention_weights(query).view(B, Q, nh, K), dim=-1)
        value = self.value_proj(bev).view(B, H, W, nh, D // nh).permute(0, 3, 4, 1, 2).reshape(B * nh, D // nh, H, W)
        grid = (2 * loc - 1).permute(0, 2, 1, 3, 4).reshape(B * nh, Q, K, 2)
        sampled = F.grid_sample(value, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        sampled = sampled.view(B, nh, D // nh, Q, K)
        out = (sampled * weights.permute(0, 2, 1, 3)[:, :, None]).sum(-1)  # (B, nh, dh, Q)
        return self.output_proj(out.permute(0, 3, 1, 2).reshape(B, Q, D))


class DecoderLayer(nn.Module):
    """Self-attention over object queries -> cross-attention to the BEV -> FFN (post-norm). The cross-attention is
    global over the BEV cells (``attention`` ``global``) or deformable around the query's reference point
    (``deformable``: :class:`BEVDeformableAttention`)."""

    def __init__(
        self, dim: int, num_heads: int, ffn_dim: int, dropout: float, attention: str = "global",
        num_points: int = 4, bev_hw: tuple[int, int] = (11, 11), image_attention: bool = False,
    ):  # fmt: skip
        super().__init__()
        self.deformable = attention == "deformable"
        self.self_attn = nn.MultiheadAttention(dim, num_heads, dropout=dropout, batch_first=True)
        if self.deformable:
            self.cross_attn = BEVDeformableAttention(dim, num_heads, num_points, *bev_hw)
        else:
            self.cross_attn = nn.MultiheadAttention(dim, num_heads, dropout=dropout, batch_first=True)
        self.ffn = FFN(dim, ffn_dim, dropout)
        self.norms = nn.ModuleList([nn.LayerNorm(dim) for _ in range(3)])
        self.dropout = nn.Dropout(dropout)
        self.image_attn = SpatialCrossAttention(dim, num_heads, 1, num_points) if image_attention else None
        self.image_norm = nn.LayerNorm(dim) if image_attention else None

    def forward(self, x, query_pos, bev, bev_pos, ref, image=None):
        """``image``: (feats (B, N, D, Hf, Wf), uv (B, N, Q, 1, 2), valid (B, N, Q, 1)), the camera features and the
        projections of the reference points, for the image attention."""
        q = x + query_pos
        x = self.norms[0](x + self.dropout(self.self_attn(q, q, x, need_weights=False)[0]))
        if self.deformable:
            attn = self.cross_attn(x + query_pos, ref[..., :2], bev)
        else:
            attn = self.cross_attn(x + query_pos, bev + bev_pos, bev, need_weights=False)[0]
        x = self.norms[1](x + self.dropout(attn))
        if self.image_attn is not None:
            x = self.image_norm(x + self.dropout(self.image_attn(x + query_pos, *image)))
        return self.norms[2](x + self.dropout(self.ffn(x)))


class DetectionHead(nn.Module):
    """BEV features (B, Q_bev, D) -> per-layer ``logits`` (L, B, Q, C) and box ``codes`` (L, B, Q, 8).

    Centres are ``sigmoid(inverse_sigmoid(ref) + delta)`` scaled to ``x_range, y_range, box_z_range`` (ego
    metres), so a prediction never leaves the BEV range. With ``axis_aligned`` the yaw code is fixed to
    ``(sin, cos) = (0, 1)``.
    """

    def __init__(
        self,
        dim: int,
        num_queries: int,
        num_layers: int,
        num_heads: int,
        ffn_dim: int,
        dropout: float,
        num_classes: int,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        box_z_range: tuple[float, float],
        cell_centres: torch.Tensor,
        axis_aligned: bool = False,
        grid_z: tuple[float, ...] | None = None,
        bev_content: bool = False,
        attention: str = "global",
        num_points: int = 4,
        bev_hw: tuple[int, int] = (11, 11),
        image_attention: bool = False,
        depth_eps: float = 1e-5,
    ):
        super().__init__()
        self.axis_aligned, self.bev_content = axis_aligned, bev_content
        self.image_attention, self.depth_eps = image_attention, depth_eps
        lo = torch.tensor([x_range[0], y_range[0], box_z_range[0]])
        span = torch.tensor([x_range[1], y_range[1], box_z_range[1]]) - lo
        if grid_z is not None:  # cell-major: query q sits in cell q // len(grid_z) at height grid_z[q % len(grid_z)]
            Z = len(grid_z)
            xy = cell_centres.repeat_interleave(Z, dim=0)  # (cells * Z, 2)
            z = torch.tensor(grid_z, dtype=xy.dtype).repeat(len(cell_centres))[:, None]
            num_queries = len(xy)
            self.register_buffer("query_cell", torch.arange(len(cell_centres)).repeat_interleave(Z), persistent=False)
        if bev_content and grid_z is None:
            raise ValueError("DetectionHead: bev_content needs grid queries (grid_z)")
        self.num_queries = num_queries
        self.query_embed = nn.Embedding(num_queries, dim)
        self.query_ref = nn.Embedding(num_queries, 3)  # initial reference points, pre-sigmoid
        if grid_z is None:
            nn.init.uniform_(self.query_ref.weight, -2.0, 2.0)
        else:
            with torch.no_grad():
                self.query_ref.weight.copy_(inverse_sigmoid((torch.cat([xy, z], dim=1) - lo) / span))
        self.ref_pos = MLP(3, dim, dim)  # reference point -> query positional encoding
        self.bev_pos = MLP(2, dim, dim)  # BEV cell centre -> key positional encoding (global attention)
        self.global_attention = attention == "global"
        if not self.global_attention:  # built all the same (the same initial weights and checkpoint keys as before
            self.bev_pos.requires_grad_(False)  # the deformable decoder existed) but frozen: DDP waits for gradients
        self.layers = nn.ModuleList(
            [
                DecoderLayer(dim, num_heads, ffn_dim, dropout, attention, num_points, bev_hw, image_attention)
                for _ in range(num_layers)
            ]
        )
        self.cls_branches = nn.ModuleList([nn.Linear(dim, num_classes) for _ in range(num_layers)])
        self.reg_branches = nn.ModuleList([MLP(dim, dim, 8) for _ in range(num_layers)])
        self.register_buffer("box_lo", lo, persistent=False)
        self.register_buffer("box_span", span, persistent=False)
        self.register_buffer("bev_xy", (cell_centres - lo[:2]) / span[:2], persistent=False)  # (Q_bev, 2) in [0, 1]
        self._reset_parameters()

    def _reset_parameters(self):
        prior = -math.log((1 - 0.01) / 0.01)  # focal-loss prior: every class starts at probability 0.01
        for cls, reg in zip(self.cls_branches, self.reg_branches):
            nn.init.constant_(cls.bias, prior)
            last = reg.layers[-1]
            nn.init.zeros_(last.weight)
            with torch.no_grad():
                last.bias.copy_(torch.tensor([0.0, 0.0, 0.0, math.log(0.5), math.log(0.5), math.log(0.5), 0.0, 1.0]))

    def forward(self, bev: torch.Tensor, cameras=None) -> dict[str, torch.Tensor]:
        """bev (B, Q_bev, D); ``cameras`` (feats (B, N, D, Hf, Wf), K (B, N, 3, 3), cam2ego (B, N, 4, 4), image_hw):
        what the image attention (``image_attention``) samples at the projections of the reference points."""
        if self.image_attention and cameras is None:
            raise ValueError("DetectionHead: image_attention needs the cameras (features, K, cam2ego, image size)")
        B = bev.shape[0]
        x = self.query_embed.weight[None].expand(B, -1, -1)  # (B, Q, D)
        if self.bev_content:
            x = x + bev[:, self.query_cell]  # (B, Q, D): the BEV feature of each query's cell
        ref = self.query_ref.weight.sigmoid()[None].expand(B, -1, -1)  # (B, Q, 3) in [0, 1]
        bev_pos = self.bev_pos(self.bev_xy)[None] if self.global_attention else None  # (1, Q_bev, D)
        all_logits, all_codes = [], []
        for layer, cls, reg in zip(self.layers, self.cls_branches, self.reg_branches):
            image = self._project(ref, *cameras) if self.image_attention else None
            x = layer(x, self.ref_pos(ref), bev, bev_pos, ref, image)
            delta = reg(x)  # (B, Q, 8)
            centre01 = (inverse_sigmoid(ref) + delta[..., :3]).sigmoid()
            rest = delta[..., 3:]
            if self.axis_aligned:
                rest = torch.cat([rest[..., :3], torch.zeros_like(rest[..., 3:4]), torch.ones_like(rest[..., 4:5])], -1)
            all_codes.append(torch.cat([centre01 * self.box_span + self.box_lo, rest], dim=-1))
            all_logits.append(cls(x))
            ref = centre01.detach()
        return {"logits": torch.stack(all_logits), "codes": torch.stack(all_codes)}

    def _project(self, ref, feats, K, cam2ego, image_hw):
        """The image attention's inputs: the reference points (B, Q, 3) in [0, 1] projected into every camera."""
        B, Q = ref.shape[:2]
        uv, valid = project_to_cameras(ref * self.box_span + self.box_lo, K.float(), cam2ego.float(), image_hw,
                                       self.depth_eps)  # fmt: skip
        return feats, uv.view(B, -1, Q, 1, 2), valid.view(B, -1, Q, 1)
