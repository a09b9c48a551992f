"""From head outputs to detections: top-k over queries x classes, decoded to canonical ego-frame boxes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bsg.det.boxes import decode_boxes, to_canonical


@dataclass(frozen=True)
class Detections:
    """Detections of one viewpoint: ``scores`` (k,) in [0, 1] descending, ``labels`` (k,) class ids,
    ``boxes`` (k, 7) canonical boxes in the ego frame (m3d2.geometry conventions)."""

    scores: np.ndarray
    labels: np.ndarray
    boxes: np.ndarray


@torch.no_grad()
def postprocess(logits: torch.Tensor, codes: torch.Tensor, topk: int, yaw_code: str) -> list[Detections]:
    """logits (B, Q, C) and codes (B, Q, 8) of the last decoder layer (yaw encoded as ``yaw_code``, see
    :mod:`bsg.det.boxes`; the model's ``model.yaw_code``, no default) -> one :class:`Detections` per
    viewpoint, the ``topk`` highest sigmoid scores over all (query, class) pairs (a query may appear with
    several classes, as DETR3D's post-processing)."""
    B, Q, C = logits.shape
    scores = logits.float().sigmoid().flatten(1)  # (B, Q*C)
    top, flat = scores.topk(min(topk, Q * C), dim=1)  # (B, k)
    query, label = flat // C, flat % C
    picked = torch.gather(codes.float(), 1, query[..., None].expand(-1, -1, codes.shape[-1]))  # (B, k, 8)
    boxes = decode_boxes(picked, yaw_code)  # (B, k, 7)
    return [
        Detections(top[b].cpu().numpy().astype(np.float64), label[b].cpu().numpy(), to_canonical(boxes[b]))
        for b in range(B)
    ]
