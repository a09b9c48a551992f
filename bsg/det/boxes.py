"""Box encodings the head regresses, and the axis-aligned target variant.

Boxes are the project's 7-DoF ``(cx, cy, cz, dx, dy, dz, yaw)`` (m3d2.geometry: gravity centre, full extents,
yaw about +z, metres, ego frame). The head predicts the 8-vector
``(cx, cy, cz, log dx, log dy, log dz, sin yaw, cos yaw)`` (DETR3D's "normalised" box), on which the L1 loss
and the matcher's box cost are computed.
"""

from __future__ import annotations

import numpy as np
import torch

from m3d2.geometry import canonical_boxes

CODE_SIZE = 8
MIN_SIZE = 1e-3  # metres; sizes are clamped before the log


def encode_boxes(boxes: torch.Tensor) -> torch.Tensor:
    """(..., 7) boxes -> (..., 8) encodings ``(cx, cy, cz, log dx, log dy, log dz, sin yaw, cos yaw)``."""
    centre, size, yaw = boxes[..., 0:3], boxes[..., 3:6], boxes[..., 6:7]
    return torch.cat([centre, size.clamp_min(MIN_SIZE).log(), yaw.sin(), yaw.cos()], dim=-1)


def decode_boxes(codes: torch.Tensor) -> torch.Tensor:
    """(..., 8) encodings -> (..., 7) boxes; yaw = atan2(sin, cos) (the pair need not be unit length)."""
    centre, log_size, sin, cos = codes[..., 0:3], codes[..., 3:6], codes[..., 6:7], codes[..., 7:8]
    return torch.cat([centre, log_size.exp(), torch.atan2(sin, cos)], dim=-1)


def axis_aligned(boxes: np.ndarray) -> np.ndarray:
    """(N, 7) boxes -> (N, 7) the smallest axis-aligned boxes containing them: yaw 0, dx / dy the x / y extents.

    This is the target of ``box_mode: aabb`` (the official release has yaw 0 everywhere). The result is not
    canonical when the y extent is the larger one; :func:`m3d2.geometry.canonical_boxes` makes it so.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    c, s = np.abs(np.cos(b[:, 6])), np.abs(np.sin(b[:, 6]))
    out = b.copy()
    out[:, 3] = b[:, 3] * c + b[:, 4] * s
    out[:, 4] = b[:, 3] * s + b[:, 4] * c
    out[:, 6] = 0.0
    return out


def to_canonical(boxes: torch.Tensor) -> np.ndarray:
    """(N, 7) predicted boxes -> (N, 7) float64 canonical boxes (``dx >= dy``, ``yaw in [-pi/2, pi/2)``)."""
    return canonical_boxes(boxes.detach().to("cpu", torch.float64).numpy())
