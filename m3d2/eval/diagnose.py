"""Which part of the boxes costs the AP: score the predictions again with one part corrected by an oracle.

A TIDE-style decomposition for 3D boxes. Each prediction is paired with the nearest ground-truth box of its class
and viewpoint by ground-plane centre distance, within ``radius`` metres (default: the TP distance, 0.5 m).
Fixing a part replaces that part of every paired prediction by its ground truth's, and the fixed predictions are
scored as usual; scores, classes and unpaired predictions stay as they were. The parts (canonical boxes: the long
side along the yaw, so the fixed box stays canonical):

- ``centre``: cx, cy (ground plane)
- ``height``: cz
- ``extents``: dx, dy, dz
- ``yaw``

A part whose fix raises the AP most is what the regression gets wrong most; what is still missing with all four
fixed is the ranking, the classes and the objects no prediction comes near (``paired_gt`` says how many).

Python use (what ``m3d2 eval --diagnose`` does)::

    from m3d2.eval.diagnose import diagnose
    rows = diagnose(gt, predictions, config)      # as predicted, each part alone, all four
    rows[1]["fixed"], rows[1]["summary"]["mAP@0.25"]
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict

import numpy as np
from scipy.spatial.distance import cdist

from m3d2.errors import InputError
from m3d2.eval.config import EvalConfig
from m3d2.eval.evaluate import TP_DISTANCE, evaluate_loaded, prediction_viewpoints
from m3d2.eval.ground_truth import GroundTruth
from m3d2.eval.predictions import Predictions
from m3d2.geometry import canonical_boxes

PART_COLUMNS = {"centre": (0, 1), "height": (2,), "extents": (3, 4, 5), "yaw": (6,)}
PARTS = tuple(PART_COLUMNS)


def pair_nearest(gt: GroundTruth, predictions: Predictions, radius: float = TP_DISTANCE) -> np.ndarray:
    """(N,) index into ``gt.boxes`` of each prediction's nearest ground truth of its class and viewpoint within
    ``radius`` metres (ground-plane centre distance; the first of equals), or -1."""
    if not radius > 0:
        raise InputError(f"oracle radius: expected a number > 0 (metres), got {radius}")
    groups = prediction_viewpoints(gt, predictions)
    members: dict[tuple[int, str], list[int]] = defaultdict(list)
    for i, key in enumerate(zip(gt.box_viewpoint.tolist(), gt.class_name.tolist())):
        members[key].append(i)
    asked: dict[tuple[int, str], list[int]] = defaultdict(list)
    for i, key in enumerate(zip(groups.tolist(), predictions.class_name.tolist())):
        asked[key].append(i)
    pairs = np.full(len(predictions), -1, np.int64)
    for key, rows in asked.items():
        if key not in members:
            continue
        candidates = np.asarray(members[key])
        d = cdist(predictions.boxes[rows, :2], gt.boxes[candidates, :2])
        nearest = d.argmin(1)
        close = d[np.arange(len(rows)), nearest] <= radius
        pairs[np.asarray(rows)[close]] = candidates[nearest[close]]
    return pairs


def fix_parts(predictions: Predictions, gt: GroundTruth, pairs: np.ndarray, parts) -> Predictions:
    """``predictions`` with ``parts`` (names of :data:`PARTS`) of every paired row replaced by its ground truth's."""
    unknown = [p for p in parts if p not in PART_COLUMNS]
    if unknown:
        raise InputError(f"oracle part '{unknown[0]}': expected one of {', '.join(PARTS)}")
    columns = sorted({c for p in parts for c in PART_COLUMNS[p]})
    boxes = predictions.boxes.copy()
    hit = np.flatnonzero(pairs >= 0)
    boxes[np.ix_(hit, columns)] = gt.boxes[pairs[hit]][:, columns]
    record = {**predictions.record, "oracle": {"parts": list(parts)}}
    return dataclasses.replace(predictions, boxes=canonical_boxes(boxes), record=record)


def diagnose(
    gt: GroundTruth, predictions: Predictions, config: EvalConfig, radius: float = TP_DISTANCE, combos=None
) -> list[dict]:
    """Score ``predictions`` as given and with each part of ``combos`` fixed (default: each part alone, then all
    four). Each row: ``fixed`` (part names), ``summary`` (mAP / mAR per threshold, fractions), ``paired``,
    ``paired_gt`` (predictions paired, ground-truth boxes paired to at least one), ``radius``."""
    pairs = pair_nearest(gt, predictions, radius)
    combos = combos if combos is not None else [(p,) for p in PARTS] + [PARTS]
    rows = []
    for parts in [(), *combos]:
        fixed = fix_parts(predictions, gt, pairs, parts) if parts else predictions
        result = evaluate_loaded(gt, fixed, config, tp_distance=None).summary()
        summary = {k: v for k, v in result.items() if k.startswith(("mAP@", "mAR@"))}
        rows.append({
            "fixed": list(parts), "summary": summary, "paired": int((pairs >= 0).sum()),
            "paired_gt": int(len(np.unique(pairs[pairs >= 0]))), "radius": float(radius),
        })  # fmt: skip
    return rows


def format_diagnosis(rows: list[dict], n_predictions: int, n_gt: int) -> str:
    """The rows of :func:`diagnose` as a terminal table in percent."""
    metrics = list(rows[0]["summary"])
    first = rows[0]
    names = [" + ".join(r["fixed"]) or "as predicted" for r in rows]
    width = max(len("fixed by the oracle"), *map(len, names))
    out = [
        f"oracle fixes: {first['paired']} of {n_predictions} predictions within {first['radius']:g} m of a ground "
        f"truth of their class and viewpoint; {first['paired_gt']} of {n_gt} ground-truth boxes paired (values in %)",
        "fixed by the oracle".ljust(width) + "".join(m.rjust(10) for m in metrics),
    ]
    out.append("-" * len(out[-1]))
    for name, r in zip(names, rows):
        out.append(name.ljust(width) + "".join(f"{100 * r['summary'][m]:10.2f}" for m in metrics))
    return "\n".join(out)
