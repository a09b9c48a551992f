#!/usr/bin/env python
"""Benchmark ``m3d2 eval`` and run a perturbation sweep on a generated scene.

Speed: 100k predictions against 20k ground-truth boxes over 2000 viewpoints (17 classes, indoor-like sizes).
The vectorised evaluation (:func:`m3d2.eval.algo.evaluate_detections`) is timed against the brute-force
reference (:mod:`m3d2.eval.reference`: shapely + Python loops, mmdet3d's algorithm). The reference runs on a
subsample of viewpoints and is scaled by the ratio of candidate pairs (its cost is one shapely IoU per
same-viewpoint same-class pair); both are checked to agree on that subsample. Also timed: the whole
pipeline from files (load + validate + score) and writing the results (JSON + PNGs). Peak memory of the
vectorised call via tracemalloc, and the process's peak RSS.

Sweep: ``m3d2.eval.perturb.jitter_predictions`` with centre/size/yaw sigma = s, mAP/mAR at 0.25 and 0.50.

    .venv/bin/python bench/bench_eval.py [--viewpoints 2000] [--reference-fraction 0.1] [--no-sweep]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds

from m3d2.annotations import class_names
from m3d2.eval.algo import evaluate_detections, same_group_pairs
from m3d2.eval.config import load_config
from m3d2.eval.evaluate import evaluate, evaluate_loaded, write_results
from m3d2.eval.ground_truth import GroundTruth
from m3d2.eval.perturb import jitter_predictions
from m3d2.eval.predictions import predictions_from_table, write_predictions
from m3d2.eval.reference import evaluate_class_reference

# Typical full extents (dx >= dy, dz) in metres and relative frequency: an indoor-like mix, thin doors and
# pictures included (they are the hard cases for IoU).
TYPICAL = {
    "chair": ((0.55, 0.5, 0.9), 10), "door": ((0.95, 0.12, 2.05), 6), "table": ((1.2, 0.75, 0.75), 5),
    "picture": ((0.7, 0.06, 0.55), 6), "cabinet": ((1.0, 0.5, 0.9), 5), "cushion": ((0.45, 0.4, 0.15), 6),
    "window": ((1.1, 0.15, 1.2), 4), "sofa": ((2.0, 0.9, 0.85), 3), "bed": ((2.0, 1.6, 0.6), 2),
    "chest_of_drawers": ((1.0, 0.5, 0.9), 2), "plant": ((0.5, 0.45, 0.9), 3), "sink": ((0.6, 0.45, 0.25), 2),
    "toilet": ((0.7, 0.45, 0.75), 1), "tv_monitor": ((1.0, 0.1, 0.6), 2), "lighting": ((0.4, 0.35, 0.4), 6),
    "shelving": ((1.0, 0.4, 1.8), 3), "appliances": ((0.7, 0.65, 0.9), 2),
}  # fmt: skip


def make_ground_truth(rng: np.random.Generator, n_viewpoints: int, per_viewpoint: int) -> GroundTruth:
    names = list(class_names())
    freq = np.array([TYPICAL[n][1] for n in names], float)
    labels = rng.choice(len(names), n_viewpoints * per_viewpoint, p=freq / freq.sum())
    size = np.array([TYPICAL[n][0] for n in names])[labels] * np.exp(rng.normal(0, 0.25, (len(labels), 3)))
    centre = np.c_[rng.uniform(-5, 5, (len(labels), 2)), -1.5 + size[:, 2] / 2]  # on the floor, camera at 0
    boxes = np.c_[centre, size, rng.uniform(-np.pi / 2, np.pi / 2, len(labels))]
    scans = np.array([f"scan{i // 40:07d}" for i in range(n_viewpoints)], dtype=object)
    vps = np.array([f"vp{i:05d}" for i in range(n_viewpoints)], dtype=object)
    box_vp = np.repeat(np.arange(n_viewpoints), per_viewpoint)
    return GroundTruth("val_unseen", scans, vps, box_vp, np.array(names, dtype=object)[labels], boxes, {})


def arrays(gt: GroundTruth, table: pa.Table):
    """The arrays evaluate_detections takes, for the default config's classes."""
    classes = load_config().classes
    lookup = {c: i for i, c in enumerate(classes)}
    vp_index = gt.viewpoint_index
    keys = zip(table["scan"].to_pylist(), table["viewpoint"].to_pylist())
    pred = dict(
        pred_boxes=np.stack([table[c].to_numpy() for c in ("cx", "cy", "cz", "dx", "dy", "dz", "yaw")], 1),
        pred_scores=table["score"].to_numpy(),
        pred_labels=np.array([lookup[c] for c in table["class_name"].to_pylist()]),
        pred_groups=np.array([vp_index[k] for k in keys]),
    )
    gtd = dict(gt_boxes=gt.boxes, gt_labels=np.array([lookup[c] for c in gt.class_name]), gt_groups=gt.box_viewpoint)
    return pred, gtd, classes


def write_build(gt: GroundTruth, root: Path) -> None:
    vp = pa.table({"scan": gt.scans.tolist(), "viewpoint": gt.viewpoints.tolist(), "split": [gt.split] * len(gt.scans)})
    ds.write_dataset(vp, root / "viewpoints", format="parquet", partitioning=["split"], partitioning_flavor="hive")
    cols = {"scan": gt.scans[gt.box_viewpoint].tolist(), "viewpoint": gt.viewpoints[gt.box_viewpoint].tolist(),
            "class_name": gt.class_name.tolist()}  # fmt: skip
    cols |= {c: gt.boxes[:, i] for i, c in enumerate(("cx", "cy", "cz", "dx", "dy", "dz", "yaw"))}
    cols["split"] = [gt.split] * len(gt.boxes)
    ds.write_dataset(
        pa.table(cols), root / "boxes", format="parquet", partitioning=["split"], partitioning_flavor="hive"
    )


def best_of(fn, repeats: int = 3) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def bench_speed(args) -> None:
    rng = np.random.default_rng(0)
    gt = make_ground_truth(rng, args.viewpoints, 10)
    n_pred = 5 * len(gt.boxes)
    # 2 jittered detections per GT box (one a duplicate) + false positives up to 5 per GT box
    a = jitter_predictions(gt, 0.1, 0.1, 0.1, drop=0.0, false_positives=3.0, seed=1)
    b = jitter_predictions(gt, 0.15, 0.15, 0.15, drop=0.0, false_positives=0.0, seed=2)
    table = pa.concat_tables([a, b])
    assert table.num_rows == n_pred
    pred, gtd, classes = arrays(gt, table)
    thresholds = (0.25, 0.5)
    print(f"scene: {len(gt.viewpoints)} viewpoints, {len(gt.boxes)} GT boxes, {table.num_rows} predictions, 17 classes")

    t_vec, result = best_of(lambda: evaluate_detections(**pred, **gtd, class_names=classes, thresholds=thresholds))
    tracemalloc.start()
    evaluate_detections(**pred, **gtd, class_names=classes, thresholds=thresholds)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    key_p = pred["pred_groups"] * len(classes) + pred["pred_labels"]
    key_g = gtd["gt_groups"] * len(classes) + gtd["gt_labels"]
    n_pairs = len(same_group_pairs(key_p, key_g)[0])
    print(f"vectorised evaluate_detections: {t_vec:.3f} s (best of 3), {n_pairs} same-class pairs, "
          f"peak traced memory {peak / 2**20:.1f} MiB")  # fmt: skip

    # Reference on a subsample of viewpoints, scaled by the pair count.
    n_sub = max(1, int(round(args.reference_fraction * len(gt.viewpoints))))
    sub_p, sub_g = pred["pred_groups"] < n_sub, gtd["gt_groups"] < n_sub
    sub_pairs = len(same_group_pairs(key_p[sub_p], key_g[sub_g])[0])
    t0 = time.perf_counter()
    ref = {}
    for label, name in enumerate(classes):
        mp, mg = sub_p & (pred["pred_labels"] == label), sub_g & (gtd["gt_labels"] == label)
        preds = list(zip(pred["pred_groups"][mp].tolist(), pred["pred_scores"][mp].tolist(), pred["pred_boxes"][mp]))
        ref[name] = evaluate_class_reference(preds, list(zip(gtd["gt_groups"][mg].tolist(), gtd["gt_boxes"][mg])),
                                             thresholds)  # fmt: skip
    t_ref_sub = time.perf_counter() - t0
    t_ref = t_ref_sub * n_pairs / max(sub_pairs, 1)
    sub = evaluate_detections(
        pred["pred_boxes"][sub_p], pred["pred_scores"][sub_p], pred["pred_labels"][sub_p], pred["pred_groups"][sub_p],
        gtd["gt_boxes"][sub_g], gtd["gt_labels"][sub_g], gtd["gt_groups"][sub_g], classes, thresholds,
    )  # fmt: skip
    worst = max(
        (abs(m.ap - ap) if m.ap is not None else 0.0)
        for c in sub for m, (ap, _) in zip(c.by_threshold, ref[c.name])
    )  # fmt: skip
    print(f"reference (shapely + loops) on {n_sub} viewpoints ({sub_pairs} pairs): {t_ref_sub:.2f} s; "
          f"scaled to all {n_pairs} pairs: {t_ref:.1f} s (subsample, then linear in pairs)")  # fmt: skip
    print(f"agreement on the subsample: max |AP - AP_ref| = {worst:.2e}")
    print(f"SPEED-UP vectorised vs reference: {t_ref / t_vec:.0f}x")
    mean = np.mean([c.at(0.5).ap for c in result if c.evaluated])
    print(f"(scene mAP@0.50 = {mean:.4f})")

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_build(gt, root / "build")
        write_predictions(table, root / "preds.parquet")
        t_full, full = best_of(lambda: evaluate(root / "build", "val_unseen", root / "preds.parquet"), repeats=2)
        t_write, _ = best_of(lambda: write_results(full, root / "out"), repeats=1)
        size = (root / "out" / "metrics_details.json").stat().st_size
    print(f"full pipeline from files (load + validate + checksums + score): {t_full:.2f} s; "
          f"write results (2 JSON + 2 PNG): {t_write:.2f} s (details JSON {size / 2**20:.1f} MiB)")
    print(f"peak RSS of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


def sweep() -> None:
    gt = make_ground_truth(np.random.default_rng(7), 500, 10)
    config = load_config()
    print(f"\nperturbation sweep: {len(gt.boxes)} GT boxes over {len(gt.viewpoints)} viewpoints, seed 0, "
          "sigma = centre (m) = log-size = yaw (rad)")  # fmt: skip
    print("| sigma | drop | FP/GT | mAP@0.25 | mAR@0.25 | mAP@0.50 | mAR@0.50 |")
    print("|---|---|---|---|---|---|---|")
    for drop, fp in ((0.0, 0.0), (0.1, 0.2)):
        for sigma in (0.0, 0.02, 0.05, 0.1, 0.2, 0.3):
            table = jitter_predictions(gt, sigma, sigma, sigma, drop=drop, false_positives=fp, seed=0)
            s = evaluate_loaded(gt, predictions_from_table(table, gt), config).summary()
            print(f"| {sigma:.2f} | {drop:.1f} | {fp:.1f} | {100 * s['mAP@0.25']:.2f} | {100 * s['mAR@0.25']:.2f} "
                  f"| {100 * s['mAP@0.50']:.2f} | {100 * s['mAR@0.50']:.2f} |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewpoints", type=int, default=2000, help="viewpoints (10 GT boxes, 50 predictions each)")
    parser.add_argument("--reference-fraction", type=float, default=0.1, help="share of viewpoints for the reference")
    parser.add_argument("--no-sweep", action="store_true")
    args = parser.parse_args()
    bench_speed(args)
    if not args.no_sweep:
        sweep()


if __name__ == "__main__":
    main()
