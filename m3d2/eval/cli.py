"""``m3d2 eval``: score 3D detections against a build split (AP/AR at IoU 0.25 and 0.50)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from m3d2.eval.config import DEFAULT_CONFIG, load_config
from m3d2.eval.diagnose import PARTS, diagnose, fix_parts, format_diagnosis, pair_nearest
from m3d2.eval.evaluate import TP_DISTANCE, evaluate_loaded, write_results
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.predictions import PREDICTION_COLUMNS, load_predictions, oracle_predictions
from m3d2.eval.render import format_table
from m3d2.io.atomic import write_text_atomic

DIAGNOSIS_FILE = "diagnosis.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gt", required=True, metavar="SHARDS", help="build folder (viewpoints/ and boxes/ datasets)")
    parser.add_argument("--split", required=True, help="split to evaluate, e.g. val_unseen")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--pred",
        metavar="PRED",
        help=f"predictions: .parquet, Parquet dataset folder or .jsonl with columns {', '.join(PREDICTION_COLUMNS)}",
    )
    source.add_argument("--oracle", action="store_true", help="use the split's ground truth as predictions (score 1)")
    parser.add_argument("--iou", type=float, nargs="+", metavar="T", help="IoU thresholds (override the config)")
    parser.add_argument("--config", default=DEFAULT_CONFIG, help="shipped config name or a JSON file")
    parser.add_argument("--out", metavar="DIR", help="write metrics_summary.json, metrics_details.json and PR curves")
    parser.add_argument("--no-plots", action="store_true", help="skip the PR-curve PNGs")
    parser.add_argument(
        "--tp-distance", type=float, default=TP_DISTANCE, metavar="M",
        help=f"centre distance (m) of a true positive for the nuScenes-style TP errors (default {TP_DISTANCE})",
    )  # fmt: skip
    oracle = parser.add_mutually_exclusive_group()
    oracle.add_argument(
        "--diagnose", action="store_true",
        help="also score with each box part (centre, height, extents, yaw) and all four taken from the nearest ground "
        "truth of the prediction's class and viewpoint: which part costs the AP (diagnosis.json with --out)",
    )  # fmt: skip
    oracle.add_argument(
        "--fix", nargs="+", choices=PARTS, metavar="PART",
        help=f"score the predictions with these parts ({', '.join(PARTS)}) taken from the nearest ground truth",
    )  # fmt: skip
    parser.add_argument(
        "--fix-radius", type=float, default=TP_DISTANCE, metavar="M",
        help=f"--diagnose / --fix: pairing distance (m, ground-plane centres; default {TP_DISTANCE})",
    )  # fmt: skip
    parser.add_argument(
        "--drop-invalid", action="store_true", help="drop invalid prediction rows (counted by reason), do not fail"
    )


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.iou:
        config = config.with_thresholds(args.iou)
    gt = load_ground_truth(args.gt, args.split)
    preds = oracle_predictions(gt) if args.oracle else load_predictions(args.pred, gt, drop_invalid=args.drop_invalid)
    if args.fix:
        preds = fix_parts(preds, gt, pair_nearest(gt, preds, args.fix_radius), args.fix)
        print(f"scored with {', '.join(args.fix)} taken from the nearest ground truth within {args.fix_radius:g} m")
    result = evaluate_loaded(gt, preds, config, args.tp_distance)
    print(format_table(result))
    rows = diagnose(gt, preds, config, args.fix_radius) if args.diagnose else None
    if rows:
        print(format_diagnosis(rows, len(preds), len(gt.boxes)))
    if args.out:
        for path in write_results(result, args.out, plots=not args.no_plots):
            print(f"wrote {path}")
        if rows:
            path = Path(args.out) / DIAGNOSIS_FILE
            write_text_atomic(path, json.dumps({"split": gt.split, "rows": rows}, indent=2, allow_nan=False) + "\n")
            print(f"wrote {path}")
    return 0
