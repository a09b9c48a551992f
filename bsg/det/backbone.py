"""Image backbones: a small CNN trained from scratch, any ``timm`` model by name, or precomputed features.

Every backbone maps (M, C_in, H, W) to a single-scale feature map (M, D, H / s, W / s) with ``D`` the
model width; ``stride`` tells ``s``. The feature cell ``j`` covers image pixels ``[j s, (j + 1) s)``, so
normalised image coordinates are normalised feature coordinates (``grid_sample`` with
``align_corners=False``).
"""

from __future__ import annotations

import importlib

import torch
from torch import nn


class SmallCNN(nn.Module):
    """Stride-2 stages of two 3x3 convolutions with GroupNorm (batch-size independent, DDP-exact) and ReLU,
    then a 1x1 projection to ``out_dim``."""

    def __init__(self, channels: tuple[int, ...], out_dim: int):
        super().__init__()
        layers, c_in = [], 3
        for c in channels:
            layers += [
                nn.Conv2d(c_in, c, 3, stride=2, padding=1, bias=False),
                nn.GroupNorm(min(8, c), c),
                nn.ReLU(inplace=True),
                nn.Conv2d(c, c, 3, padding=1, bias=False),
                nn.GroupNorm(min(8, c), c),
                nn.ReLU(inplace=True),
            ]
            c_in = c
        self.body = nn.Sequential(*layers)
        self.proj = nn.Conv2d(c_in, out_dim, 1)
        self.stride = 2 ** len(channels)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.proj(self.body(images))


class TimmBackbone(nn.Module):
    """The last feature map of a ``timm`` model (``features_only``), projected to ``out_dim``.
    ``timm`` is imported here only, so the rest of the package never needs it."""

    def __init__(self, name: str, out_dim: int, pretrained: bool = False):
        super().__init__()
        try:
            timm = importlib.import_module("timm")
        except ImportError as e:
            raise ImportError("model.backbone: timm needs the optional dependency: pip install 'bsg-m3d2[timm]'") from e
        self.body = timm.create_model(name, pretrained=pretrained, features_only=True, out_indices=(-1,))
        info = self.body.feature_info
        self.stride = int(info.reduction()[-1])
        self.proj = nn.Conv2d(int(info.channels()[-1]), out_dim, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.proj(self.body(images)[-1])


class PrecomputedFeatures(nn.Module):
    """Features computed offline (e.g. ViT-B/16 patch tokens, as the official code): a 1x1 projection only.
    Input (M, feature_channels, Hf, Wf); ``stride`` is the image-to-feature ratio, known from the input."""

    stride = None

    def __init__(self, in_channels: int, out_dim: int):
        super().__init__()
        self.proj = nn.Conv2d(in_channels, out_dim, 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.proj(features)


# ImageNet statistics: the CNN does not care, timm models expect them.
PIXEL_MEAN = (0.485, 0.456, 0.406)
PIXEL_STD = (0.229, 0.224, 0.225)


def build_backbone(cfg) -> nn.Module:
    """The backbone named by ``cfg.model.backbone``."""
    m = cfg.model
    if m.backbone == "cnn":
        return SmallCNN(m.cnn_channels, m.embed_dim)
    if m.backbone == "timm":
        return TimmBackbone(m.timm_name, m.embed_dim, pretrained=m.timm_pretrained)
    return PrecomputedFeatures(m.feature_channels, m.embed_dim)
