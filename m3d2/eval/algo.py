"""Detection matching and VOC all-point AP with mmdetection3d indoor semantics (pure numpy, no I/O).

Per class, the predictions of all viewpoints are sorted by score, descending; equal scores keep their input
order (a stable sort; mmdet3d's unstable ``argsort`` leaves that order unspecified). Each prediction is
compared with the same-class ground truth of its own viewpoint and takes the box of highest IoU (the first
in input order on a tie). It is a true positive iff that IoU is ``> threshold`` (strict) and the box is not
matched yet by a higher-ranked prediction, else a false positive; a prediction never falls back to its
second-best box. AP is the area under the monotone precision envelope (VOC all-point / "area"); AR is the
recall after all detections.

Because a prediction's box does not depend on earlier matches, the greedy loop reduces to "the first
candidate in score order claims its box", which is what :func:`match_sorted` computes without a loop.

:func:`tp_errors` adds nuScenes' true-positive errors (Caesar et al. 2020), which say what is wrong with the boxes that
are found: the same matching with the centre distance instead of IoU (a prediction takes the nearest same-class box
of its viewpoint; a true positive iff that distance is ``< distance`` and the box is not claimed yet), then per class
the means over the true positives of the translation error (centre distance, m), the scale error (1 - the 3D IoU
of the two boxes put on one centre and yaw, long side to long side) and the orientation error (the smallest yaw
difference modulo 180 degrees, in radians: a box is the same box after a half turn). nuScenes averages the errors
along the PR curve above 10 % recall; here they are the means over all true positives. nuScenes measures the
centre distance in the ground plane; indoors objects stand on each other (a cushion on a sofa, pictures one above
the other), so here it is the 3D distance between the gravity centres.
"""

from __future__ import annotations

import numpy as np

from m3d2.eval.data_classes import ClassMetrics, ThresholdMetrics
from m3d2.eval.iou import paired_box_iou_3d
from m3d2.geometry import canonical_boxes, wrap_half_pi


def same_group_pairs(pred_groups: np.ndarray, gt_groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs ``(i, j)`` with ``pred_groups[i] == gt_groups[j]`` (integer group ids, e.g.
    viewpoint x class). Pairs come ordered by ``i``, then by ``j`` ascending."""
    pred_groups, gt_groups = np.asarray(pred_groups, np.int64), np.asarray(gt_groups, np.int64)
    gt_order = np.argsort(gt_groups, kind="stable")
    sorted_groups = gt_groups[gt_order]
    start = np.searchsorted(sorted_groups, pred_groups, "left")
    counts = np.searchsorted(sorted_groups, pred_groups, "right") - start
    pred_idx = np.repeat(np.arange(len(pred_groups)), counts)
    offset = np.arange(len(pred_idx)) - np.repeat(np.cumsum(counts) - counts, counts)
    return pred_idx, gt_order[np.repeat(start, counts) + offset]


def best_match(n_pred: int, pred_idx: np.ndarray, gt_idx: np.ndarray, iou: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each prediction, the highest IoU over its pairs and the ground-truth index that gives it (the lowest
    index on a tie). Predictions without pairs get IoU 0 and index -1. Returns ((n_pred,) float, (n_pred,) int)."""
    best_iou, best_gt = np.zeros(n_pred), np.full(n_pred, -1, dtype=np.int64)
    if len(iou):
        order = np.lexsort((gt_idx, -iou, pred_idx))  # by prediction, then IoU descending, then gt index
        p = pred_idx[order]
        first = order[np.r_[True, p[1:] != p[:-1]]]
        best_iou[pred_idx[first]] = iou[first]
        best_gt[pred_idx[first]] = gt_idx[first]
    return best_iou, best_gt


def rank_by_score(scores: np.ndarray) -> np.ndarray:
    """Indices sorting ``scores`` descending; equal scores keep their input order."""
    return np.argsort(-np.asarray(scores, np.float64), kind="stable")


def match_sorted(best_iou: np.ndarray, best_gt: np.ndarray, threshold: float) -> np.ndarray:
    """(n,) true-positive flags of predictions already in rank order: IoU ``> threshold`` and the first
    (highest-ranked) claim on its ground-truth box."""
    tp = np.zeros(len(best_iou), dtype=bool)
    candidates = np.flatnonzero(best_iou > threshold)
    _, first = np.unique(best_gt[candidates], return_index=True)
    tp[candidates[first]] = True
    return tp


def average_precision(tp: np.ndarray, n_gt: int) -> float:
    """VOC all-point AP of ranked true-positive flags ``tp`` (n,) against ``n_gt`` > 0 ground-truth boxes.

    Recall rises by ``1 / n_gt`` at each true positive, so the area under the precision envelope is the mean
    of the envelope at the true positives over all ``n_gt`` boxes (exactly 1.0 for perfect detections).
    """
    if not tp.any():
        return 0.0
    precision = np.cumsum(tp) / np.arange(1, len(tp) + 1)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    return float(envelope[tp].sum() / n_gt)


def threshold_metrics(tp: np.ndarray, ranked_scores: np.ndarray, n_gt: int, threshold: float) -> ThresholdMetrics:
    """Metrics of one class at one threshold from ranked true-positive flags and scores."""
    if n_gt == 0:
        return ThresholdMetrics(threshold, None, None, 0, int(len(tp)))
    tp_cum = np.cumsum(tp)
    precision = tp_cum / np.arange(1, len(tp) + 1)
    return ThresholdMetrics(
        threshold=threshold,
        ap=average_precision(tp, n_gt),
        ar=float(tp.sum() / n_gt),
        n_tp=int(tp.sum()),
        n_fp=int(len(tp) - tp.sum()),
        recall=tuple((tp_cum[tp] / n_gt).tolist()),
        precision=tuple(precision[tp].tolist()),
        score=tuple(np.asarray(ranked_scores, np.float64)[tp].tolist()),
    )


def _candidate_pairs(pred_boxes, pred_labels, pred_groups, gt_boxes, gt_labels, gt_groups, n_classes: int):
    """The inputs as float64 boxes and int64 labels, and the (prediction, ground truth) index pairs that may match:
    same viewpoint and same class (:func:`same_group_pairs` on viewpoint x class keys)."""
    pred_boxes = np.asarray(pred_boxes, np.float64).reshape(-1, 7)
    gt_boxes = np.asarray(gt_boxes, np.float64).reshape(-1, 7)
    pred_labels, gt_labels = np.asarray(pred_labels, np.int64), np.asarray(gt_labels, np.int64)
    pred_key = np.asarray(pred_groups, np.int64) * n_classes + pred_labels
    gt_key = np.asarray(gt_groups, np.int64) * n_classes + gt_labels
    return (pred_boxes, gt_boxes, pred_labels, gt_labels, *same_group_pairs(pred_key, gt_key))


def evaluate_detections(
    pred_boxes: np.ndarray,
    pred_scores: np.ndarray,
    pred_labels: np.ndarray,
    pred_groups: np.ndarray,
    gt_boxes: np.ndarray,
    gt_labels: np.ndarray,
    gt_groups: np.ndarray,
    class_names: tuple[str, ...],
    thresholds: tuple[float, ...],
) -> tuple[ClassMetrics, ...]:
    """Score detections against ground truth.

    ``*_boxes`` (N, 7) / (M, 7) in the :mod:`m3d2.geometry` convention; ``pred_scores`` (N,); ``*_labels``
    integer indices into ``class_names``; ``*_groups`` integer viewpoint ids (predictions are only compared
    with ground truth of the same group and label). Returns one :class:`ClassMetrics` per class name.
    """
    pred_boxes, gt_boxes, pred_labels, gt_labels, pred_idx, gt_idx = _candidate_pairs(
        pred_boxes, pred_labels, pred_groups, gt_boxes, gt_labels, gt_groups, len(class_names)
    )
    iou = paired_box_iou_3d(pred_boxes[pred_idx], gt_boxes[gt_idx])
    best_iou, best_gt = best_match(len(pred_boxes), pred_idx, gt_idx, iou)

    out = []
    for label, name in enumerate(class_names):
        members = np.flatnonzero(pred_labels == label)
        ranked = members[rank_by_score(np.asarray(pred_scores)[members])]
        n_gt = int((gt_labels == label).sum())
        ranked_scores = np.asarray(pred_scores, np.float64)[ranked]
        by_threshold = tuple(
            threshold_metrics(match_sorted(best_iou[ranked], best_gt[ranked], t), ranked_scores, n_gt, t)
            for t in thresholds
        )
        out.append(ClassMetrics(name, n_gt, len(members), by_threshold))
    return tuple(out)


def tp_errors(
    pred_boxes: np.ndarray,
    pred_scores: np.ndarray,
    pred_labels: np.ndarray,
    pred_groups: np.ndarray,
    gt_boxes: np.ndarray,
    gt_labels: np.ndarray,
    gt_groups: np.ndarray,
    class_names: tuple[str, ...],
    distance: float,
) -> dict[str, dict]:
    """nuScenes-style true-positive errors per class (module docstring), inputs as :func:`evaluate_detections`.

    Returns ``{class: {"n_tp", "ATE", "ASE", "AOE"}}`` for every class with ground truth; the errors are None for a
    class without a true positive at ``distance`` metres."""
    pred_boxes, gt_boxes, pred_labels, gt_labels, pred_idx, gt_idx = _candidate_pairs(
        pred_boxes, pred_labels, pred_groups, gt_boxes, gt_labels, gt_groups, len(class_names)
    )
    dist = np.linalg.norm(pred_boxes[pred_idx, :3] - gt_boxes[gt_idx, :3], axis=1)
    closeness, nearest = best_match(len(pred_boxes), pred_idx, gt_idx, distance - dist)  # > 0 iff nearer than distance
    out = {}
    for label, name in enumerate(class_names):
        if not (gt_labels == label).any():
            continue
        members = np.flatnonzero(pred_labels == label)
        ranked = members[rank_by_score(np.asarray(pred_scores)[members])]
        tp = ranked[match_sorted(closeness[ranked], nearest[ranked], 0.0)]
        entry = {"n_tp": int(len(tp)), "ATE": None, "ASE": None, "AOE": None}
        if len(tp):  # canonical forms (dx >= dy): the same box has the same extents, its yaw the same modulo pi
            p, g = canonical_boxes(pred_boxes[tp]), canonical_boxes(gt_boxes[nearest[tp]])
            inter = np.prod(np.minimum(p[:, 3:6], g[:, 3:6]), axis=1)
            union = np.prod(p[:, 3:6], axis=1) + np.prod(g[:, 3:6], axis=1) - inter
            entry["ATE"] = float(np.linalg.norm(p[:, :3] - g[:, :3], axis=1).mean())
            entry["ASE"] = float((1.0 - inter / union).mean())
            entry["AOE"] = float(np.abs(wrap_half_pi(p[:, 6] - g[:, 6])).mean())
        out[name] = entry
    return out
