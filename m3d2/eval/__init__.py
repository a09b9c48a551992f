"""Oriented 3D detection evaluation (``m3d2 eval``): AP/AR at 3D IoU thresholds with mmdetection3d indoor
semantics, over a build split. See ``m3d2/eval/README.md``.

Modules: ``iou`` (rotated 3D IoU), ``algo`` (matching, AP), ``config`` (the versioned eval config),
``data_classes`` (results), ``ground_truth`` and ``predictions`` (reading and validating the inputs),
``checksums``, ``render`` (table, PR curves), ``evaluate`` (orchestration), ``perturb`` (jittered
predictions), ``reference`` (brute force), ``cli``.
"""

from m3d2.eval.config import EvalConfig, load_config
from m3d2.eval.data_classes import EvalResult
from m3d2.eval.evaluate import evaluate, evaluate_loaded, write_results
from m3d2.eval.iou import bev_iou, box_iou_3d

__all__ = [
    "EvalConfig",
    "EvalResult",
    "bev_iou",
    "box_iou_3d",
    "evaluate",
    "evaluate_loaded",
    "load_config",
    "write_results",
]
