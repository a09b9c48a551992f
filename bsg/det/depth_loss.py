"""BEVDepth's depth supervision: per-feature-cell depth-bin targets from the depth images, and their BCE loss.

Targets (BEVDepth's choice): the camera depth images (z, metres, 0 = invalid; ``m3d2 build --with-depth``)
are resized to the network's image size by nearest neighbour (no mixing of depths across edges), mirrored
with the images when the augmentation mirrors (a turn of the ego frame leaves camera z unchanged), and every
feature cell (image pixels ``[j s, (j + 1) s)``, :mod:`bsg.det.backbone`) takes the minimum valid depth of its
``s x s`` patch, the nearest surface it sees. Its bin is ``floor((d - lo) / step)`` (the bins of
:func:`bsg.det.lss.depth_bin_centres`); a cell with no valid pixel, or whose depth lies outside
``[lo, hi)``, is ignored (-1).

The depth distributions supervised are BEVDepth's (:mod:`bsg.det.bevdepth`) or, for the BEVFormer-style model,
those of its training-only image-view head (``model.dense_depth_aux``, :class:`bsg.det.perspective.DepthAuxHead`);
both are returned as ``depth_probs`` and take the same targets and loss.

Loss ``loss_depth``: binary cross-entropy between the predicted bin probabilities ``depth_probs`` and the
one-hot target bin, summed over the bins and averaged over the valid cells of the batch (0 when none is
valid), as BEVDepth's ``get_depth_loss``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from bsg.det.losses import normaliser
from m3d2.errors import InputError

IGNORE = -1


def depth_bin_targets(
    depth: np.ndarray, feat_hw: tuple[int, int], stride: int, depth_range: tuple[float, float], depth_step: float
) -> np.ndarray:
    """depth (N, H, W) metres at the network's image size (0 or non-finite: invalid) -> (N, Hf, Wf) int64 bin
    of each feature cell's minimum valid depth, :data:`IGNORE` where none is valid or it is outside the bins.
    The image is cut or padded (with invalid pixels) to ``(Hf s, Wf s)``."""
    N, H, W = depth.shape
    (Hf, Wf), s = feat_hw, stride
    d = np.full((N, Hf * s, Wf * s), np.inf)
    h, w = min(H, Hf * s), min(W, Wf * s)
    crop = np.asarray(depth[:, :h, :w], dtype=np.float64)
    d[:, :h, :w] = np.where(np.isfinite(crop) & (crop > 0), crop, np.inf)
    nearest = d.reshape(N, Hf, s, Wf, s).min(axis=(2, 4))  # (N, Hf, Wf), inf: no valid pixel
    lo, hi = depth_range
    num_bins = round((hi - lo) / depth_step)
    k = np.floor((nearest - lo) / depth_step)
    valid = np.isfinite(k) & (k >= 0) & (k < num_bins)
    return np.where(valid, k, IGNORE).astype(np.int64)


@dataclass(frozen=True)
class DepthTargets:
    """The dataset's maker of depth targets for a backbone of stride ``stride`` (feature map ``ceil(H / s)`` x
    ``ceil(W / s)``, :class:`bsg.det.backbone.SmallCNN`'s)."""

    stride: int
    depth_range: tuple[float, float]
    depth_step: float

    def __call__(self, depth: np.ndarray, image_hw: tuple[int, int], mirror: bool = False) -> torch.Tensor:
        """depth (N, H0, W0) metres at the source size -> (N, Hf, Wf) int64 targets for images resized to
        ``image_hw`` (and flipped left-right when ``mirror``, as :func:`bsg.det.augment.mirror_viewpoint`)."""
        H, W = image_hw
        resized = np.stack([cv2.resize(np.asarray(d, np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
                            for d in depth])  # fmt: skip
        if mirror:
            resized = resized[:, :, ::-1]
        feat_hw = (math.ceil(H / self.stride), math.ceil(W / self.stride))
        return torch.from_numpy(depth_bin_targets(resized, feat_hw, self.stride, self.depth_range, self.depth_step))


def depth_bce(probs: torch.Tensor, target: torch.Tensor, across_ranks: bool = True) -> torch.Tensor:
    """probs (..., D, Hf, Wf) bin probabilities, target (..., Hf, Wf) int64 bins or :data:`IGNORE` -> BCE summed
    over the bins, mean over the valid cells (DDP-averaged count, as the set loss); 0 when none is valid. Masked
    without boolean indexing, so predictions at ignored cells get no gradient and change nothing."""
    D = probs.shape[-3]
    valid = target >= 0  # (..., Hf, Wf)
    onehot = F.one_hot(target.clamp_min(0), D).movedim(-1, -3).to(probs.dtype)  # (..., D, Hf, Wf)
    bce = F.binary_cross_entropy(probs, onehot, reduction="none").sum(-3)  # (..., Hf, Wf); log clamped at -100
    num_valid = normaliser(valid.sum().to(probs.dtype).reshape(1), across_ranks)[0]
    return torch.where(valid, bce, torch.zeros_like(bce)).sum() / num_valid


class DepthCriterion:
    """Unweighted ``loss_depth`` on ``depth_probs`` against the targets' ``depth_target`` (B entries of
    (N, Hf, Wf)); no term when the targets carry none (validation and prediction read no depth)."""

    output_keys = ("depth_probs",)

    def __call__(self, outputs: dict, targets: list[dict], across_ranks: bool = True) -> dict[str, torch.Tensor]:
        if not targets or not all("depth_target" in t for t in targets):
            return {}
        probs = outputs["depth_probs"]  # (B, N, D, Hf, Wf)
        target = torch.stack([t["depth_target"] for t in targets]).to(probs.device)  # (B, N, Hf, Wf)
        if target.shape != (*probs.shape[:2], *probs.shape[3:]):
            raise ValueError(
                f"depth targets {tuple(target.shape)} do not match the feature maps of depth_probs "
                f"{tuple(probs.shape)} (targets assume feature maps of ceil(image size / stride))"
            )
        return {"loss_depth": depth_bce(probs, target, across_ranks)}


def depth_user(cfg) -> str | None:
    """The setting that supervises depth, as the override that turns it on (BEVDepth, or the BEVFormer-style
    model's ``model.dense_depth_aux`` head), None when nothing does; depth needs ``loss.depth_weight > 0``."""
    if cfg.loss.depth_weight <= 0:
        return None
    if cfg.model.view_transformer == "bevdepth":
        return "model.view_transformer=bevdepth"
    return "model.dense_depth_aux=true" if cfg.model.dense_depth_aux else None


def depth_off(cfg) -> str:
    """The override that turns :func:`depth_user`'s depth supervision off (for error messages)."""
    return "model.dense_depth_aux=false" if cfg.model.dense_depth_aux else "loss.depth_weight=0"


def uses_depth(cfg) -> bool:
    """Whether the run supervises depth (:func:`depth_user`): the train split reads depth."""
    return depth_user(cfg) is not None


def build_depth_targets(cfg) -> DepthTargets:
    """The targets for ``cfg``'s backbone (its stride: the CNN's ``2 ** stages``, a timm model's reduction)."""
    m = cfg.model
    if m.backbone == "cnn":
        stride = 2 ** len(m.cnn_channels)
    elif m.backbone == "timm":
        from bsg.det.backbone import build_backbone

        stride = build_backbone(cfg).stride
    else:
        raise InputError(
            f"model.backbone=precomputed: depth supervision ({depth_user(cfg)} with loss.depth_weight > 0) needs "
            f"the image backbone's stride; set {depth_off(cfg)}"
        )
    return DepthTargets(int(stride), tuple(m.depth_range), m.depth_step)
