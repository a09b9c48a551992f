"""Box encodings the head regresses, and the axis-aligned target variant.

Boxes are the project's 7-DoF ``(cx, cy, cz, dx, dy, dz, yaw)`` (m3d2.geometry: gravity centre, full extents,
yaw about +z, metres, ego frame). The head predicts the 8-vector
``(cx, cy, cz, log dx, log dy, log dz, sin yaw, cos yaw)`` (DETR3D's "normalised" box, ``yaw_code`` ``sincos``),
on which the L1 loss and the matcher's box cost are computed.

``yaw_code`` ``sincos2`` stores ``(sin 2 yaw, cos 2 yaw)`` instead: a box is the same box after a half turn, and
canonical yaws live in ``[-pi/2, pi/2)``, so ``(sin yaw, cos yaw)`` jumps from ``(-1, 0)`` to ``(1, 0)`` between
two almost identical boxes at ``yaw = -pi/2`` and ``pi/2 - e``, while the doubled angle is continuous there.
Decoding gives ``yaw = atan2(sin 2yaw, cos 2yaw) / 2`` in ``(-pi/2, pi/2]``, the same box.

``yaw_code`` ``sincos4`` (not in the paper) uses the quarter-turn symmetry of a box's footprint as well: a box is the
same box turned by 90 degrees with ``dx`` and ``dy`` swapped, so each box is first written with its yaw in
``[-pi/4, pi/4)`` (``dx``, ``dy`` the extents along that yaw and across it, no longer ``dx >= dy``) and the code stores
``(sin 4 yaw, cos 4 yaw)``. Furniture in a room is aligned with the walls, so every box of a viewpoint then has
about the same yaw (the room's axes modulo 90 degrees), and which side is the long one moves into the extents;
with ``sincos2`` the yaw of each box is one of two perpendicular values, depending on its long side (measured on the
40-house world: the yaws of a 1500-step ``sincos2`` detector are no better than chance, README). The price is a jump
of the extents, ``(dx, dy) -> (dy, dx)``, at the cut ``yaw = +-pi/4``, where ``sincos2`` has none.
"""

from __future__ import annotations

import numpy as np
import torch

from m3d2.geometry import canonical_boxes

CODE_SIZE = 8
MIN_SIZE = 1e-3  # metres; sizes are clamped before the log
YAW_CODES = {"sincos": 1.0, "sincos2": 2.0, "sincos4": 4.0}  # name -> angle multiplier


def quarter_turn_form(boxes: torch.Tensor) -> torch.Tensor:
    """(..., 7) boxes -> the same boxes with ``yaw in [-pi/4, pi/4)``: a box turned by a quarter turn, with ``dx`` and
    ``dy`` swapped, covers the same points (the form ``sincos4`` encodes)."""
    yaw = boxes[..., 6]
    turns = torch.floor((yaw + torch.pi / 4) / (torch.pi / 2))  # quarter turns to take away
    odd = torch.remainder(turns, 2) == 1
    dx, dy = boxes[..., 3], boxes[..., 4]
    return torch.stack(
        [boxes[..., 0], boxes[..., 1], boxes[..., 2], torch.where(odd, dy, dx), torch.where(odd, dx, dy),
         boxes[..., 5], yaw - turns * (torch.pi / 2)], dim=-1)  # fmt: skip


def encode_boxes(boxes: torch.Tensor, yaw_code: str) -> torch.Tensor:
    """(..., 7) boxes -> (..., 8) encodings ``(cx, cy, cz, log dx, log dy, log dz, sin k yaw, cos k yaw)``
    with ``k`` = 1 (``sincos``), 2 (``sincos2``) or 4 (``sincos4``, on :func:`quarter_turn_form` boxes)."""
    k = YAW_CODES[yaw_code]
    if yaw_code == "sincos4":
        boxes = quarter_turn_form(boxes)
    centre, size, yaw = boxes[..., 0:3], boxes[..., 3:6], boxes[..., 6:7]
    return torch.cat([centre, size.clamp_min(MIN_SIZE).log(), (k * yaw).sin(), (k * yaw).cos()], dim=-1)


def decode_boxes(codes: torch.Tensor, yaw_code: str) -> torch.Tensor:
    """(..., 8) encodings -> (..., 7) boxes; yaw = atan2(sin, cos) / k (the pair need not be unit length)."""
    k = YAW_CODES[yaw_code]
    centre, log_size, sin, cos = codes[..., 0:3], codes[..., 3:6], codes[..., 6:7], codes[..., 7:8]
    return torch.cat([centre, log_size.exp(), torch.atan2(sin, cos) / k], dim=-1)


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
