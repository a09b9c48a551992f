"""``bsg predict``: detections of a split in the predictions table that ``m3d2 eval`` reads.

Table (Parquet, :data:`m3d2.eval.predictions.PREDICTION_SCHEMA`): one row per detection, columns ``scan,
viewpoint, class_name`` (str), ``score`` (float64 in [0, 1]), ``cx, cy, cz, dx, dy, dz, yaw`` (float64; ego
frame, gravity centre, full extents, canonical ``dx >= dy``, ``yaw in [-pi/2, pi/2)``). Rows are ordered by
key, then by descending score.

``--tta-turns N [--tta-mirror]``: test-time augmentation (:mod:`bsg.det.tta`), N passes per viewpoint with the ego
frame turned by 360 / N degrees each (twice as many with the mirror), fused per class within ``--tta-radius``.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from bsg.det import tta as test_time
from bsg.det.baseline import prior_from_reader
from bsg.det.checkpoint import load_model
from bsg.det.data import SCANS_HELP, build_dataset, collate, open_reader
from bsg.det.postprocess import Detections, postprocess
from bsg.det.tta import TestTimeAugment, fuse, to_ego, transform_batch
from bsg.runtime.distributed import add_device_argument, resolve_device
from bsg.runtime.run import bar_interval
from bsg.runtime.worker_errors import loader_batches
from m3d2.annotations import SPLITS, class_names
from m3d2.errors import InputError
from m3d2.eval import predictions as m3d2_predictions
from m3d2.io.atomic import atomic_write
from m3d2.shards.schema import BOX_COLUMNS


def predictions_table(results: list[tuple[tuple[str, str], Detections]], min_score: float = 0.0) -> pa.Table:
    """Rows of every viewpoint's detections with ``score >= min_score``, built by
    :func:`m3d2.eval.predictions.predictions_table` (schema in the module docstring)."""
    names = np.asarray(class_names())
    scan: list[str] = []
    viewpoint: list[str] = []
    class_name: list[str] = []
    scores, boxes = [np.zeros(0)], [np.zeros((0, len(BOX_COLUMNS)))]
    for (s, vp), det in sorted(results, key=lambda r: r[0]):
        keep = det.scores >= min_score
        n = int(keep.sum())
        scan += [s] * n
        viewpoint += [vp] * n
        class_name += names[det.labels[keep]].tolist()
        scores.append(det.scores[keep])
        boxes.append(det.boxes[keep])
    return m3d2_predictions.predictions_table(
        scan, viewpoint, class_name, np.concatenate(scores), np.concatenate(boxes)
    )


def write_predictions(table: pa.Table, path: str | os.PathLike) -> None:
    """Write ``table`` atomically as Parquet (whatever the suffix of ``path``)."""
    with atomic_write(path, "wb") as f:
        pq.write_table(table, f)


def to_device(batch: dict, device: torch.device) -> dict:
    """Move the camera tensors and the targets of a collated batch to ``device``."""
    out = {k: batch[k].to(device, non_blocking=True) for k in ("images", "K", "cam2ego")}
    out["targets"] = [{k: v.to(device) for k, v in t.items()} for t in batch["targets"]]
    out["keys"] = batch["keys"]
    return out


@torch.no_grad()
def predict(
    model,
    loader,
    device: torch.device,
    topk: int,
    yaw_code: str,
    progress: bool = True,
    tta: TestTimeAugment | None = None,
) -> list:
    """[(key, Detections)] for every viewpoint of ``loader`` (model in eval mode; ``yaw_code`` the
    ``model.yaw_code`` of the checkpoint's config: no default, a wrong one gives wrong yaws); with an active
    ``tta``, every pass's ``topk`` detections fused into ``topk``."""
    model.eval()
    results = []
    for batch in tqdm(loader_batches(loader), desc="predict", total=len(loader), disable=not progress, leave=False,
                      mininterval=bar_interval()):
        b = to_device(batch, device)
        if tta is None or not tta.active:
            out = model(b["K"], b["cam2ego"], images=b["images"])
            results += list(zip(b["keys"], postprocess(out["logits"][-1], out["codes"][-1], topk, yaw_code)))
            continue
        passes = []
        for angle, mirror in tta.passes():
            images, K, cam2ego = transform_batch(b["images"], b["K"], b["cam2ego"], angle, mirror)
            out = model(K, cam2ego, images=images)
            dets = postprocess(out["logits"][-1], out["codes"][-1], topk, yaw_code)
            passes.append([to_ego(d, angle, mirror) for d in dets])
        results += [(key, fuse(list(seen), tta.radius, topk)) for key, seen in zip(b["keys"], zip(*passes))]
    return results


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--ckpt", help="checkpoint written by 'bsg train-det' (RUN/best.pt)")
    source.add_argument(
        "--prior", action="store_true", help="no-image baseline: class / position frequencies of the train split"
    )
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", metavar="DIR", help=SCANS_HELP)
    parser.add_argument("--split", default="val_unseen", choices=SPLITS, help="split to predict (default val_unseen)")
    parser.add_argument("-o", "--out", required=True, help="output Parquet file")
    parser.add_argument("--topk", type=int, default=None, help="detections per viewpoint (default: model.topk, 50)")
    parser.add_argument("--min-score", type=float, default=0.0, help="drop detections scoring below this")
    test_time.add_arguments(parser)
    parser.add_argument("--batch-size", type=int, default=4, help="viewpoints per forward pass (default 4)")
    parser.add_argument("--workers", type=int, default=2, help="data-loading worker processes")
    add_device_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    device = None if args.prior else resolve_device(args.device)
    reader = open_reader(args.shards, args.scans)
    keys = reader.keys(split=args.split)
    if not keys:
        raise InputError(f"--split {args.split}: no viewpoints in {args.shards}")
    tta = test_time.from_args(args)
    if args.prior and tta.active:
        raise InputError("--tta-turns / --tta-mirror: only with --ckpt (the --prior baseline sees no images)")
    if args.prior:
        prior = prior_from_reader(reader, "train", topk=args.topk or 50)
        results = [(key, prior) for key in keys]
    else:
        model, cfg = load_model(args.ckpt, device)
        ds = build_dataset(cfg, reader, keys, filter_to_range=False)
        loader = DataLoader(ds, args.batch_size, shuffle=False, num_workers=args.workers, collate_fn=collate)
        topk = args.topk or cfg.model.topk
        results = predict(model, loader, device, topk, cfg.model.yaw_code, progress=not args.no_progress, tta=tta)
    table = predictions_table(results, args.min_score)
    write_predictions(table, args.out)
    how = f" ({tta.describe()})" if tta.active else ""
    print(f"wrote {table.num_rows} detections for {len(keys)} viewpoints of {args.split}{how} to {args.out}")
    return 0
