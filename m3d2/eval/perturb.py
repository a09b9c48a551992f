"""Synthetic predictions: ground-truth boxes jittered, some dropped, false positives added (for sweeps and demos).

Each kept ground-truth box gets centre noise ``N(0, center_sigma)`` per axis (m), multiplicative size noise
``exp(N(0, size_sigma))`` per extent, and yaw noise ``N(0, yaw_sigma)`` (rad). Its score is
``1 / (1 + e)`` with ``e = |centre shift| + |log size change| + |yaw change|`` (a unit-mixing heuristic:
larger perturbations rank lower). False positives copy the class and size of a random ground-truth box and
sit at a uniform position in ``[-5, 5]^2`` m (height of the copied box) with a uniform yaw, in a uniformly
chosen viewpoint of the split, with scores uniform in ``[0, 0.5)``. Same inputs and seed give the same table.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from m3d2.errors import InputError
from m3d2.eval.ground_truth import GroundTruth
from m3d2.eval.predictions import predictions_table
from m3d2.geometry import canonical_boxes

BEV_HALF_EXTENT = 5.0  # metres: the BEV range [-5, 5] m of the paper


def jitter_predictions(
    gt: GroundTruth,
    center_sigma: float = 0.1,
    size_sigma: float = 0.1,
    yaw_sigma: float = 0.1,
    drop: float = 0.0,
    false_positives: float = 0.0,
    seed: int = 0,
) -> pa.Table:
    """A prediction table (see :data:`m3d2.eval.predictions.PREDICTION_SCHEMA`): the jittered kept boxes in
    ground-truth order, then ``round(false_positives * n_gt)`` false positives."""
    for name, value in (("center_sigma", center_sigma), ("size_sigma", size_sigma), ("yaw_sigma", yaw_sigma)):
        if not value >= 0:
            raise InputError(f"{name} must be >= 0, got {value}")
    if not 0 <= drop <= 1:
        raise InputError(f"drop must be a fraction in [0, 1], got {drop}")
    if not false_positives >= 0:
        raise InputError(f"false_positives must be >= 0 (a fraction of the ground-truth count), got {false_positives}")
    rng = np.random.default_rng(seed)
    n = len(gt.boxes)
    keep = rng.random(n) >= drop
    d_centre = rng.normal(0.0, center_sigma, (n, 3))
    d_log_size = rng.normal(0.0, size_sigma, (n, 3))
    d_yaw = rng.normal(0.0, yaw_sigma, n)
    boxes = gt.boxes.copy()
    boxes[:, :3] += d_centre
    boxes[:, 3:6] *= np.exp(d_log_size)
    boxes[:, 6] += d_yaw
    error = np.linalg.norm(d_centre, axis=1) + np.linalg.norm(d_log_size, axis=1) + np.abs(d_yaw)
    scores = 1.0 / (1.0 + error)

    n_fp = int(round(false_positives * n)) if n else 0
    template = rng.integers(0, max(n, 1), n_fp)
    fp_vp = rng.integers(0, len(gt.viewpoints), n_fp)
    fp_boxes = gt.boxes[template].copy() if n_fp else np.zeros((0, 7))
    fp_boxes[:, :2] = rng.uniform(-BEV_HALF_EXTENT, BEV_HALF_EXTENT, (n_fp, 2))
    fp_boxes[:, 6] = rng.uniform(-np.pi / 2, np.pi / 2, n_fp)
    fp_scores = rng.uniform(0.0, 0.5, n_fp)

    vp = gt.box_viewpoint[keep]
    return predictions_table(
        np.r_[gt.scans[vp], gt.scans[fp_vp]],
        np.r_[gt.viewpoints[vp], gt.viewpoints[fp_vp]],
        np.r_[gt.class_name[keep], gt.class_name[template] if n_fp else np.zeros(0, object)],
        np.r_[scores[keep], fp_scores],
        canonical_boxes(np.r_[boxes[keep], fp_boxes]),
    )
