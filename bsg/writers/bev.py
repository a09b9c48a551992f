"""``bsg extract-bev``: run a trained detector's BEV encoder over every viewpoint and write the feature store.

    bsg extract-bev --ckpt RUN/best.pt --shards DIR -o bev_store/ [--float16] [--split S]

The store layout, its reader :class:`bsg.features.bev.BevStore` and the size per viewpoint are documented in
:mod:`bsg.features.bev`.
"""

from __future__ import annotations

import argparse

import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from bsg.det.checkpoint import load_model
from bsg.det.config import to_dict
from bsg.det.data import SCANS_HELP, build_dataset, collate, open_reader
from bsg.det.predict import to_device
from bsg.features.bev import write_bev_store
from bsg.runtime.distributed import resolve_device
from bsg.runtime.run import bar_interval, git_revision, provenance_path
from bsg.runtime.worker_errors import loader_batches
from bsg.writers.arguments import add_writer_arguments
from m3d2.errors import InputError


@torch.no_grad()
def bev_batches(model, loader, device, progress: bool = True):
    """Yield (b, Q, D) float32 numpy BEV features, batch by batch, in the loader's order."""
    model.eval()
    for batch in tqdm(loader_batches(loader), desc="extract-bev", total=len(loader), disable=not progress,
                      leave=False, mininterval=bar_interval()):
        b = to_device(batch, device)
        yield model.encode_bev(b["K"], b["cam2ego"], images=b["images"]).float().cpu().numpy()


def extract(
    model,
    cfg,
    reader,
    keys,
    out,
    *,
    float16: bool,
    batch_size: int,
    workers: int,
    device,
    ckpt: str,
    progress: bool = True,
) -> None:
    ds = build_dataset(cfg, reader, keys, filter_to_range=False)
    loader = DataLoader(ds, batch_size, shuffle=False, num_workers=workers, collate_fn=collate)
    m = cfg.model
    meta = {
        "checkpoint": str(ckpt),
        "config": to_dict(cfg),
        "git": git_revision(),
        "grid": {"bev_h": m.bev_h, "bev_w": m.bev_w, "x_range": list(m.x_range), "y_range": list(m.y_range)},
    }
    centres = model.encoder.cell_centres.cpu().numpy()
    write_bev_store(
        out, keys, bev_batches(model, loader, device, progress), centres, "float16" if float16 else "float32", meta
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", required=True, help="checkpoint written by 'bsg train-det'")
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", metavar="DIR", help=SCANS_HELP)
    add_writer_arguments(parser, "viewpoints per forward pass (default 4)", "data-loading worker processes")


def run(args: argparse.Namespace) -> int:
    device = resolve_device(args.device)
    model, cfg = load_model(args.ckpt, device)
    reader = open_reader(args.shards, args.scans)
    keys = reader.keys(split=args.split)
    if not keys:
        raise InputError(f"--shards {args.shards}: no viewpoints" + (f" in split {args.split}" if args.split else ""))
    extract(
        model,
        cfg,
        reader,
        keys,
        args.out,
        float16=args.float16,
        batch_size=args.batch_size,
        workers=args.workers,
        device=device,
        ckpt=provenance_path(args.ckpt, args.out),
        progress=not args.no_progress,
    )
    q, d = model.encoder.cell_centres.shape[0], cfg.model.embed_dim
    per = q * d * (2 if args.float16 else 4)
    print(f"wrote BEV features of {len(keys)} viewpoints ({q} x {d}, {per} B each) to {args.out}")
    return 0
