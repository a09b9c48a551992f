"""Validation scores from ``m3d2 eval`` (its Python API): a predictions table in, flat metrics out.

The split's ground truth is loaded once; every validation validates the in-memory table against it and
evaluates with the shipped config (AP/AR at IoU 0.25 and 0.50, mmdet3d indoor semantics). Metric names are
those of ``metrics_summary.json``: ``mAP@0.25``, ``mAR@0.25``, ``mAP@0.50``, ``mAR@0.50`` and, per class,
``AP@0.25/<class>`` etc.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import pyarrow as pa

from m3d2.errors import InputError
from m3d2.eval import evaluate_loaded, load_config
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.predictions import predictions_from_table


def m3d2_evaluator(shards_root: str | os.PathLike, split: str) -> Callable[[pa.Table], dict[str, float]] | None:
    """A function scoring a predictions table against ``split`` of the build, or None when the split has no
    viewpoints (the engine then chooses best.pt by validation loss, and says so). ``m3d2.eval`` ships with
    ``bsg``: an error importing it is a bug and is raised, never turned into loss-based selection."""
    try:
        gt = load_ground_truth(shards_root, split)
    except InputError:
        return None
    config = load_config()

    def score(table: pa.Table) -> dict[str, float]:
        summary = evaluate_loaded(
            gt, predictions_from_table(table, gt, source="validation predictions"), config
        ).summary()
        metrics = {k: float(v) for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        for name, per in summary["per_class"].items():
            metrics.update({f"{key}/{name}": float(v) for key, v in per.items() if key.startswith(("AP@", "AR@"))})
        return metrics

    return score
