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
from pathlib import Path

from bsg.nav.data import DATASETS
from bsg.navigator.pretrain_config import PretrainConfig
from bsg.navigator.stores import add_store_arguments, open_stores, store_paths
from bsg.runtime.commands import add_run_arguments, finish_training
from bsg.runtime.config import run_config
from bsg.runtime.distributed import resolve_device
from bsg.runtime.migrations import NAVIGATOR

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
    add_run_arguments(parser, "pretrain_demo, pretrain_paper", "pretrain.tasks=[mlm,sap]")


def run(args: argparse.Namespace) -> int:
    from bsg.navigator.pretrain import pretrain

    cfg = run_config(
        PretrainConfig, args.config, args.set, args.out, args.resume, "pretrain", "pretrain_demo / pretrain_paper",
        schema=NAVIGATOR,
    )
    resolve_device(cfg.train.device, "train.device")  # before the stores are opened
    stores = open_stores(args.bev, args.pano, args.objects)
    paths = store_paths(args)
    return finish_training(
        "pretrain",
        args.out,
        lambda: pretrain(cfg, args.data, args.dataset, stores, args.out, resume=args.resume,
                         progress=not args.no_progress, store_paths=paths),
        curves=CURVES,
        after=f"finetune: bsg train-nav ... --init {Path(args.out) / 'last.pt'}",
    )
