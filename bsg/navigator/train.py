"""``bsg train-nav``: finetune the BSG navigator on R2R / REVERIE / R4R from the feature stores.

bsg train-nav --dataset r2r --data WORLD --bev BEV_STORE --pano PANO_STORE --config nav_demo --out RUN
bsg train-nav ... --objects OBJECT_STORE          (REVERIE object grounding)
bsg train-nav ... --resume                         (continue RUN exactly)
bsg train-nav ... --init PRETRAINED.pt             (start from other weights, e.g. pretraining)
torchrun --nproc_per_node 2 -m bsg train-nav --dataset r2r ... --out RUN   (DDP: 2 processes; gloo on a CPU)

Under torchrun each process runs ``train.batch_size`` episodes per step (the global batch is that times the process
count: ``--set train.batch_size=B/N`` over N processes keeps a one-process batch of B), the gradients are averaged,
and only process 0 validates, logs and writes checkpoints. ``--resume`` continues exactly with the same process
count (with another count the sampler's shards and the RNG streams change). On a CPU give each process its own
cores: ``train.threads`` (nav_demo: 1) x processes <= cores.
"""

from __future__ import annotations

import argparse

from bsg.nav.data import DATASETS
from bsg.navigator.config import NavConfig
from bsg.navigator.engine import train
from bsg.navigator.stores import add_store_arguments, open_stores, store_paths
from bsg.runtime.commands import add_run_arguments, finish_training
from bsg.runtime.config import run_config
from bsg.runtime.curve import NAV_CURVES
from bsg.runtime.distributed import resolve_device
from bsg.runtime.migrations import NAVIGATOR


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", required=True, choices=sorted(DATASETS), help="the instructions to finetune on")
    parser.add_argument("--data", required=True, help="folder holding connectivity/ and tasks/ (m3d2 synth --out)")
    add_store_arguments(parser)
    add_run_arguments(parser, "nav_demo, nav_quick, nav_paper", "policy.branch=pano")
    parser.add_argument("--init", help="start from the weights of this checkpoint (e.g. 'bsg pretrain')")


def resolve(args: argparse.Namespace):
    """The run's config: --config with --set, or, with --resume and no --config, the one in last.pt."""
    return run_config(NavConfig, args.config, args.set, args.out, args.resume, "nav", "nav_demo / nav_paper",
                      schema=NAVIGATOR)


def run(args: argparse.Namespace) -> int:
    """``bsg train-nav``; several processes: ``torchrun --nproc_per_node N -m bsg train-nav ...`` (every process
    runs this; see the module docstring)."""
    cfg = resolve(args)
    resolve_device(cfg.train.device, "train.device")  # before the stores are opened
    stores = open_stores(args.bev, args.pano, args.objects)
    paths = store_paths(args)
    return finish_training(
        "train-nav",
        args.out,
        lambda: train(cfg, args.data, args.dataset, stores, args.out, resume=args.resume, init=args.init,
                      progress=not args.no_progress, store_paths=paths),
        curves=NAV_CURVES,
    )
