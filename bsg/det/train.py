"""``bsg train-det``: train the BEV detector on Matterport3D^2 shards (``torchrun`` for several processes).

bsg train-det --shards DIR --config det_demo --out RUN [--resume] [--set model.num_z=8 ...]
torchrun --nproc_per_node 2 -m bsg train-det --shards DIR --config det_demo --out RUN
"""

from __future__ import annotations

import argparse

from bsg.det.config import DetConfig
from bsg.det.data import SCANS_HELP, open_reader
from bsg.det.engine import train
from bsg.det.validation import m3d2_evaluator
from bsg.runtime.commands import add_run_arguments, finish_training
from bsg.runtime.config import run_config
from bsg.runtime.distributed import resolve_device
from bsg.runtime.migrations import DETECTOR
from bsg.runtime.run import removed_on_failure


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", metavar="DIR", help=SCANS_HELP)
    add_run_arguments(parser, "det_demo, det_paper", "model.num_z=8")


def resolve(args: argparse.Namespace):
    """The run's config: --config with --set, or, with --resume and no --config, the one in last.pt."""
    return run_config(DetConfig, args.config, args.set, args.out, args.resume, "det", "det_demo / det_paper",
                      schema=DETECTOR)


def run(args: argparse.Namespace) -> int:
    cfg = resolve(args)
    resolve_device(cfg.train.device, "train.device")  # before the data is opened
    reader = open_reader(args.shards, args.scans)
    evaluator = m3d2_evaluator(args.shards, cfg.data.val_split)

    def run_training() -> dict:
        with removed_on_failure(args.out):  # no stub run folder left by a run that fails before its checkpoint
            return train(cfg, reader, args.out, resume=args.resume, evaluator=evaluator, progress=not args.no_progress)

    return finish_training("train-det", args.out, run_training)
