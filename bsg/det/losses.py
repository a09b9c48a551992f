"""Set-prediction losses (paper sec. 3.3): sigmoid focal loss on classes, L1 on matched box encodings.

:class:`SetCriterion` returns a dict of named, unweighted terms: ``loss_cls`` / ``loss_bbox`` for the last
decoder layer and ``loss_cls_<l>`` / ``loss_bbox_<l>`` for the earlier ones (auxiliary losses).
:func:`weighted_total` applies the weights, in one place. Both terms are normalised by the number of
ground-truth boxes in the global batch (averaged over DDP processes, as DETR), so a run over W processes
with batch b equals one process with batch W * b.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
import torch.nn.functional as F

from bsg.det.matcher import HungarianMatcher, build_matcher


def sigmoid_focal_loss(logits: torch.Tensor, targets: torch.Tensor, alpha: float, gamma: float) -> torch.Tensor:
    """Summed focal loss (Lin et al.) of logits (..., C) against one-hot ``targets`` of the same shape."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    alpha_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (alpha_t * ce * (1 - p_t).pow(gamma)).sum()


def normaliser(counts: torch.Tensor, across_ranks: bool = True) -> torch.Tensor:
    """Loss normalisers: ``counts`` (this process's numbers of boxes / positive cells ...) averaged over the DDP
    processes when ``across_ranks`` and a process group is up (as DETR), then clamped to at least 1."""
    if across_ranks and dist.is_available() and dist.is_initialized():
        dist.all_reduce(counts)
        counts = counts / dist.get_world_size()
    return counts.clamp_min(1.0)


class SetCriterion(torch.nn.Module):
    """The set loss, plus the terms of each ``dense`` auxiliary criterion (``bsg.det.perspective``,
    ``bsg.det.bev_aux``, ``bsg.det.depth_loss``) whose ``output_keys`` the outputs carry (training mode)."""

    def __init__(
        self,
        matcher: HungarianMatcher,
        num_classes: int,
        alpha: float,
        gamma: float,
        aux_loss: bool = True,
        dense: tuple = (),
    ):
        super().__init__()
        self.matcher, self.num_classes, self.alpha, self.gamma = matcher, num_classes, alpha, gamma
        self.aux_loss, self.dense = aux_loss, tuple(dense)

    @staticmethod
    def _matched(indices, targets, device):
        """Flatten the per-viewpoint matches: (batch index, query index) of the predictions, target labels
        and target codes, each of length M = number of matched pairs in the batch."""
        batch = torch.cat([torch.full_like(src, b) for b, (src, _) in enumerate(indices)]).to(device)
        query = torch.cat([src for src, _ in indices]).to(device)
        labels = torch.cat([t["labels"][tgt.to(t["labels"].device)] for t, (_, tgt) in zip(targets, indices)])
        codes = torch.cat([t["codes"][tgt.to(t["codes"].device)] for t, (_, tgt) in zip(targets, indices)])
        return batch, query, labels.to(device), codes.to(device)

    def loss_labels(self, logits, matched, num_boxes) -> dict[str, torch.Tensor]:
        """logits (B, Q, C): matched queries should score their class, every other query nothing."""
        batch, query, labels, _ = matched
        onehot = torch.zeros_like(logits)
        onehot[batch, query, labels] = 1.0
        return {"loss_cls": sigmoid_focal_loss(logits, onehot, self.alpha, self.gamma) / num_boxes}

    def loss_boxes(self, codes, matched, num_boxes) -> dict[str, torch.Tensor]:
        """codes (B, Q, 8): L1 between matched predicted and target encodings."""
        batch, query, _, tgt = matched
        return {"loss_bbox": F.l1_loss(codes[batch, query], tgt.to(codes.dtype), reduction="sum") / num_boxes}

    def layer_losses(self, logits, codes, targets, num_boxes) -> dict[str, torch.Tensor]:
        matched = self._matched(self.matcher(logits, codes, targets), targets, logits.device)
        return {**self.loss_labels(logits, matched, num_boxes), **self.loss_boxes(codes, matched, num_boxes)}

    def forward(self, outputs: dict[str, torch.Tensor], targets: list[dict], across_ranks: bool = True):
        """``outputs`` from the model (``logits`` (L, B, Q, C), ``codes`` (L, B, Q, 8)); ``targets[b]`` has
        ``labels`` (n_b,) and ``codes`` (n_b, 8) on the outputs' device. ``across_ranks=False`` normalises by
        this process's boxes only (evaluation on one process). Returns the dict of unweighted terms."""
        logits, codes = outputs["logits"], outputs["codes"]
        num_boxes = torch.tensor(float(sum(len(t["labels"]) for t in targets)), device=logits.device)
        num_boxes = normaliser(num_boxes, across_ranks)
        terms = self.layer_losses(logits[-1], codes[-1], targets, num_boxes)
        if self.aux_loss:
            for layer in range(logits.shape[0] - 1):
                aux = self.layer_losses(logits[layer], codes[layer], targets, num_boxes)
                terms.update({f"{k}_{layer}": v for k, v in aux.items()})
        for criterion in self.dense:
            if all(k in outputs for k in criterion.output_keys):
                terms.update(criterion(outputs, targets, across_ranks))
        return terms


def loss_weights(cls_weight: float, bbox_weight: float, **dense_weights: float) -> dict[str, float]:
    """Weight of a term by its name's stem (``loss_cls_3`` has the weight of ``loss_cls``); ``dense_weights``
    name the auxiliary terms without the ``loss_`` prefix (``persp_cls=1.0``)."""
    return {"loss_cls": cls_weight, "loss_bbox": bbox_weight, **{f"loss_{k}": v for k, v in dense_weights.items()}}


def weighted_total(terms: dict[str, torch.Tensor], weights: dict[str, float]) -> torch.Tensor:
    """The training loss: sum of every term times the weight of its stem."""
    total = 0.0
    for name, value in terms.items():
        stem = name.rstrip("0123456789").rstrip("_")
        total = total + weights[stem] * value
    return total


def build_criterion(cfg) -> tuple[SetCriterion, dict[str, float]]:
    from bsg.det.bev_aux import BevAuxCriterion  # these import this module
    from bsg.det.depth_loss import DepthCriterion, uses_depth
    from bsg.det.perspective import PerspectiveCriterion

    c, m = cfg.loss, cfg.model
    dense = []
    if m.perspective_aux:
        dense.append(PerspectiveCriterion(m.num_classes, c.focal_alpha, c.focal_gamma))
    if m.bev_aux:
        grid = (m.bev_h, m.bev_w)
        dense.append(
            BevAuxCriterion(grid, m.x_range, m.y_range, m.num_classes, c.focal_alpha, c.focal_gamma, m.yaw_code)
        )
    if uses_depth(cfg):
        dense.append(DepthCriterion())
    criterion = SetCriterion(build_matcher(cfg), m.num_classes, c.focal_alpha, c.focal_gamma, c.aux_loss, dense)
    weights = loss_weights(
        c.cls_weight,
        c.bbox_weight,
        persp_cls=c.persp_cls_weight,
        persp_depth=c.persp_depth_weight,
        bev_cls=c.bev_cls_weight,
        bev_box=c.bev_box_weight,
        depth=c.depth_weight,
    )
    return criterion, weights
