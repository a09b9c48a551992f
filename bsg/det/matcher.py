"""Hungarian matching of predicted to ground-truth boxes (DETR3D's assigner, as the paper's sec. 3.3)."""

from __future__ import annotations

import torch
from scipy.optimize import linear_sum_assignment


class HungarianMatcher:
    """One-to-one assignment minimising ``cls_cost * focal_cost + bbox_cost * L1(codes)`` per viewpoint.

    The focal class cost is the focal loss of predicting the target class minus that of predicting
    background, for the target class only (the other classes' terms are the same for every target and do
    not change the assignment). The box cost is the L1 distance of the 8-vector encodings.
    """

    def __init__(self, cls_cost: float = 2.0, bbox_cost: float = 0.25, alpha: float = 0.25, gamma: float = 2.0):
        self.cls_cost, self.bbox_cost, self.alpha, self.gamma = cls_cost, bbox_cost, alpha, gamma

    @torch.no_grad()
    def __call__(self, logits: torch.Tensor, codes: torch.Tensor, targets: list[dict]) -> list[tuple]:
        """logits (B, Q, C), codes (B, Q, 8); ``targets[b]`` has ``labels`` (n_b,) int64 and ``codes``
        (n_b, 8). Returns for each b ``(pred_idx, tgt_idx)`` int64 tensors of length ``min(Q, n_b)``,
        ``pred_idx`` ascending (scipy's order); a viewpoint without targets gets two empty tensors."""
        B, Q, _ = logits.shape
        sizes = [len(t["labels"]) for t in targets]
        if sum(sizes) == 0:
            empty = torch.zeros(0, dtype=torch.int64)
            return [(empty, empty) for _ in range(B)]
        # Costs for the whole batch at once (B*Q predictions x all targets), then split per viewpoint.
        prob = logits.flatten(0, 1).float().sigmoid()  # (B*Q, C)
        labels = torch.cat([t["labels"] for t in targets])
        tgt_codes = torch.cat([t["codes"] for t in targets]).float()
        eps = 1e-8
        neg = (1 - self.alpha) * prob.pow(self.gamma) * -(1 - prob + eps).log()
        pos = self.alpha * (1 - prob).pow(self.gamma) * -(prob + eps).log()
        cost_cls = pos[:, labels] - neg[:, labels]  # (B*Q, T)
        cost_box = torch.cdist(codes.flatten(0, 1).float(), tgt_codes, p=1)  # (B*Q, T)
        cost = self.cls_cost * cost_cls + self.bbox_cost * cost_box
        # scipy rejects NaN; a diverged model still gets matched so the training loop can report the loss.
        cost = cost.nan_to_num(nan=1e8, posinf=1e8, neginf=-1e8).view(B, Q, -1).cpu().numpy()
        out, start = [], 0
        for b, n in enumerate(sizes):
            rows, cols = linear_sum_assignment(cost[b, :, start : start + n])
            out.append((torch.as_tensor(rows, dtype=torch.int64), torch.as_tensor(cols, dtype=torch.int64)))
            start += n
        return out


def build_matcher(cfg) -> HungarianMatcher:
    c = cfg.loss
    return HungarianMatcher(c.match_cls_cost, c.match_bbox_cost, c.focal_alpha, c.focal_gamma)
