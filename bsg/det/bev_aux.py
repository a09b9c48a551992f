"""Dense auxiliary supervision of the BEV features (CenterPoint-style centre cells), used in training only.

Every BEV cell predicts which classes have a box centre inside it (sigmoid focal loss) and, where one has,
that box's encoding with the centre taken from the cell centre: ``(cx - x_cell, cy - y_cell, cz, log dx,
log dy, log dz, yaw code)`` (L1, :mod:`bsg.det.boxes`). The set loss reaches the encoder through a few matched
queries; this head gives each of the 121 cells its own target and asks the features for the sub-cell position
that an 11 x 11 grid of ~0.9 m cells otherwise hides. It changes no output of the detector.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from bsg.det.boxes import CODE_SIZE, encode_boxes
from bsg.det.losses import normaliser, sigmoid_focal_loss


class BevAuxHead(nn.Module):
    """BEV features (B, Q, D) -> class logits (B, Q, C) and box codes (B, Q, 8) relative to the cell centres."""

    def __init__(self, dim: int, num_classes: int):
        super().__init__()
        self.num_classes = num_classes
        self.out = nn.Linear(dim, num_classes + CODE_SIZE)
        nn.init.zeros_(self.out.weight)
        with torch.no_grad():
            self.out.bias.zero_()
            self.out.bias[:num_classes] = -math.log((1 - 0.01) / 0.01)  # focal prior

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y = self.out(bev)
        return y[..., : self.num_classes], y[..., self.num_classes :]


def bev_targets(
    boxes: torch.Tensor,
    labels: torch.Tensor,
    grid_hw: tuple[int, int],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    num_classes: int,
    yaw_code: str,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Targets of one viewpoint: boxes (n, 7) ego frame, labels (n,). Returns ``cls`` (Q, C) in {0, 1},
    ``codes`` (Q, 8) (the centre as the offset from the cell centre, metres) and ``has`` (Q,) bool (cells
    holding a centre), Q = h * w with cell ``i = row * w + col`` as :func:`bsg.det.projection.bev_cell_centres`.
    Centres outside the grid are ignored; where two centres share a cell, the codes are the last box's."""
    h, w = grid_hw
    cell = torch.tensor([(x_range[1] - x_range[0]) / w, (y_range[1] - y_range[0]) / h], dtype=boxes.dtype)
    lo = torch.tensor([x_range[0], y_range[0]], dtype=boxes.dtype)
    pos = (boxes[:, :2] - lo) / cell  # (n, 2) in cells
    col, row = pos[:, 0].floor().long(), pos[:, 1].floor().long()
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    q = (row * w + col)[inside]
    local = boxes[inside].clone()
    local[:, :2] = (pos[inside] - torch.stack([col, row], -1)[inside] - 0.5) * cell
    cls = torch.zeros(h * w, num_classes, dtype=torch.float32)
    codes = torch.zeros(h * w, CODE_SIZE, dtype=torch.float32)
    has = torch.zeros(h * w, dtype=torch.bool)
    cls[q, labels[inside]] = 1.0
    codes[q] = encode_boxes(local, yaw_code).float()
    has[q] = True
    return cls, codes, has


class BevAuxCriterion:
    """Unweighted terms ``loss_bev_cls`` (focal, summed, over the number of centres) and ``loss_bev_box``
    (L1 of the codes over the cells holding a centre). Counts are averaged over DDP processes, as the set loss."""

    output_keys = ("bev_logits", "bev_codes")

    def __init__(self, grid_hw, x_range, y_range, num_classes: int, alpha: float, gamma: float, yaw_code: str):
        self.grid_hw, self.x_range, self.y_range = tuple(grid_hw), tuple(x_range), tuple(y_range)
        self.num_classes, self.alpha, self.gamma, self.yaw_code = num_classes, alpha, gamma, yaw_code

    def __call__(self, outputs: dict, targets: list[dict], across_ranks: bool = True) -> dict[str, torch.Tensor]:
        logits, codes = outputs["bev_logits"], outputs["bev_codes"]  # (B, Q, C), (B, Q, 8)
        made = [
            bev_targets(
                t["boxes"].cpu(),
                t["labels"].cpu(),
                self.grid_hw,
                self.x_range,
                self.y_range,
                self.num_classes,
                self.yaw_code,
            )
            for t in targets
        ]
        cls, target_codes, has = (torch.stack(x).to(logits.device) for x in zip(*made))
        num_pos, num_cells = normaliser(torch.stack([cls.sum(), has.sum().to(cls.dtype)]), across_ranks)
        return {
            "loss_bev_cls": sigmoid_focal_loss(logits, cls, self.alpha, self.gamma) / num_pos,
            "loss_bev_box": (codes[has] - target_codes[has]).abs().sum() / num_cells,
        }
