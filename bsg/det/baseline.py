"""A no-image baseline: where each class tends to be around a viewpoint, learned from the training split.

For every class, the training boxes (ego frame) are binned on a BEV grid of ``cell`` metres; every viewpoint
gets the same detections: one box per (class, cell) at the bin's mean centre with the class's mean size and
yaw 0, scored by how often that class occupies that cell per training viewpoint. The detector must beat it.
"""

from __future__ import annotations

import numpy as np

from bsg.det.postprocess import Detections
from m3d2.geometry import canonical_boxes


def fit_prior(boxes: np.ndarray, labels: np.ndarray, num_viewpoints: int, cell: float = 1.0, topk: int = 50):
    """(N, 7) training boxes and (N,) labels of ``num_viewpoints`` viewpoints -> :class:`Detections` (the
    ``topk`` most frequent (class, cell) boxes), the same for every viewpoint."""
    boxes, labels = np.asarray(boxes, dtype=np.float64).reshape(-1, 7), np.asarray(labels, dtype=np.int64)
    if len(boxes) == 0:
        return Detections(np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 7)))
    ij = np.floor(boxes[:, :2] / cell).astype(np.int64)
    groups, inverse, counts = np.unique(np.column_stack([labels, ij]), axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    centres = np.stack([np.bincount(inverse, boxes[:, d]) / counts for d in range(3)], axis=1)  # (G, 3)
    class_size = {c: boxes[labels == c, 3:6].mean(0) for c in np.unique(labels)}
    sizes = np.stack([class_size[c] for c in groups[:, 0]])
    order = np.argsort(-counts, kind="stable")[:topk]
    out = canonical_boxes(np.column_stack([centres, sizes, np.zeros(len(groups))])[order])
    scores = np.minimum(counts[order] / max(num_viewpoints, 1), 1.0)
    return Detections(scores.astype(np.float64), groups[order, 0], out)


def prior_from_reader(reader, split: str, cell: float = 1.0, topk: int = 50) -> Detections:
    """:func:`fit_prior` on every box of ``split`` (boxes only, images are not read)."""
    keys = reader.keys(split=split)
    samples = [reader.sample(s, v, images=False) for s, v in keys]
    boxes = np.concatenate([s.boxes.reshape(-1, 7) for s in samples]) if samples else np.zeros((0, 7))
    labels = np.concatenate([s.class_ids.reshape(-1) for s in samples]) if samples else np.zeros(0, dtype=np.int64)
    return fit_prior(boxes, labels, len(keys), cell, topk)
