#!/usr/bin/env python3
"""Write perturbed ground-truth boxes of a build split as predictions for ``m3d2 eval`` (see m3d2.eval.perturb).

    tools/jitter_predictions.py --gt SHARDS --split val_unseen --out preds.parquet \\
        --center-sigma 0.1 --size-sigma 0.1 --yaw-sigma 0.1 --drop 0.1 --false-positives 0.2 --seed 0
"""

from __future__ import annotations

try:
    import m3d2  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("m3d2")

import argparse  # noqa: E402
import sys  # noqa: E402

from m3d2.errors import FormatError, InputError  # noqa: E402
from m3d2.eval.ground_truth import load_ground_truth  # noqa: E402
from m3d2.eval.perturb import jitter_predictions  # noqa: E402
from m3d2.eval.predictions import write_predictions  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gt", required=True, metavar="SHARDS", help="build folder")
    parser.add_argument("--split", required=True)
    parser.add_argument("--out", required=True, help="output .parquet or .jsonl")
    parser.add_argument("--center-sigma", type=float, default=0.1, help="centre noise per axis, metres")
    parser.add_argument("--size-sigma", type=float, default=0.1, help="log-size noise per extent")
    parser.add_argument("--yaw-sigma", type=float, default=0.1, help="yaw noise, radians")
    parser.add_argument("--drop", type=float, default=0.0, help="fraction of ground-truth boxes left out")
    parser.add_argument("--false-positives", type=float, default=0.0, help="false positives per ground-truth box")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        gt = load_ground_truth(args.gt, args.split)
        table = jitter_predictions(
            gt, args.center_sigma, args.size_sigma, args.yaw_sigma, args.drop, args.false_positives, args.seed
        )
        write_predictions(table, args.out)
    except (FormatError, InputError) as e:
        print(f"jitter_predictions: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {table.num_rows} predictions ({len(gt.boxes)} ground-truth boxes) to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
