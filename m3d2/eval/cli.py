"""``m3d2 eval``: score 3D detections against a build split (AP/AR at IoU 0.25 and 0.50)."""

from __future__ import annotations

import argparse

from m3d2.eval.config import DEFAULT_CONFIG, load_config
from m3d2.eval.evaluate import TP_DISTANCE, evaluate_loaded, write_results
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.predictions import PREDICTION_COLUMNS, load_predictions, oracle_predictions
from m3d2.eval.render import format_table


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
    parser.add_argument(
        "--drop-invalid", action="store_true", help="drop invalid prediction rows (counted by reason), do not fail"
    )


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.iou:
        config = config.with_thresholds(args.iou)
    gt = load_ground_truth(args.gt, args.split)
    preds = oracle_predictions(gt) if args.oracle else load_predictions(args.pred, gt, drop_invalid=args.drop_invalid)
    result = evaluate_loaded(gt, preds, config, args.tp_distance)
    print(format_table(result))
    if args.out:
        for path in write_results(result, args.out, plots=not args.no_plots):
            print(f"wrote {path}")
    return 0
