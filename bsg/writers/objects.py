"""``bsg extract-objects``: per viewpoint its candidate objects, each a feature pooled in its projected box.

    bsg extract-objects --ckpt RUN/best.pt --shards BUILD [--scans V1_SCANS] -o object_store/ [--float16] ...
                        [--candidates build | --candidates bboxes (--data WORLD | --bboxes BBoxes.json)]

Candidates (``--candidates``, recorded in meta.json as ``candidates``):

- ``build`` (default): the build's boxes of the viewpoint (the ``boxes`` table: the 17 classes, centre seen by at
  least one of the six horizontal cameras; ``object_id`` = the .house object index = REVERIE's objId), in the
  table's order (object id ascending), with their class ids and ``visible_cams``.
- ``bboxes`` (the REVERIE / DUET setting): every object REVERIE's ``BBoxes.json`` (or the official ``BBox/``
  folder) lists at the viewpoint, any category, objId ascending; a viewpoint it does not list has none. Each box
  is the object's ``.house`` O-line box (:meth:`m3d2.io.house.HouseObject.box`, the box of the builder's
  ``--box-source house``) moved into the viewpoint's ego frame by :func:`m3d2.geometry.ego_from_world` (the
  builder's ego frame: origin at the panorama centre, world-aligned axes); its class id is the one the builder
  gives a .house object (:func:`m3d2.annotations.class_by_mpcat40` of its category's mpcat40 index), or -1 when
  the category is none of the 17 classes. There is no visibility information, so every camera may be chosen. An
  objId missing from the scan's .house file is an InputError naming both files, the scan, viewpoint and objId.
  The .house files are those of the raw scans folder (the build's, or ``--scans``).

For each box the camera is the one among those that see its centre (``visible_cams``; all when none is flagged)
whose optical axis is nearest the centre's direction; the box's 8 corners (clipped at a near plane 5 cm in front of
the camera) are projected into it, the rectangle around them is clipped to the image, and the backbone feature map
(:func:`bsg.writers.pano.build_image_encoder`) is averaged over the feature cells that rectangle touches (the
whole map when nothing of the box is in the image). Angles: the box centre's [heading, elevation] from the
panorama centre, world frame. Layout and reader: :mod:`bsg.features.objects`. Other options as ``bsg extract-pano``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from bsg.det.data import resize_views
from bsg.features.objects import ViewpointObjects, write_object_store
from bsg.features.pano import axis_angles
from bsg.runtime.run import bar_interval, provenance_path
from bsg.runtime.worker_errors import loader_batches, one_line_errors
from bsg.writers.pano import add_arguments as _add_arguments
from bsg.writers.pano import prepare
from m3d2.annotations import class_by_mpcat40
from m3d2.errors import InputError
from m3d2.geometry import box_corners, ego_from_world, invert_rigid, transform_points
from m3d2.io.house import read_house
from m3d2.io.layout import ScanPaths, WorldPaths
from m3d2.io.tasks import BBoxEntry, read_bboxes_any

CANDIDATES = ("build", "bboxes")

NEAR = 0.05  # metres: corners behind this plane are clipped away before projecting
# The 12 edges of a box in the corner order of m3d2.geometry.box_corners (bottom ring, top ring, verticals).
_EDGES = [(i, (i + 1) % 4) for i in range(4)] + [(4 + i, 4 + (i + 1) % 4) for i in range(4)] + [(i, i + 4)
                                                                                              for i in range(4)]


def choose_camera(centres: np.ndarray, cam2ego: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """(n,) camera index per box: among the cameras whose bit is set in ``visible`` (n,) (all when none is),
    the one whose optical axis makes the smallest angle with the ray from the camera centre to the box centre.
    ``centres`` (n, 3) and ``cam2ego`` (C, 4, 4) in the ego frame."""
    C = cam2ego.shape[0]
    rays = centres[:, None, :] - cam2ego[None, :, :3, 3]  # (n, C, 3)
    rays /= np.maximum(np.linalg.norm(rays, axis=-1, keepdims=True), 1e-9)
    cos = np.einsum("ncj,cj->nc", rays, cam2ego[:, :3, 2])  # (n, C)
    bits = (visible.astype(np.int64)[:, None] >> np.arange(C)[None]) & 1
    allowed = (bits == 1) | (bits.sum(1, keepdims=True) == 0)
    return np.argmax(np.where(allowed, cos, -np.inf), axis=1)


def projected_rect(corners: np.ndarray, K: np.ndarray, cam2ego: np.ndarray, width: int, height: int):
    """(u0, v0, u1, v1) pixel rectangle around the projection of a box's 8 ego-frame ``corners`` (8, 3), clipped
    at the near plane and to the image; None when nothing of the box is in front or inside the image."""
    cam = transform_points(invert_rigid(cam2ego), corners)  # (8, 3) OpenCV camera frame
    pts = [cam[cam[:, 2] >= NEAR]]
    for a, b in _EDGES:  # where an edge crosses the near plane
        za, zb = cam[a, 2] - NEAR, cam[b, 2] - NEAR
        if za * zb < 0:
            pts.append((cam[a] + za / (za - zb) * (cam[b] - cam[a]))[None])
    pts = np.concatenate(pts)
    if len(pts) == 0:
        return None
    uv = (pts @ np.asarray(K, dtype=np.float64).T)[:, :2] / pts[:, 2:3]
    u0, v0 = np.clip(uv.min(0), 0, [width, height])
    u1, v1 = np.clip(uv.max(0), 0, [width, height])
    if u1 <= u0 or v1 <= v0:
        return None
    return float(u0), float(v0), float(u1), float(v1)


def pool_rect(fmap: torch.Tensor, rect, width: int, height: int) -> torch.Tensor:
    """(D,) mean of ``fmap`` (D, Hf, Wf) over the feature cells the pixel rectangle touches (cell j covers pixels
    [j W / Wf, (j + 1) W / Wf)); the whole map when ``rect`` is None."""
    if rect is None:
        return fmap.mean(dim=(1, 2))
    _, Hf, Wf = fmap.shape
    u0, v0, u1, v1 = rect
    j0, i0 = min(int(np.floor(u0 / width * Wf)), Wf - 1), min(int(np.floor(v0 / height * Hf)), Hf - 1)
    j1, i1 = max(int(np.ceil(u1 / width * Wf)), j0 + 1), max(int(np.ceil(v1 / height * Hf)), i0 + 1)
    return fmap[:, i0:i1, j0:j1].mean(dim=(1, 2))


def bboxes_candidates(bboxes: dict[tuple[str, str], dict[int, BBoxEntry]], keys, scans_root, source
                      ) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``--candidates bboxes``: per key (scan, viewpoint) its BBoxes.json objects as (object_ids (n,) int64 ascending,
    world boxes (n, 7) float64 canonical from the .house O lines, class_ids (n,) int64, -1 outside the 17 classes).

    ``bboxes`` as :func:`m3d2.io.tasks.read_bboxes_any` returns it (read from ``source``, named in errors); each
    scan's .house file is read once from ``scans_root``. Keys BBoxes.json does not list get no objects."""
    classes = class_by_mpcat40()
    houses: dict[str, tuple[Path, dict]] = {}
    out = {}
    for scan, vp in keys:
        if scan not in houses:
            path = ScanPaths(Path(scans_root), scan).house
            house = read_house(path)
            objects = {}
            for obj in house.objects:
                cat = house.object_category(obj)
                info = classes.get(cat.mpcat40_index) if cat is not None else None
                objects[obj.index] = (obj.box(), -1 if info is None else info.class_id)
            houses[scan] = path, objects
        path, objects = houses[scan]
        ids = sorted(bboxes.get((scan, vp), {}))
        missing = [o for o in ids if o not in objects]
        if missing:
            raise InputError(f"{source}: objId {missing[0]} listed at {scan}_{vp} is not an object of scan {scan} "
                             f"({path} has {len(objects)} O lines)")
        out[(scan, vp)] = (np.asarray(ids, dtype=np.int64),
                           np.array([objects[o][0] for o in ids], dtype=np.float64).reshape(-1, 7),
                           np.asarray([objects[o][1] for o in ids], dtype=np.int64))
    return out


class ObjectViews(Dataset):
    """Item i: the six resized images (6, 3, H, W) uint8 of viewpoint i with the scaled ``K``, ``cam2ego`` and its
    candidate boxes (``boxes`` (n, 7) ego frame, ``object_ids``, ``class_ids``, ``visible_cams``): those the reader
    gives, or with ``candidates`` (:func:`bboxes_candidates`) those, moved into the viewpoint's ego frame, with
    ``visible_cams`` 0 (no camera flagged)."""

    def __init__(self, reader, keys, image_size: tuple[int, int], candidates: dict | None = None):
        self.reader, self.keys, self.image_size = reader, list(keys), tuple(image_size)
        self.candidates = candidates

    def __len__(self) -> int:
        return len(self.keys)

    @one_line_errors
    def __getitem__(self, i: int) -> dict:
        s = self.reader.sample(*self.keys[i], images=True)
        images, K = resize_views(np.asarray(s.images), s.K, self.image_size)
        item = {"images": torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2))), "K": K,
                "cam2ego": np.asarray(s.cam2ego, dtype=np.float64)}
        if self.candidates is None:
            return {**item, "boxes": np.asarray(s.boxes).reshape(-1, 7), "object_ids": s.object_ids,
                    "class_ids": s.class_ids, "visible_cams": s.visible_cams}
        ids, world, classes = self.candidates[self.keys[i]]
        boxes = world.copy()
        boxes[:, :3] = transform_points(ego_from_world(s.position), world[:, :3])  # axes world-aligned: yaw kept
        return {**item, "boxes": boxes, "object_ids": ids, "class_ids": classes,
                "visible_cams": np.zeros(len(ids), np.uint8)}


def _as_list(items: list[dict]) -> list[dict]:
    return items


def viewpoint_objects(fmaps: torch.Tensor, item: dict, image_size: tuple[int, int]) -> ViewpointObjects:
    """The objects of one viewpoint from its six feature maps ``fmaps`` (6, D, Hf, Wf)."""
    H, W = image_size
    boxes = item["boxes"]
    cams = choose_camera(boxes[:, :3], item["cam2ego"], item["visible_cams"]) if len(boxes) else []
    corners = box_corners(boxes)
    feats = [pool_rect(fmaps[c], projected_rect(corners[n], item["K"][c], item["cam2ego"][c], W, H), W, H)
             for n, c in enumerate(cams)]
    features = torch.stack(feats).float().cpu().numpy() if feats else np.zeros((0, fmaps.shape[1]), np.float32)
    return ViewpointObjects(features, np.asarray(item["object_ids"], np.int64), axis_angles(boxes[:, :3]),
                            np.asarray(item["class_ids"], np.int64))


@torch.no_grad()
def object_items(encoder, loader, device, image_size, progress: bool = True):
    """Yield one :class:`ViewpointObjects` per viewpoint, in the loader's order, one backbone call per batch."""
    for items in tqdm(loader_batches(loader), desc="extract-objects", total=len(loader), disable=not progress,
                      leave=False, mininterval=bar_interval()):
        images = torch.stack([it["images"] for it in items]).to(device)  # (B, 6, 3, H, W)
        B, C = images.shape[:2]
        fmaps = encoder(images.flatten(0, 1)).float()
        fmaps = fmaps.view(B, C, *fmaps.shape[1:])  # (B, 6, D, Hf, Wf)
        for b, it in enumerate(items):
            yield viewpoint_objects(fmaps[b], it, image_size)


def extract_objects(encoder, reader, keys, out, *, image_size, float16: bool, batch_size: int, workers: int,
                    device, meta: dict, progress: bool = True, candidates: dict | None = None) -> dict:
    """Write the object store of ``keys`` to ``out``; returns its meta. ``candidates``: None for the build's boxes,
    else :func:`bboxes_candidates` of the keys (then ``meta`` should say where they came from)."""
    loader = DataLoader(ObjectViews(reader, keys, image_size, candidates), batch_size, shuffle=False,
                        num_workers=workers, collate_fn=_as_list)
    encoder = encoder.to(device).eval()
    meta = {"candidates": "build" if candidates is None else "bboxes", **meta, "image_size": list(image_size),
            "dim": encoder.dim, "near_plane": NEAR}
    return write_object_store(out, keys, object_items(encoder, loader, device, tuple(image_size), progress),
                              "float16" if float16 else "float32", meta)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    _add_arguments(parser)
    parser.add_argument("--candidates", choices=CANDIDATES, default="build", help="each viewpoint's objects: the "
                        "build's boxes (17 classes, centre visible) or every object REVERIE's BBoxes.json lists "
                        "there, boxed from the .house file (needs --data or --bboxes)")
    parser.add_argument("--data", default=None, metavar="WORLD", help="with --candidates bboxes: the world folder "
                        "whose tasks/BBoxes.json (or tasks/BBox/) to read")
    parser.add_argument("--bboxes", default=None, metavar="PATH", help="with --candidates bboxes: BBoxes.json or "
                        "the official BBox/ folder (instead of --data)")


def bboxes_source(args: argparse.Namespace) -> Path | None:
    """Where ``--candidates bboxes`` reads BBoxes.json from (None for ``build``); InputError on a bad combination."""
    if args.candidates == "build":
        if args.data is not None or args.bboxes is not None:
            raise InputError("--data / --bboxes: only with --candidates bboxes")
        return None
    if args.bboxes is not None:
        if args.data is not None:
            raise InputError("--candidates bboxes: give --data or --bboxes, not both")
        source = Path(args.bboxes)
    elif args.data is not None:
        source = WorldPaths(args.data).bboxes_source
    else:
        raise InputError("--candidates bboxes: needs --data WORLD or --bboxes PATH (REVERIE's BBoxes.json)")
    if not source.exists():
        raise InputError(f"{source}: missing (--candidates bboxes reads REVERIE's BBoxes.json or BBox/ folder)")
    return source


def run(args: argparse.Namespace) -> int:
    source = bboxes_source(args)
    encoder, image_size, reader, keys, device, meta = prepare(args)
    candidates = None
    if source is not None:
        candidates = bboxes_candidates(read_bboxes_any(source), keys, reader.scans_root, source)
        meta = {**meta, "candidates": "bboxes", "bboxes": provenance_path(source, args.out)}
    info = extract_objects(encoder, reader, keys, args.out, image_size=image_size, float16=args.float16,
                           batch_size=args.batch_size, workers=args.workers, device=device, meta=meta,
                           candidates=candidates, progress=not args.no_progress)
    m = info["objects"]
    print(f"wrote {m} object features of {len(keys)} viewpoints ({encoder.dim} wide, {info['bytes_per_object']} B "
          f"per object, {m / len(keys):.1f} {info['candidates']} objects per viewpoint) to {args.out}")
    return 0
