"""Brute-force reference for tests and the benchmark: shapely polygons and plain Python loops.

A direct transcription of mmdetection3d's ``indoor_eval.eval_det_cls`` / ``average_precision`` (with a
stable score sort), kept deliberately naive so it can be checked by reading it.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon

from m3d2.geometry import box_corners


def box_iou_3d_reference(boxes_a, boxes_b) -> np.ndarray:
    """(N, M) 3D IoU of (N, 7) and (M, 7) boxes, one shapely intersection per pair."""
    boxes_a, boxes_b = np.asarray(boxes_a, float).reshape(-1, 7), np.asarray(boxes_b, float).reshape(-1, 7)
    polys_a = [Polygon(c[:4, :2]) for c in box_corners(boxes_a)]
    polys_b = [Polygon(c[:4, :2]) for c in box_corners(boxes_b)]
    out = np.zeros((len(boxes_a), len(boxes_b)))
    for i, (a, pa) in enumerate(zip(boxes_a, polys_a)):
        for j, (b, pb) in enumerate(zip(boxes_b, polys_b)):
            area = pa.intersection(pb).area
            overlap = max(0.0, min(a[2] + a[5] / 2, b[2] + b[5] / 2) - max(a[2] - a[5] / 2, b[2] - b[5] / 2))
            inter = area * overlap
            out[i, j] = inter / (a[3] * a[4] * a[5] + b[3] * b[4] * b[5] - inter)
    return out


def bev_iou_reference(boxes_a, boxes_b) -> np.ndarray:
    """(N, M) BEV IoU, one shapely intersection per pair."""
    out = np.zeros((len(boxes_a), len(boxes_b)))
    for i, a in enumerate(box_corners(np.asarray(boxes_a, float).reshape(-1, 7))):
        for j, b in enumerate(box_corners(np.asarray(boxes_b, float).reshape(-1, 7))):
            pa, pb = Polygon(a[:4, :2]), Polygon(b[:4, :2])
            inter = pa.intersection(pb).area
            out[i, j] = inter / (pa.area + pb.area - inter)
    return out


def average_precision_reference(recall: list[float], precision: list[float]) -> float:
    """mmdet3d ``average_precision(mode='area')`` in loops."""
    mrec = [0.0] + list(recall) + [1.0]
    mpre = [0.0] + list(precision) + [0.0]
    for i in range(len(mpre) - 1, 0, -1):
        mpre[i - 1] = max(mpre[i - 1], mpre[i])
    return sum((mrec[i + 1] - mrec[i]) * mpre[i + 1] for i in range(len(mrec) - 1) if mrec[i + 1] != mrec[i])


def evaluate_class_reference(preds, gts, thresholds) -> list[tuple[float, float]]:
    """(AP, AR) per threshold for one class.

    ``preds``: list of ``(viewpoint, score, box)``; ``gts``: list of ``(viewpoint, box)``; boxes (7,).
    Returns NaN AP/AR when there is no ground truth (as mmdet3d does).
    """
    by_vp: dict = {}
    for vp, box in gts:
        by_vp.setdefault(vp, []).append(box)
    npos = len(gts)
    order = sorted(range(len(preds)), key=lambda i: -preds[i][1])  # stable: ties keep input order
    # Each prediction's best ground truth, computed once (it does not depend on the threshold).
    best = {}
    for i in order:
        vp, _, box = preds[i]
        iou_max, jmax = -math.inf, -1
        for j, g in enumerate(by_vp.get(vp, [])):
            iou = box_iou_3d_reference([box], [g])[0, 0]
            if iou > iou_max:
                iou_max, jmax = iou, j
        best[i] = (iou_max, jmax)
    results = []
    for thr in thresholds:
        taken = {vp: [False] * len(boxes) for vp, boxes in by_vp.items()}
        tp, fp = [], []
        for i in order:
            vp = preds[i][0]
            iou_max, jmax = best[i]
            if jmax >= 0 and iou_max > thr and not taken[vp][jmax]:
                taken[vp][jmax] = True
                tp.append(1.0)
                fp.append(0.0)
            else:
                tp.append(0.0)
                fp.append(1.0)
        if npos == 0:
            results.append((math.nan, math.nan))
            continue
        recall, precision, ctp, cfp = [], [], 0.0, 0.0
        for t, f in zip(tp, fp):
            ctp, cfp = ctp + t, cfp + f
            recall.append(ctp / npos)
            precision.append(ctp / max(ctp + cfp, np.finfo(np.float64).eps))
        results.append((average_precision_reference(recall, precision), recall[-1] if recall else 0.0))
    return results
