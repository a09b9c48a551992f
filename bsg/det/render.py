"""``bsg show-det``: predicted (solid) and ground-truth (dashed) boxes in BEV and projected on the six images.

bsg show-det --ckpt RUN/best.pt --shards DIR --scan S --viewpoint V -o out.png
bsg show-det --preds preds.parquet --shards DIR --scan S --viewpoint V -o out.png
"""

from __future__ import annotations

import argparse
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow.compute as pc  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from m3d2.annotations import class_by_name, load_classes  # noqa: E402
from m3d2.errors import InputError  # noqa: E402
from m3d2.geometry import box_corners  # noqa: E402
from m3d2.io.atomic import write_bytes_atomic  # noqa: E402
from m3d2.shards.render import project_edges  # noqa: E402
from m3d2.shards.schema import BOX_COLUMNS  # noqa: E402


def bev_extent(boxes: list[np.ndarray], bev_range: float = 5.0, margin: float = 0.5) -> float:
    """Half width (metres) of a BEV plot that shows the detector's range and every box of ``boxes`` whole."""
    corners = [box_corners(b)[..., :2].reshape(-1, 2) for b in boxes if len(b)]
    reach = max([bev_range, *(float(np.abs(c).max()) for c in corners)])
    return reach + margin


def draw(sample, pred_boxes, pred_labels, pred_scores, bev_range: float = 5.0):
    """A figure: BEV (left) and the six images (right, 2 x 3) with GT dashed and predictions solid; a legend of
    the classes drawn; cameras named as ``m3d2 show`` names them (i1_0 .. i1_5)."""
    classes = load_classes()
    colors = np.array([c.color for c in classes]) / 255.0
    names = [c.name for c in classes]
    fig = plt.figure(figsize=(17, 6.4), dpi=100)
    grid = fig.add_gridspec(2, 4, width_ratios=[1.25, 1, 1, 1])
    bev = fig.add_subplot(grid[:, 0])
    bev.set_title(f"{sample.scan} / {sample.viewpoint}\nGT dashed, predicted solid", fontsize=9)
    extent = bev_extent([sample.boxes, pred_boxes], bev_range)
    bev.set_xlim(-extent, extent)
    bev.set_ylim(-extent, extent)
    bev.set_aspect("equal")
    bev.add_patch(plt.Rectangle((-bev_range, -bev_range), 2 * bev_range, 2 * bev_range, fill=False, color="0.6",
                                label="detector range"))
    for k in range(len(sample.cam2ego)):  # camera viewing directions
        fwd = sample.cam2ego[k, :3, 2]
        bev.plot([0, fwd[0]], [0, fwd[1]], color="0.3", lw=1)
        bev.text(1.25 * fwd[0], 1.25 * fwd[1], f"i1_{k}", fontsize=7, ha="center", va="center", color="0.2")
    for boxes, labels, style in ((sample.boxes, sample.class_ids, "--"), (pred_boxes, pred_labels, "-")):
        for corners, label in zip(box_corners(boxes), labels):
            ring = corners[[0, 1, 2, 3, 0], :2]
            bev.plot(ring[:, 0], ring[:, 1], style, color=colors[label], lw=1.5)
    for corners, label, score in zip(box_corners(pred_boxes), pred_labels, pred_scores):
        # the score sits just above the box's footprint, on a white ground, so it never hides a box edge
        top = corners[:4, :2][np.argmax(corners[:4, 1])]
        bev.annotate(f"{score:.2f}", top, xytext=(0, 3), textcoords="offset points", ha="center", va="bottom",
                     fontsize=7, color=colors[label], bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                                                            "alpha": 0.8})
    present = sorted(set(np.asarray(sample.class_ids).tolist()) | set(np.asarray(pred_labels).tolist()))
    handles = [Line2D([], [], color=colors[c], lw=2, label=names[c]) for c in present]
    handles += [Line2D([], [], color="0.3", ls="--", label="ground truth"),
                Line2D([], [], color="0.3", label="predicted")]
    bev.legend(handles=handles, loc="upper left", bbox_to_anchor=(0, -0.08), ncol=3, fontsize=7, frameon=False)
    bev.set_xlabel("x (m, ego)")
    bev.set_ylabel("y (m, ego)")
    for k in range(len(sample.images)):
        ax = fig.add_subplot(grid[k // 3, 1 + k % 3])
        image = sample.images[k]
        ax.imshow(image, extent=(0, image.shape[1], image.shape[0], 0))  # pixel edges: centre of column c is c + 0.5
        for boxes, labels, style in ((sample.boxes, sample.class_ids, "--"), (pred_boxes, pred_labels, "-")):
            for segments, label in zip(project_edges(sample.K[k], sample.cam2ego[k], boxes), labels):
                for seg in segments:
                    ax.plot(seg[:, 0], seg[:, 1], style, color=colors[label], lw=1.2)
        ax.set_xlim(0, image.shape[1])
        ax.set_ylim(image.shape[0], 0)
        ax.set_title(f"i1_{k}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


def predictions_from_table(path, scan: str, viewpoint: str, min_score: float):
    table = pq.read_table(path)
    table = table.filter(pc.and_(pc.equal(table["scan"], scan), pc.equal(table["viewpoint"], viewpoint)))
    table = table.filter(pc.greater_equal(table["score"], min_score))
    by_name = class_by_name()
    labels = np.array([by_name[n].class_id for n in table["class_name"].to_pylist()], dtype=np.int64)
    boxes = np.column_stack([table[c].to_numpy() for c in BOX_COLUMNS]).reshape(-1, len(BOX_COLUMNS))
    return boxes, labels, table["score"].to_numpy()


def predictions_from_checkpoint(path, reader, scan: str, viewpoint: str, min_score: float):
    import torch

    from bsg.det.checkpoint import load_model
    from bsg.det.data import build_dataset, collate
    from bsg.det.postprocess import postprocess

    model, cfg = load_model(path)
    batch = collate([build_dataset(cfg, reader, [(scan, viewpoint)], filter_to_range=False)[0]])
    with torch.no_grad():
        out = model(batch["K"], batch["cam2ego"], images=batch["images"])
    det = postprocess(out["logits"][-1], out["codes"][-1], cfg.model.topk, cfg.model.yaw_code)[0]
    keep = det.scores >= min_score
    return det.boxes[keep], det.labels[keep], det.scores[keep]


def render_png(sample, boxes, labels, scores, out_path) -> None:
    fig = draw(sample, boxes, labels, scores)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    write_bytes_atomic(out_path, buf.getvalue())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--ckpt", help="run this checkpoint on the viewpoint")
    src.add_argument("--preds", help="predictions table written by 'bsg predict'")
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", metavar="DIR", help="where the source v1/scans folder is now, when it moved")
    parser.add_argument("--scan", required=True, help="scan id of the viewpoint to draw")
    parser.add_argument("--viewpoint", required=True, help="viewpoint id (panorama) to draw")
    parser.add_argument("--min-score", type=float, default=0.3, help="draw predictions scoring at least this")
    parser.add_argument("-o", "--out", required=True, help="output PNG")


def run(args: argparse.Namespace, reader=None) -> int:
    from bsg.det.data import open_reader

    reader = reader if reader is not None else open_reader(args.shards, args.scans)
    if (args.scan, args.viewpoint) not in set(reader.keys()):
        raise InputError(f"--scan {args.scan} --viewpoint {args.viewpoint}: not in {args.shards}")
    sample = reader.sample(args.scan, args.viewpoint, images=True)
    if args.ckpt:
        boxes, labels, scores = predictions_from_checkpoint(
            args.ckpt, reader, args.scan, args.viewpoint, args.min_score
        )
    else:
        boxes, labels, scores = predictions_from_table(args.preds, args.scan, args.viewpoint, args.min_score)
    render_png(sample, boxes, labels, scores, args.out)
    print(f"wrote {args.out}: {len(sample.boxes)} GT boxes, {len(boxes)} predictions >= {args.min_score}")
    return 0
