"""BEVDepth's view transformer (Li et al. 2023): LSS with a camera-aware depth net, trained with depth supervision.

The lift-splat is :class:`bsg.det.lss.LSSEncoder`'s, unchanged; only the depth net differs. BEVDepth's
camera-awareness: an MLP on each camera's calibration gives a channel-wise gate (squeeze-and-excitation
style, ``x * sigmoid(mlp(camera))``) on the camera features, one gate before the ``D`` depth logits and one
before the ``C`` context channels, so the depth net can learn how the intrinsics map image size to depth.
The two halves of LSS's 1x1 ``depth_net`` are applied to the two gated feature maps (same parameters, same
cost). BEVDepth's residual blocks, ASPP and deformable convolution in the depth net are left out.

The calibration vector of a camera (:func:`camera_inputs`, 8 numbers) is what depth depends on and nothing
the augmentation turns: the intrinsics of the feature map over the feature map's size (``fx / W, fy / H,
cx / W, cy / H``, resolution-free and O(1)), and the yaw-free part of ``cam2ego``: the ego up axis in the
camera frame (row 3 of its rotation: pitch and roll) and the camera height (ego z, metres). A turn of the ego
frame about +z changes neither; a mirror (:mod:`bsg.det.augment`) flips ``cx`` and the up axis's camera x
with the image, as it should.

Depth supervision (training only; inference is camera-only, as the paper) is :mod:`bsg.det.depth_loss`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bsg.det.lss import LSSEncoder

NUM_CAMERA_INPUTS = 8


def camera_inputs(K: torch.Tensor, cam2ego: torch.Tensor, image_hw: tuple[int, int]) -> torch.Tensor:
    """(..., 8) float32 calibration vectors ``(fx / W, fy / H, cx / W, cy / H, up_x, up_y, up_z, height)`` from
    K (..., 3, 3) for ``image_hw`` = (H, W) and cam2ego (..., 4, 4)."""
    H, W = image_hw
    K, cam2ego = K.float(), cam2ego.float()
    intrinsics = torch.stack([K[..., 0, 0] / W, K[..., 1, 1] / H, K[..., 0, 2] / W, K[..., 1, 2] / H], dim=-1)
    up = cam2ego[..., 2, :3]  # ego +z in camera coordinates (R^T e_z)
    return torch.cat([intrinsics, up, cam2ego[..., 2, 3:4]], dim=-1)


class CameraGate(nn.Module):
    """Calibration vectors (M, 8) -> channel gates (M, C) in (0, 1) (BEVDepth's Mlp + SELayer)."""

    def __init__(self, dim: int):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(NUM_CAMERA_INPUTS, dim),
            nn.ReLU(inplace=True),
            nn.Linear(dim, dim),
            nn.ReLU(inplace=True),
            nn.Linear(dim, dim),
        )

    def forward(self, cameras: torch.Tensor) -> torch.Tensor:
        return self.mlp(cameras).sigmoid()


class BEVDepthEncoder(LSSEncoder):
    """:class:`bsg.det.lss.LSSEncoder` (same arguments, outputs and splat) whose depth net sees the cameras."""

    def __init__(self, dim: int, **lss_kwargs):
        super().__init__(dim, **lss_kwargs)
        self.depth_gate = CameraGate(dim)
        self.context_gate = CameraGate(dim)

    def lift_views(self, feats, K, cam2ego, image_hw) -> tuple[torch.Tensor, torch.Tensor]:
        """feats (B, N, C, Hf, Wf), K (B, N, 3, 3) for ``image_hw``, cam2ego (B, N, 4, 4) -> depth distribution
        (B, N, D, Hf, Wf) (softmax over D) and context (B, N, C, Hf, Wf), both float32."""
        B, N, C, Hf, Wf = feats.shape
        D = len(self.depth_bins)
        x = feats.reshape(B * N, C, Hf, Wf)
        cameras = camera_inputs(K, cam2ego, image_hw).reshape(B * N, NUM_CAMERA_INPUTS)
        w, b = self.depth_net.weight, self.depth_net.bias  # (D + C, C, 1, 1): depth logits, then context
        x_depth = x * self.depth_gate(cameras)[:, :, None, None].to(x.dtype)  # (B*N, C, Hf, Wf)
        x_context = x * self.context_gate(cameras)[:, :, None, None].to(x.dtype)
        logits = F.conv2d(x_depth, w[:D], b[:D])  # (B*N, D, Hf, Wf)
        context = F.conv2d(x_context, w[D:], b[D:])  # (B*N, C, Hf, Wf)
        depth = logits.float().softmax(dim=1).view(B, N, D, Hf, Wf)
        return depth, context.float().view(B, N, C, Hf, Wf)
