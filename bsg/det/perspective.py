"""Perspective (image-view) auxiliary supervision of the camera features, as BEVFormer v2's perspective head.

A backbone trained from scratch learns slowly from the set loss alone: a few matched queries per viewpoint
reach it only through the BEV encoder. This head gives it dense targets on every camera's feature map, made
from the same 3D boxes: each feature cell inside the projected 2D extent of a box is a positive of the box's
class (sigmoid focal loss), and regresses the camera depth of the box centre (L1, metres; the nearest box where
boxes overlap). The head is used in training only; it changes no output of the detector.

:class:`DepthAuxHead` (``model.dense_depth_aux``, BEVFormer-style model only) gives the same feature maps a dense
depth target where the box head has none: per feature cell a categorical distribution over the depth bins of
LSS / BEVDepth (:func:`bsg.det.lss.depth_bin_centres`), returned as ``depth_probs`` in training and supervised
from the depth images with BEVDepth's targets and BCE (:mod:`bsg.det.depth_loss`, ``loss_depth``).

Projection and box corners are m3d2.geometry's (OpenCV cameras, pixels from the top-left corner).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from bsg.det.losses import normaliser, sigmoid_focal_loss
from bsg.det.lss import depth_bin_centres
from m3d2.geometry import box_corners, inside_image, project_points

MIN_DEPTH = 0.1  # metres; corners closer to (or behind) the camera plane do not bound the 2D extent


class PerspectiveHead(nn.Module):
    """Camera features (B, N, D, Hf, Wf) -> class logits (B, N, C, Hf, Wf) and centre depth (B, N, Hf, Wf) m."""

    def __init__(self, dim: int, num_classes: int):
        super().__init__()
        groups = math.gcd(8, dim)
        self.body = nn.Sequential(nn.Conv2d(dim, dim, 3, padding=1), nn.GroupNorm(groups, dim), nn.ReLU(inplace=True))
        self.cls = nn.Conv2d(dim, num_classes, 1)
        self.depth = nn.Conv2d(dim, 1, 1)
        nn.init.constant_(self.cls.bias, -math.log((1 - 0.01) / 0.01))  # focal prior, as the box head
        nn.init.constant_(self.depth.bias, 3.0)  # softplus(3) = 3.05 m: a typical indoor distance to start from

    def forward(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, N, D, Hf, Wf = feats.shape
        x = self.body(feats.reshape(B * N, D, Hf, Wf))
        logits = self.cls(x).view(B, N, -1, Hf, Wf)
        depth = F.softplus(self.depth(x)).view(B, N, Hf, Wf)  # positive metres
        return logits, depth


class DepthAuxHead(nn.Module):
    """Camera features (B, N, C, Hf, Wf) -> ``depth_probs`` (B, N, D, Hf, Wf) float32, a softmax over the D bins
    ``[lo + k step, lo + (k + 1) step)`` of ``depth_range`` (camera z, metres), as LSS's depth net."""

    def __init__(self, dim: int, depth_range: tuple[float, float], depth_step: float):
        super().__init__()
        groups = math.gcd(8, dim)
        self.body = nn.Sequential(nn.Conv2d(dim, dim, 3, padding=1), nn.GroupNorm(groups, dim), nn.ReLU(inplace=True))
        self.logits = nn.Conv2d(dim, len(depth_bin_centres(depth_range, depth_step)), 1)

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        B, N, C, Hf, Wf = feats.shape
        logits = self.logits(self.body(feats.reshape(B * N, C, Hf, Wf)))  # (B*N, D, Hf, Wf)
        return logits.float().softmax(dim=1).view(B, N, -1, Hf, Wf)


def perspective_targets(
    boxes: np.ndarray,
    labels: np.ndarray,
    K: np.ndarray,
    cam2ego: np.ndarray,
    image_hw: tuple[int, int],
    feat_hw: tuple[int, int],
    num_classes: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Dense targets of one viewpoint: boxes (n, 7) ego frame, labels (n,), K (N, 3, 3), cam2ego (N, 4, 4).

    Returns ``cls`` (N, C, Hf, Wf) float32 in {0, 1} and ``depth`` (N, Hf, Wf) float32 metres, ``inf`` where no
    box covers the cell. A box counts in camera k when its centre is seen (positive depth, inside the image);
    its 2D extent is the bounding rectangle of the projections of its centre and of its corners in front of the
    camera, clipped to the image, and always includes the cell holding the centre's projection.
    """
    H, W = image_hw
    Hf, Wf = feat_hw
    N = len(K)
    cls = np.zeros((N, num_classes, Hf, Wf), dtype=np.float32)
    depth = np.full((N, Hf, Wf), np.inf, dtype=np.float32)
    if len(boxes) == 0:
        return cls, depth
    n = len(boxes)
    points = np.concatenate([boxes[:, None, :3], box_corners(boxes)], axis=1).reshape(-1, 3)  # (n * 9, 3)
    cu = (np.arange(Wf) + 0.5) * (W / Wf)  # pixel coordinates of the feature-cell centres
    cv = (np.arange(Hf) + 0.5) * (H / Hf)
    for k in range(N):
        uv, z = project_points(K[k], cam2ego[k], points)
        uv, z = uv.reshape(n, 9, 2), z.reshape(n, 9)
        seen = inside_image(uv[:, 0], z[:, 0], W, H)
        front = z > MIN_DEPTH
        u = np.where(front, uv[..., 0], np.nan)
        v = np.where(front, uv[..., 1], np.nan)
        for i in np.flatnonzero(seen):
            u0, u1 = np.clip([np.nanmin(u[i]), np.nanmax(u[i])], 0, W)
            v0, v1 = np.clip([np.nanmin(v[i]), np.nanmax(v[i])], 0, H)
            mask = ((cv >= v0) & (cv <= v1))[:, None] & ((cu >= u0) & (cu <= u1))[None, :]
            mask[min(int(uv[i, 0, 1] * Hf / H), Hf - 1), min(int(uv[i, 0, 0] * Wf / W), Wf - 1)] = True
            cls[k, labels[i]][mask] = 1.0
            depth[k][mask] = np.minimum(depth[k][mask], z[i, 0])
    return cls, depth


class PerspectiveCriterion:
    """Unweighted terms ``loss_persp_cls`` (focal, summed, over the number of positive cells) and
    ``loss_persp_depth`` (L1 over the covered cells). Counts are averaged over DDP processes, as the set loss."""

    output_keys = ("persp_logits", "persp_depth")

    def __init__(self, num_classes: int, alpha: float, gamma: float):
        self.num_classes, self.alpha, self.gamma = num_classes, alpha, gamma

    def __call__(self, outputs: dict, targets: list[dict], across_ranks: bool = True) -> dict[str, torch.Tensor]:
        """``targets[b]`` carries ``boxes``, ``labels``, ``K``, ``cam2ego`` and ``image_hw`` (see
        :func:`bsg.det.data.collate`)."""
        logits, pred_depth = outputs["persp_logits"], outputs["persp_depth"]  # (B, N, C, Hf, Wf), (B, N, Hf, Wf)
        image_hw = tuple(int(x) for x in targets[0]["image_hw"])
        feat_hw = tuple(pred_depth.shape[-2:])
        made = [
            perspective_targets(
                t["boxes"].detach().cpu().double().numpy(),
                t["labels"].cpu().numpy(),
                t["K"].cpu().double().numpy(),
                t["cam2ego"].cpu().double().numpy(),
                image_hw,
                feat_hw,
                self.num_classes,
            )
            for t in targets
        ]
        cls = torch.from_numpy(np.stack([c for c, _ in made])).to(logits.device)
        depth = torch.from_numpy(np.stack([d for _, d in made])).to(logits.device)
        covered = torch.isfinite(depth)
        num_pos, num_covered = normaliser(torch.stack([cls.sum(), covered.sum().to(cls.dtype)]), across_ranks)
        l1 = (pred_depth[covered] - depth[covered]).abs().sum()
        return {
            "loss_persp_cls": sigmoid_focal_loss(logits, cls, self.alpha, self.gamma) / num_pos,
            "loss_persp_depth": l1 / num_covered,
        }
