"""Training data from the shards: one viewpoint = six resized images, scaled intrinsics, cam-to-ego, boxes.

The reader is anything with the ``m3d2.shards.ShardReader`` API (``keys(split)``, ``sample(scan, viewpoint,
images)``); :func:`open_reader` opens a build folder. Resizing the images to ``(H, W)`` scales ``K`` by
``diag(W / W0, H / H0, 1)``: with pixel coordinates measured from the top-left corner (m3d2.geometry) the
continuous image point ``u`` maps to ``u * W / W0`` exactly.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from bsg.det.augment import GeometricAugment
from bsg.det.boxes import axis_aligned, encode_boxes
from bsg.det.depth_loss import DepthTargets, build_depth_targets, depth_off, depth_user, uses_depth
from bsg.runtime.worker_errors import one_line_errors
from m3d2.errors import FormatError, InputError


def open_reader(root: str | os.PathLike, scans_root: str | os.PathLike | None = None):
    """``m3d2.shards.ShardReader(root, scans_root)``; imported here so the rest of the package works without the
    builder. ``scans_root`` (``--scans``) is where the source scans are now (default: the manifest's folder)."""
    try:
        from m3d2.shards import ShardReader
    except ImportError as e:
        raise InputError(f"--shards {root}: m3d2.shards.ShardReader is not available ({e})") from e
    if not os.path.isdir(root):
        raise InputError(f"--shards {root}: not a folder (expected a build folder written by 'm3d2 build')")
    if scans_root is not None and not os.path.isdir(scans_root):
        raise InputError(f"--scans {scans_root}: not a folder (expected the v1/scans folder the build was made from)")
    return ShardReader(root, scans_root=scans_root)


SCANS_HELP = "where the source v1/scans folder is now, when it moved (default: the one the build recorded)"


def resize_views(images: np.ndarray, K: np.ndarray, size_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """images (N, H0, W0, 3) uint8, K (N, 3, 3) -> images (N, H, W, 3) and the matching K (N, 3, 3)."""
    H, W = size_hw
    H0, W0 = images.shape[1:3]
    if (H0, W0) == (H, W):
        return images, np.asarray(K, dtype=np.float64)
    interp = cv2.INTER_AREA if H < H0 else cv2.INTER_LINEAR
    out = np.stack([cv2.resize(im, (W, H), interpolation=interp) for im in images])
    scale = np.diag([W / W0, H / H0, 1.0])
    return out, scale @ np.asarray(K, dtype=np.float64)


class DetectionDataset(Dataset):
    """Item ``i`` of ``keys``: a dict with ``images`` (6, 3, H, W) uint8, ``K`` (6, 3, 3) and ``cam2ego``
    (6, 4, 4) float32, ``boxes`` (n, 7) float32 ego-frame targets, their ``codes`` (n, 8) float32
    (:func:`bsg.det.boxes.encode_boxes` with ``yaw_code``), ``labels`` (n,) int64, ``key`` (scan, vp).

    ``box_mode`` ``aabb`` turns the targets into their enclosing axis-aligned boxes (yaw 0); ``bev_range``
    ``(x_lo, x_hi, y_lo, y_hi)``, when given, drops targets whose centre lies outside the BEV grid (after the
    augmentation, which moves boxes). ``augment`` (training only) draws from ``(its seed, epoch, i)``; the
    engine calls :meth:`set_epoch` before each epoch's loader iterator (worker processes copy the dataset then).
    ``depth_targets`` (BEVDepth or ``model.dense_depth_aux`` training) also reads the depth images and adds
    ``depth_target`` (6, Hf, Wf) int64 (:class:`bsg.det.depth_loss.DepthTargets`, mirrored with the images).
    An image that does not decode raises FormatError naming it (in a DataLoader worker, a
    :class:`~bsg.runtime.worker_errors.WorkerInputError` with the same message).
    """

    def __init__(
        self,
        reader,
        keys,
        image_size: tuple[int, int],
        yaw_code: str,
        box_mode: str = "obb",
        bev_range=None,
        augment: GeometricAugment | None = None,
        depth_targets: DepthTargets | None = None,
    ):
        self.reader, self.keys, self.depth_targets = reader, list(keys), depth_targets
        self.image_size, self.box_mode, self.bev_range = tuple(image_size), box_mode, bev_range
        self.yaw_code, self.augment, self.epoch = yaw_code, augment, 0

    def __len__(self) -> int:
        return len(self.keys)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    @one_line_errors
    def __getitem__(self, i: int) -> dict:
        scan, vp = self.keys[i]
        depth = {"depth": True} if self.depth_targets is not None else {}  # readers without depth take no flag
        s = self.reader.sample(scan, vp, images=True, **depth)
        images, K = resize_views(np.asarray(s.images), s.K, self.image_size)
        cam2ego = np.asarray(s.cam2ego, dtype=np.float64)
        boxes = np.asarray(s.boxes, dtype=np.float64).reshape(-1, 7)
        labels = np.asarray(s.class_ids, dtype=np.int64).reshape(-1)
        if not np.isfinite(boxes).all() or len(labels) != len(boxes):
            raise FormatError(f"{scan}/{vp}", None, "boxes", "finite (N, 7) boxes with N class ids")
        mirror = False
        if self.augment is not None and self.augment.active:
            images, K, cam2ego, boxes = self.augment(images, K, cam2ego, boxes, self.epoch, i)
            mirror = self.augment.draw(self.epoch, i)[1]
        if self.box_mode == "aabb":
            boxes = axis_aligned(boxes)
        if self.bev_range is not None:
            x_lo, x_hi, y_lo, y_hi = self.bev_range
            keep = (boxes[:, 0] >= x_lo) & (boxes[:, 0] < x_hi) & (boxes[:, 1] >= y_lo) & (boxes[:, 1] < y_hi)
            boxes, labels = boxes[keep], labels[keep]
        boxes_t = torch.from_numpy(boxes).float()
        item = {
            "images": torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2))),  # (6, 3, H, W)
            "K": torch.from_numpy(K).float(),
            "cam2ego": torch.from_numpy(cam2ego).float(),
            "boxes": boxes_t,
            "codes": encode_boxes(boxes_t, self.yaw_code),
            "labels": torch.from_numpy(labels),
            "key": (scan, vp),
        }
        if self.depth_targets is not None:
            item["depth_target"] = self.depth_targets(s.depth_metres(), self.image_size, mirror)
        return item


def build_dataset(cfg, reader, keys, train: bool = False, filter_to_range: bool | None = None) -> DetectionDataset:
    """The dataset of ``keys`` as ``cfg`` describes it; ``train`` turns on the augmentation (train split only).
    ``filter_to_range`` defaults to ``cfg.data.filter_to_range`` (prediction keeps every box: it has none)."""
    d, m = cfg.data, cfg.model
    keep_in_range = d.filter_to_range if filter_to_range is None else filter_to_range
    augment = GeometricAugment(d.max_rotation, d.mirror_prob, cfg.train.seed) if train else None
    depth_targets = None
    if train and uses_depth(cfg):
        if not getattr(reader, "has_depth", False):
            raise InputError(
                f"--shards {getattr(reader, 'root', reader)}: the build has no depth (made without "
                f"--with-depth), which {depth_user(cfg)} trains on: rebuild with 'm3d2 build "
                f"--with-depth' or set {depth_off(cfg)}"
            )
        depth_targets = build_depth_targets(cfg)
    return DetectionDataset(
        reader,
        keys,
        d.image_size,
        m.yaw_code,
        m.box_mode,
        (*m.x_range, *m.y_range) if keep_in_range else None,
        augment,
        depth_targets,
    )


def collate(items: list[dict]) -> dict:
    """Stack the camera tensors to (B, 6, ...); targets stay a list of dicts with ``labels``, ``boxes``, their
    8-vector ``codes`` and the viewpoint's cameras ``K``, ``cam2ego`` and ``image_hw`` (2,) (for the
    perspective targets), and ``depth_target`` when the items have one."""
    targets = [
        {
            "labels": it["labels"],
            "boxes": it["boxes"],
            "codes": it["codes"],
            "K": it["K"],
            "cam2ego": it["cam2ego"],
            "image_hw": torch.tensor(it["images"].shape[-2:]),
            **({"depth_target": it["depth_target"]} if "depth_target" in it else {}),
        }
        for it in items
    ]
    return {
        "images": torch.stack([it["images"] for it in items]),
        "K": torch.stack([it["K"] for it in items]),
        "cam2ego": torch.stack([it["cam2ego"] for it in items]),
        "targets": targets,
        "keys": [it["key"] for it in items],
    }
