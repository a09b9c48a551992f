"""``bsg gt-bev``: a BEV store made from the build's ground-truth boxes, the navigator's perfect-detection input.

    bsg gt-bev --shards BUILD -o gt_bev_store/ [--with BEV_STORE] [--split S] [--float16]

What a detector that finds every annotated object exactly would tell the BSG branch: per viewpoint, the boxes of
the build (the 17 classes, centre seen by at least one of the six horizontal cameras: the amodal rule of the
builder, in the viewpoint's ego frame) drawn into the same world-aligned grid as ``bsg extract-bev`` writes
(11 x 11 cells over [-5, 5] m by default, or the grid of ``--with``). Per cell, ``2 C`` channels (C = 17):

- ``occupancy[c]``: the fraction of the cell covered by the footprints of class ``c``'s boxes (their oriented
  bottom rectangles, measured on ``SUBCELLS x SUBCELLS`` sample points per cell, summed over boxes, at most 1);
  a footprint side shorter than the sample spacing is widened to it, so that thin objects (doors, windows,
  pictures: 5-10 cm deep) still mark the cells along their length;
- ``centres[c]``: the number of class ``c`` box centres inside the cell (small objects cover no sample point).

``--with STORE`` appends these channels to a learned BEV store's features (its grid must be the same): the
detector's features keep what it sees (colours, walls, free space), the ground truth adds what it should have
detected. The navigator reads the result like any BEV store (``bsg train-nav --bev``); comparing it with the
learned store alone measures what perfect detection would give the navigator (the paper's premise, Table 9:
the better the BEV detector, the better the navigation). Ground truth of every split is used, so a navigator
trained on it is an upper-bound diagnostic, never a result on its own.
"""

from __future__ import annotations

import argparse

import numpy as np
from tqdm import tqdm

from bsg.det.config import DetConfig
from bsg.det.projection import bev_cell_centres
from bsg.features.bev import BevStore, write_bev_store
from bsg.features.identity import store_identity
from bsg.runtime.run import bar_interval, provenance_path
from m3d2.annotations import SPLITS, load_classes
from m3d2.errors import InputError
from m3d2.shards.reader import ShardReader

SUBCELLS = 4  # sample points per cell side for the footprint fractions


def grid_of(cell_centres: np.ndarray) -> tuple[int, int, tuple[float, float], tuple[float, float]]:
    """(bev_h, bev_w, x_range, y_range) of a row-major grid of cell centres (:func:`bev_cell_centres`'s order)."""
    xs, ys = np.unique(np.round(cell_centres[:, 0], 6)), np.unique(np.round(cell_centres[:, 1], 6))
    if len(xs) * len(ys) != len(cell_centres):
        raise ValueError(f"{len(cell_centres)} cell centres do not form a regular grid")
    sx = (xs[-1] - xs[0]) / (len(xs) - 1) if len(xs) > 1 else 1.0
    sy = (ys[-1] - ys[0]) / (len(ys) - 1) if len(ys) > 1 else 1.0
    return (
        len(ys),
        len(xs),
        (float(xs[0] - sx / 2), float(xs[-1] + sx / 2)),
        (float(ys[0] - sy / 2), float(ys[-1] + sy / 2)),
    )


def sample_points(cell_centres: np.ndarray, cell: tuple[float, float], sub: int = SUBCELLS) -> np.ndarray:
    """(Q, sub * sub, 2) sample points of each cell: the centres of a ``sub x sub`` split of the cell."""
    off = (np.arange(sub) + 0.5) / sub - 0.5
    ox, oy = np.meshgrid(off * cell[0], off * cell[1], indexing="xy")
    return cell_centres[:, None, :] + np.stack([ox.ravel(), oy.ravel()], -1)[None]


def rasterise(
    boxes: np.ndarray,
    class_ids: np.ndarray,
    cell_centres: np.ndarray,
    num_classes: int,
    sub: int = SUBCELLS,
    grid: tuple | None = None,
) -> np.ndarray:
    """(Q, 2 C) float32 ground-truth BEV of one viewpoint: footprint fractions per class, then centre counts per
    class (see the module docstring). ``boxes`` (n, 7) ego frame ``(cx, cy, cz, dx, dy, dz, yaw)``, ``class_ids`` (n,)
    in [0, C); ``cell_centres`` (Q, 2) a row-major grid; ``grid`` its :func:`grid_of` when the caller has it."""
    h, w, xr, yr = grid_of(cell_centres) if grid is None else grid
    cell = ((xr[1] - xr[0]) / w, (yr[1] - yr[0]) / h)
    q = len(cell_centres)
    out = np.zeros((q, 2 * num_classes), dtype=np.float64)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    classes = np.asarray(class_ids, dtype=np.int64).ravel()
    if len(boxes) == 0:
        return out.astype(np.float32)
    pts = sample_points(np.asarray(cell_centres, dtype=np.float64), cell, sub)  # (Q, S, 2)
    d = pts[None] - boxes[:, None, None, :2]  # (n, Q, S, 2)
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    lx = c[:, None, None] * d[..., 0] + s[:, None, None] * d[..., 1]  # the point in the box's frame
    ly = -s[:, None, None] * d[..., 0] + c[:, None, None] * d[..., 1]
    half = np.maximum(boxes[:, 3:5], max(cell) / sub) / 2  # (n, 2) half extents, sides thinner than a sample widened
    inside = (np.abs(lx) <= half[:, 0, None, None]) & (np.abs(ly) <= half[:, 1, None, None])
    frac = inside.mean(axis=2)  # (n, Q)
    np.add.at(out, (slice(None), classes), frac.T)
    col = np.floor((boxes[:, 0] - xr[0]) / cell[0]).astype(np.int64)
    row = np.floor((boxes[:, 1] - yr[0]) / cell[1]).astype(np.int64)
    ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    np.add.at(out, (row[ok] * w + col[ok], num_classes + classes[ok]), 1.0)
    out[:, :num_classes] = np.minimum(out[:, :num_classes], 1.0)
    return out.astype(np.float32)


def gt_batches(
    reader: ShardReader, keys, cell_centres, num_classes, learned=None, progress: bool = True, batch: int = 64
):
    """Yield (b, Q, [D +] 2 C) batches in the order of ``keys``: the learned features (when given) then the
    ground-truth channels."""
    grid = grid_of(cell_centres)
    for i in tqdm(
        range(0, len(keys), batch), desc="gt-bev", disable=not progress, leave=False, mininterval=bar_interval()
    ):
        rows = []
        for scan, vp in keys[i : i + batch]:
            s = reader.sample(scan, vp, images=False)
            gt = rasterise(s.boxes, s.class_ids, cell_centres, num_classes, grid=grid)
            rows.append(
                gt
                if learned is None
                else np.concatenate([np.asarray(learned.get(scan, vp), dtype=np.float32), gt], axis=1)
            )
        yield np.stack(rows)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("-o", "--out", required=True, help="output store folder")
    parser.add_argument(
        "--with",
        dest="with_store",
        metavar="BEV_STORE",
        help="append the ground truth to this learned BEV store's features (same grid)",
    )
    parser.add_argument("--split", choices=SPLITS, default=None, help="only this split (default: every viewpoint)")
    parser.add_argument("--float16", action="store_true", help="store float16 (half the size)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    reader = ShardReader(args.shards)
    keys = reader.keys(split=args.split)
    if not keys:
        raise InputError(f"--shards {args.shards}: no viewpoints" + (f" in split {args.split}" if args.split else ""))
    classes = load_classes()
    learned = None
    meta = {
        "source": "ground truth (bsg gt-bev)",
        "shards": provenance_path(args.shards, args.out),
        "subcells": SUBCELLS,
        "channels": [f"occupancy/{c.name}" for c in classes] + [f"centres/{c.name}" for c in classes],
    }
    if args.with_store:
        learned = BevStore(args.with_store)
        missing = [k for k in keys if k not in learned]
        if missing:
            raise InputError(
                f"--with {args.with_store}: no BEV features for {len(missing)} of the build's "
                f"{len(keys)} viewpoints (first: {missing[0][0]}/{missing[0][1]})"
            )
        centres = np.asarray(learned.cell_centres, dtype=np.float32)
        meta.update(
            store=provenance_path(args.with_store, args.out),
            with_identity=store_identity(args.with_store),  # what the learned store is, wherever it lies
            with_dim=int(learned.feature_shape[-1]),
        )
    else:
        m = DetConfig().model
        centres = bev_cell_centres(m.bev_h, m.bev_w, m.x_range, m.y_range).numpy()
    h, w, xr, yr = grid_of(centres)
    meta["grid"] = {"bev_h": h, "bev_w": w, "x_range": list(xr), "y_range": list(yr)}
    write_bev_store(
        args.out,
        keys,
        gt_batches(reader, keys, centres, len(classes), learned, not args.no_progress),
        centres,
        "float16" if args.float16 else "float32",
        meta,
    )
    dim = 2 * len(classes) + (0 if learned is None else int(learned.feature_shape[-1]))
    print(f"wrote ground-truth BEV of {len(keys)} viewpoints ({len(centres)} x {dim}) to {args.out}")
    return 0
