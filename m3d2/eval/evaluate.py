"""Orchestration of one evaluation: load, score, and write the results files (no math here).

Python use (what the CLI does)::

    from m3d2.eval.evaluate import evaluate
    result = evaluate("build/", "val_unseen", "preds.parquet")
    result.summary()["mAP@0.50"]
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from m3d2 import __version__
from m3d2.errors import InputError
from m3d2.eval.algo import evaluate_detections, tp_errors
from m3d2.eval.config import EvalConfig, load_config
from m3d2.eval.data_classes import EvalResult
from m3d2.eval.ground_truth import GroundTruth, load_ground_truth
from m3d2.eval.predictions import Predictions, load_predictions
from m3d2.eval.render import plot_pr_curves
from m3d2.io.atomic import write_text_atomic

TP_DISTANCE = 0.5  # metres: centre distance of a true positive for the TP errors (nuScenes: 2 m for cars)
SUMMARY_FILE = "metrics_summary.json"
DETAILS_FILE = "metrics_details.json"


def _labels(names: np.ndarray, classes: tuple[str, ...]) -> np.ndarray:
    """Index of each name in ``classes``; -1 for a (valid) class the config does not evaluate."""
    lookup = {c: i for i, c in enumerate(classes)}
    return np.fromiter((lookup.get(c, -1) for c in names.tolist()), np.int64, len(names))


def _ignored(names: np.ndarray, labels: np.ndarray) -> dict[str, int]:
    skipped, counts = np.unique(names[labels < 0].astype(str), return_counts=True)
    return {str(k): int(c) for k, c in zip(skipped, counts)}


def prediction_viewpoints(gt: GroundTruth, predictions: Predictions) -> np.ndarray:
    """(N,) index of each prediction's viewpoint in ``gt.scans`` / ``gt.viewpoints``; InputError for one outside
    the split."""
    index = gt.viewpoint_index
    keys = zip(predictions.scan.tolist(), predictions.viewpoint.tolist())
    groups = np.fromiter((index.get(k, -1) for k in keys), np.int64, len(predictions))
    if (groups < 0).any():
        raise InputError(f"predictions name viewpoints outside split '{gt.split}' (validate them against this split)")
    return groups


def evaluate_loaded(
    gt: GroundTruth, predictions: Predictions, config: EvalConfig, tp_distance: float | None = TP_DISTANCE
) -> EvalResult:
    """Evaluate validated predictions against a loaded split; classes outside ``config.classes`` are
    counted in ``result.ignored``; the true-positive errors at ``tp_distance`` metres unless it is None.
    Raises InputError when no evaluated class has ground truth."""
    gt_labels = _labels(gt.class_name, config.classes)
    pred_labels = _labels(predictions.class_name, config.classes)
    pred_groups = prediction_viewpoints(gt, predictions)
    g, p = gt_labels >= 0, pred_labels >= 0
    classes = evaluate_detections(
        predictions.boxes[p], predictions.score[p], pred_labels[p], pred_groups[p],
        gt.boxes[g], gt_labels[g], gt.box_viewpoint[g], config.classes, config.iou_thresholds,
    )  # fmt: skip
    if not any(c.evaluated for c in classes):
        raise InputError(f"split '{gt.split}' has no ground-truth boxes of the evaluated classes")
    errors = {}
    if tp_distance is not None:
        if not tp_distance > 0:
            raise InputError(f"tp distance: expected a number > 0 (metres), got {tp_distance}")
        per_class = tp_errors(
            predictions.boxes[p], predictions.score[p], pred_labels[p], pred_groups[p],
            gt.boxes[g], gt_labels[g], gt.box_viewpoint[g], config.classes, tp_distance,
        )  # fmt: skip
        errors = {"distance": float(tp_distance), "per_class": per_class}
    inputs = {"ground_truth": gt.record, "predictions": predictions.record, "m3d2_version": __version__}
    ignored = {
        "ground_truth": _ignored(gt.class_name, gt_labels),
        "predictions": _ignored(predictions.class_name, pred_labels),
    }
    return EvalResult(config, gt.split, classes, inputs, dict(predictions.dropped), ignored, errors)


def evaluate(
    gt_root: str | os.PathLike,
    split: str,
    predictions: str | os.PathLike | Predictions,
    config: EvalConfig | None = None,
    drop_invalid: bool = False,
    tp_distance: float | None = TP_DISTANCE,
) -> EvalResult:
    """Evaluate a prediction file (or validated :class:`Predictions`) against ``split`` of the build at
    ``gt_root`` with ``config`` (default: the shipped ``m3d2_indoor_v1``)."""
    config = config or load_config()
    gt = load_ground_truth(gt_root, split)
    if not isinstance(predictions, Predictions):
        predictions = load_predictions(predictions, gt, drop_invalid=drop_invalid)
    return evaluate_loaded(gt, predictions, config, tp_distance)


def _dumps(data: dict) -> str:
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def write_results(result: EvalResult, out_dir: str | os.PathLike, plots: bool = True) -> list[Path]:
    """Write ``metrics_summary.json``, ``metrics_details.json`` and the PR-curve PNGs into ``out_dir``
    (atomically, deterministic bytes). Returns the written paths."""
    out_dir = Path(out_dir)
    paths = [out_dir / SUMMARY_FILE, out_dir / DETAILS_FILE]
    write_text_atomic(paths[0], _dumps(result.summary()))
    write_text_atomic(paths[1], _dumps(result.serialize()))
    if plots:
        paths += plot_pr_curves(result, out_dir)
    return paths
