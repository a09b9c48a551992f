"""``bsg train-det``: train the BEV detector on Matterport3D^2 shards (``torchrun`` for several processes).

bsg train-det --shards DIR --config det_demo --out RUN [--resume] [--set model.num_z=8 ...]
torchrun --nproc_per_node 2 -m bsg train-det --shards DIR --config det_demo --out RUN
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bsg.det.config import KEY_NEUTRAL, DetConfig
from bsg.det.data import SCANS_HELP, open_reader
from bsg.det.engine import NonFiniteLoss, train
from bsg.det.validation import m3d2_evaluator
from bsg.runtime.config import run_config
from bsg.runtime.curve import plot_learning_curve
from bsg.runtime.distributed import resolve_device
from bsg.runtime.run import removed_on_failure


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", metavar="DIR", help=SCANS_HELP)
    parser.add_argument("--config", help="YAML config, or the name of a shipped one (det_demo, det_paper)")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, logs, TensorBoard)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from last.pt, exactly; --set train.max_minutes=M gives it a longer budget, "
        "--set train.max_steps=N more steps (when optim.min_lr_ratio is 1, a constant rate after warm-up)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config field, type-checked (repeatable), e.g. --set model.num_z=8",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def resolve(args: argparse.Namespace):
    """The run's config: --config with --set, or, with --resume and no --config, the one in last.pt."""
    return run_config(DetConfig, args.config, args.set, args.out, args.resume, "det", "det_demo / det_paper",
                      former=KEY_NEUTRAL)


def run(args: argparse.Namespace) -> int:
    cfg = resolve(args)
    resolve_device(cfg.train.device, "train.device")  # before the data is opened
    reader = open_reader(args.shards, args.scans)
    evaluator = m3d2_evaluator(args.shards, cfg.data.val_split)
    try:
        with removed_on_failure(args.out):  # no stub run folder left by a run that fails before its checkpoint
            summary = train(cfg, reader, args.out, resume=args.resume, evaluator=evaluator,
                            progress=not args.no_progress)
    except NonFiniteLoss as e:
        print(f"bsg train-det: {e}", file=sys.stderr)
        return 1
    if summary["is_main"]:
        png = Path(args.out) / "learning_curve.png"
        plot_learning_curve(Path(args.out) / "log.jsonl", png)
        print(f"learning curve: {png}")
    return 0
