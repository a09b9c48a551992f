"""Test-time augmentation of the detector: the viewpoint seen turned (and mirrored), detections fused.

A turn of the ego frame about +z and a mirror in its x-z plane are exact (:mod:`bsg.det.augment`): the same
scene in other coordinates, which the detector met in training (``data.max_rotation``, ``data.mirror_prob``).
The 11 x 11 grid does not turn with them, so each pass sees every object at another place in its cells and
through other sampling points. Pass ``k`` of ``turns`` turns the frame by ``k * 2 pi / turns`` (with ``mirror``
each turn is run mirrored too); its top-k detections are mapped back to the ego frame and every pass's are
fused per class, greedily in descending score: a detection joins the nearest cluster of its class whose first
(highest-scoring) box centre lies within ``radius`` metres in x-y, else starts one. A cluster's box has the
score-weighted mean centre, the score-weighted geometric mean size and the yaw of its first box; its score is
the sum over passes of the pass's best score in the cluster, over the number of passes (in [0, 1]: a box found
by every pass keeps its score, one found by one pass of eight an eighth of it). ``turns=1`` without mirror is
the plain prediction, unchanged.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np
import torch

from bsg.det.augment import mirror_boxes, mirror_cameras, turn_boxes, turn_cameras
from bsg.det.postprocess import Detections
from m3d2.errors import InputError
from m3d2.eval.evaluate import TP_DISTANCE
from m3d2.geometry import canonical_boxes


@dataclass(frozen=True)
class TestTimeAugment:
    """``turns`` equal turns of the ego frame (1: none), each also mirrored with ``mirror``; fused within
    ``radius`` metres (default: ``m3d2 eval``'s true-positive distance, 0.5 m)."""

    __test__ = False  # not a pytest class

    turns: int = 1
    mirror: bool = False
    radius: float = TP_DISTANCE

    def __post_init__(self):
        if self.turns < 1:
            raise InputError(f"--tta-turns {self.turns}: expected a whole number >= 1 (1: no turn)")
        if not self.radius > 0:
            raise InputError(f"--tta-radius {self.radius}: expected a distance > 0 (metres)")

    @property
    def active(self) -> bool:
        return self.turns > 1 or self.mirror

    @property
    def tag(self) -> str:
        """Name suffix of the predictions and evaluations it makes (``tta8``, ``tta8m``, ``tta8-r0.3``); "" when
        inactive."""
        if not self.active:
            return ""
        radius = "" if self.radius == TP_DISTANCE else f"-r{self.radius:g}"
        return f"tta{self.turns}" + ("m" if self.mirror else "") + radius

    def describe(self) -> str:
        """E.g. '8 test-time passes (8 turns), fused within 0.5 m'."""
        mirrored = ", each mirrored" if self.mirror else ""
        return f"{len(self.passes())} test-time passes ({self.turns} turns{mirrored}), fused within {self.radius:g} m"

    def passes(self) -> list[tuple[float, bool]]:
        """(turn in radians, mirrored) of every pass; the first is the viewpoint as it is."""
        return [(2 * math.pi * k / self.turns, m) for k in range(self.turns) for m in (False, True)[: 1 + self.mirror]]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--tta-turns``, ``--tta-mirror``, ``--tta-radius`` (``bsg predict``, ``bsg det-table``)."""
    parser.add_argument(
        "--tta-turns",
        type=int,
        default=1,
        metavar="N",
        help="test-time augmentation: N passes, the ego frame turned by 360/N degrees each, fused (default 1: off)",
    )
    parser.add_argument("--tta-mirror", action="store_true", help="test-time augmentation: each pass also mirrored")
    parser.add_argument(
        "--tta-radius",
        type=float,
        default=TP_DISTANCE,
        metavar="M",
        help=f"test-time augmentation: fuse same-class centres within M metres (default {TP_DISTANCE})",
    )


def from_args(args: argparse.Namespace) -> TestTimeAugment:
    return TestTimeAugment(args.tta_turns, args.tta_mirror, args.tta_radius)


def transform_batch(images: torch.Tensor, K: torch.Tensor, cam2ego: torch.Tensor, angle: float, mirror: bool):
    """A collated batch (images (B, N, 3, H, W), K (B, N, 3, 3), cam2ego (B, N, 4, 4)) seen with the ego frame
    turned by ``angle`` and then, with ``mirror``, mirrored; as :func:`bsg.det.augment.rotate_viewpoint` and
    :func:`~bsg.det.augment.mirror_viewpoint` do to one viewpoint (the same camera functions)."""
    new_cam2ego = turn_cameras(cam2ego.cpu().double().numpy(), angle)
    new_K = K.cpu().double().numpy()
    if mirror:
        new_K, new_cam2ego = mirror_cameras(new_K, new_cam2ego, images.shape[-1])
        images = images.flip(-1)
    return (
        images,
        torch.from_numpy(new_K).to(K.device, K.dtype),
        torch.from_numpy(new_cam2ego).to(cam2ego.device, cam2ego.dtype),
    )


def to_ego(det: Detections, angle: float, mirror: bool) -> Detections:
    """Detections of a pass (turned by ``angle``, then mirrored) in the viewpoint's own ego frame."""
    boxes = mirror_boxes(det.boxes) if mirror else det.boxes
    return Detections(det.scores, det.labels, turn_boxes(boxes, -angle))


def fuse(passes: list[Detections], radius: float, topk: int) -> Detections:
    """One viewpoint's detections of every pass -> the ``topk`` fused detections (see the module docstring)."""
    scores = np.concatenate([d.scores for d in passes])
    labels = np.concatenate([d.labels for d in passes])
    boxes = np.concatenate([d.boxes for d in passes]).reshape(-1, 7)
    source = np.concatenate([np.full(len(d.scores), i) for i, d in enumerate(passes)])
    order = np.argsort(-scores, kind="stable")
    cluster = np.empty(len(scores), dtype=np.int64)
    first: list[int] = []  # the first (highest-scoring) detection of each cluster
    of_class: dict[int, list[int]] = {}  # label -> its clusters
    for i in order:
        mates = of_class.setdefault(int(labels[i]), [])
        if mates:
            d = np.hypot(*(boxes[[first[c] for c in mates], :2] - boxes[i, :2]).T)
            j = int(np.argmin(d))
            if d[j] < radius:
                cluster[i] = mates[j]
                continue
        cluster[i] = len(first)
        mates.append(len(first))
        first.append(int(i))
    n, head = len(first), np.asarray(first, dtype=np.int64)
    weight, centre, log_size = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
    np.add.at(weight, cluster, scores)
    np.add.at(centre, cluster, scores[:, None] * boxes[:, :3])
    np.add.at(log_size, cluster, scores[:, None] * np.log(boxes[:, 3:6]))
    best = np.zeros((n, len(passes)))
    np.maximum.at(best, (cluster, source), scores)
    fused = boxes[head].copy()
    weighted = weight > 0  # a cluster of zero scores keeps its first box
    fused[weighted, :3] = centre[weighted] / weight[weighted, None]
    fused[weighted, 3:6] = np.exp(log_size[weighted] / weight[weighted, None])
    score = best.sum(1) / len(passes)
    keep = np.argsort(-score, kind="stable")[:topk]
    return Detections(score[keep], labels[head][keep], canonical_boxes(fused[keep]))


__all__ = ["TestTimeAugment", "add_arguments", "from_args", "transform_batch", "to_ego", "fuse"]
