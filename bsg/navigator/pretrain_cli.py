"""``bsg pretrain``: pretrain the BSG navigator (MLM, MRC, SAP-PM, OG) on ground-truth trajectories.

bsg pretrain --dataset r2r --data WORLD --bev BEV_STORE --pano PANO_STORE --objects OBJ_STORE \
    --config pretrain_demo --out RUN
bsg pretrain ... --resume                          (continue RUN exactly)
bsg train-nav --dataset r2r ... --config nav_demo --init RUN/last.pt --out FINETUNE
                                                   (finetune from it: same model and policy sections)
torchrun --nproc_per_node 2 -m bsg pretrain ...    (DDP, as bsg train-nav)

``--objects`` gives MRC its labels (every dataset) and REVERIE its object tokens and OG targets; without it the
run has no MRC (and no OG) and says so. See :mod:`bsg.navigator.pretrain` for the tasks and their targets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bsg.nav.data import DATASETS
from bsg.navigator.pretrain_config import PretrainConfig
from bsg.navigator.stores import add_store_arguments, open_stores, store_paths
from bsg.runtime.config import run_config
from bsg.runtime.curve import plot_learning_curve
from bsg.runtime.distributed import resolve_device
from bsg.runtime.trainer import NonFiniteLoss

CURVES = (
    ("acc_mlm", "-", "tab:blue"),
    ("acc_mrc", "-", "tab:green"),
    ("acc_sap", "-", "tab:orange"),
    ("acc_og", "-", "tab:red"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", required=True, choices=sorted(DATASETS), help="the instructions to pretrain on")
    parser.add_argument("--data", required=True, help="folder holding connectivity/ and tasks/ (m3d2 synth --out)")
    add_store_arguments(parser)
    parser.add_argument("--config", help="YAML config, or the name of a shipped one (pretrain_demo, pretrain_paper)")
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
        help="override a config field, type-checked (repeatable), e.g. --set pretrain.tasks=[mlm,sap]",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from bsg.navigator.pretrain import pretrain

    cfg = run_config(
        PretrainConfig, args.config, args.set, args.out, args.resume, "pretrain", "pretrain_demo / pretrain_paper"
    )
    resolve_device(cfg.train.device, "train.device")  # before the stores are opened
    stores = open_stores(args.bev, args.pano, args.objects)
    paths = store_paths(args)
    try:
        summary = pretrain(
            cfg,
            args.data,
            args.dataset,
            stores,
            args.out,
            resume=args.resume,
            progress=not args.no_progress,
            store_paths=paths,
        )
    except NonFiniteLoss as e:
        print(f"bsg pretrain: {e}", file=sys.stderr)
        return 1
    if summary["is_main"]:
        png = Path(args.out) / "learning_curve.png"
        plot_learning_curve(Path(args.out) / "log.jsonl", png, curves=CURVES)
        print(f"learning curve: {png}\nfinetune: bsg train-nav ... --init {Path(args.out) / 'last.pt'}")
    return 0
