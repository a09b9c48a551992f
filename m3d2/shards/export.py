"""``m3d2 export DIR --format mmdet3d|mmdet3d-legacy -o infos.pkl``: info files for mmdetection3d and BEVFormer.

Two layouts, one dict per viewpoint (sorted by scan, then viewpoint id), one pickle:

- ``mmdet3d`` (default): the "v2" infos of mmdetection3d >= 1.1 (read by mmengine's ``BaseDataset``):
  ``{"metainfo": {...}, "data_list": [...]}``; per sample ``sample_idx`` (int), ``token``, ``timestamp`` (s),
  ``ego2global`` (4x4), ``lidar_points.lidar2ego`` (4x4 identity), ``images[i1_k]`` with ``img_path`` (relative to
  the dataset's ``data_prefix['img']``), ``height``, ``width``, ``cam2img`` (3x3 K), ``lidar2cam`` (4x4),
  ``cam2ego`` (4x4), ``lidar2img`` (4x4), and ``instances``: one dict per box with ``bbox_3d`` (7 floats),
  ``bbox_label_3d`` (int), ``bbox_3d_isvalid`` (bool), ``num_lidar_pts``, ``object_id``, ``visible_cams``.
  Matrices are nested lists of floats, as in mmdetection3d's own v2 files.
- ``mmdet3d-legacy``: the nuScenes-style infos of mmdetection3d 0.17 / 1.0.0rc and BEVFormer:
  ``{"metadata": {...}, "infos": [...]}``; per info ``token``, ``scene_token`` (the scan), ``prev`` / ``next``
  (the tokens of the neighbouring viewpoints of the same scan in viewpoint-id order, ``""`` at the ends),
  ``frame_idx`` (position in that order), ``can_bus`` (18 zeros: BEVFormer fills the pose slots from
  ``ego2global_*`` itself), ``timestamp`` (µs), ``cams[i1_k]`` (``data_path``, ``cam_intrinsic``,
  ``sensor2lidar_rotation`` / ``_translation`` = cam2ego, ``lidar2img``, ...), ``gt_boxes`` (N, 7), ``gt_names``,
  ``gt_labels``, ``gt_velocity`` (zeros), ``num_lidar_pts``, ``valid_flag``.

Frames: the 'lidar' frame is the viewpoint's ego frame (origin at the panorama centre, world-aligned axes, z up,
metres), so ``lidar2ego`` is the identity and ``ego2global`` the translation to the panorama position. Cameras are
OpenCV (x right, y down, z forward); ``lidar2img = [K 0; 0 1] @ inv(cam2ego)`` maps a lidar point ``p`` to pixels
``u = (lidar2img @ [p, 1])[0] / [2]``, ``v = [1] / [2]`` from the top-left corner.

Boxes are **gravity-centre** boxes, as the target datasets expect: they build ``LiDARInstance3DBoxes(...,
origin=(0.5, 0.5, 0.5))`` (or ``DepthInstance3DBoxes``) and move the centre to the bottom themselves.
``--box-convention mmdet3d-v1`` (mmdetection3d >= 1.0): ``(x, y, z, dx, dy, dz, yaw)`` with ``x_size`` along the
heading and yaw counter-clockwise from +x (the project's own convention). ``mmdet3d-v0`` (mmdetection3d < 1.0, the
0.17 line BEVFormer runs on; legacy layout only): sizes ``(dy, dx, dz)`` and yaw ``-yaw - pi/2``, wrapped to
``[-pi, pi)``, because the 0.17 box classes rotate their corners clockwise.

Image paths are ``<--data-root>/<path of the JPEG under the build's --scans folder>``, POSIX, never absolute; the
metainfo / metadata state the prefix. The clock is synthetic: one second per viewpoint in export order, so a loader
that sorts by timestamp (mmdetection3d 0.17's) keeps the order.
"""

from __future__ import annotations

import pickle
import posixpath
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np
import pyarrow.dataset as ds
from scipy.spatial.transform import Rotation

from m3d2 import __version__
from m3d2.annotations import load_classes
from m3d2.errors import InputError
from m3d2.geometry import invert_rigid
from m3d2.io.atomic import write_bytes_atomic
from m3d2.shards.reader import ShardReader, ViewpointSample
from m3d2.shards.schema import NUM_CAMERAS

FORMATS = ("mmdet3d", "mmdet3d-legacy")
BOX_CONVENTIONS = ("mmdet3d-v1", "mmdet3d-v0")
BOX_ORIGIN = (0.5, 0.5, 0.5)  # gravity centre, relative to the box extents
IDENTITY_QUATERNION = [1.0, 0.0, 0.0, 0.0]  # w, x, y, z
CAN_BUS_SIZE = 18
MICROSECONDS_PER_VIEWPOINT = 1_000_000
V2_INFO_VERSION = "1.1"  # the info_version of mmdetection3d's own v2 files
LIDAR_FRAME = "ego frame of the viewpoint: origin at the panorama centre, world-aligned axes, z up, metres"
CAMERA_FRAME = "OpenCV: x right, y down, z forward; pixels from the top-left corner"


def mmdet3d_boxes(boxes: np.ndarray, convention: str = "mmdet3d-v1") -> np.ndarray:
    """(N, 7) project boxes (gravity centre, canonical) -> (N, 7) gravity-centre mmdetection3d boxes in
    ``convention`` (see the module docstring). The centre is never moved: the loaders do that."""
    b = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    if convention == "mmdet3d-v0":
        b[:, 3], b[:, 4] = b[:, 4].copy(), b[:, 3].copy()
        b[:, 6] = (-b[:, 6] - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi
    elif convention != "mmdet3d-v1":
        raise InputError(f"--box-convention: expected one of {', '.join(BOX_CONVENTIONS)}, got {convention!r}")
    return b


def quaternion_wxyz(R: np.ndarray) -> list[float]:
    """The (w, x, y, z) unit quaternion of a rotation matrix (the nuScenes info convention)."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return [float(w), float(x), float(y), float(z)]


def lidar2img(K: np.ndarray, cam2ego: np.ndarray) -> np.ndarray:
    """(4, 4) ``[K 0; 0 1] @ inv(cam2ego)``: ego ('lidar') points to homogeneous pixels."""
    viewpad = np.eye(4)
    viewpad[:3, :3] = K
    return viewpad @ invert_rigid(cam2ego)


def check_data_root(data_root: str) -> str:
    """The ``--data-root`` prefix as POSIX text; InputError for an absolute one (outputs hold no absolute paths)."""
    if PurePosixPath(data_root).is_absolute() or PureWindowsPath(data_root).is_absolute():
        raise InputError(f"--data-root: expected a relative path (exports hold no absolute paths), got {data_root!r}")
    return PurePosixPath(data_root).as_posix() if data_root else ""


@dataclass(frozen=True, eq=False)
class Frame:
    """One exported viewpoint: its sample, its place in the export and its neighbours in the scan's order.

    ``index`` counts over the whole export, ``frame_idx`` within the scan; ``prev`` / ``next`` are tokens or "".
    ``img_paths`` the six ``--data-root``-prefixed POSIX paths, ``sizes`` (6, 2) ``(width, height)``,
    ``num_points`` (N,) the mesh vertex count of each box's object.
    """

    sample: ViewpointSample
    index: int
    frame_idx: int
    prev: str
    next: str
    img_paths: tuple[str, ...]
    sizes: np.ndarray
    num_points: np.ndarray

    @property
    def token(self) -> str:
        return token(self.sample.scan, self.sample.viewpoint)


def token(scan: str, viewpoint: str) -> str:
    return f"{scan}_{viewpoint}"


def _num_points(root: Path) -> dict[tuple[str, int], int]:
    table = ds.dataset(root / "objects", format="parquet", partitioning="hive").to_table(
        columns=["scan", "object_id", "num_points"])
    return {(s, int(o)): int(n) for s, o, n in zip(table["scan"].to_pylist(), table["object_id"].to_pylist(),
                                                   table["num_points"].to_pylist())}


def export_frames(root: str | Path, split: str | None = None, data_root: str = "") -> list[Frame]:
    """The viewpoints of ``split`` (all when None) in export order, with their per-scan neighbours."""
    root = Path(root)
    prefix = check_data_root(data_root)
    reader = ShardReader(root)
    keys = reader.keys(split)
    if split is not None and not keys:
        raise InputError(f"--split {split}: no viewpoints in {root} (splits: {', '.join(reader.splits())})")
    points = _num_points(root)
    order: dict[str, list[str]] = {}  # scan -> its viewpoints in id order (keys are sorted)
    for scan, vp in keys:
        order.setdefault(scan, []).append(vp)
    frames = []
    for index, (scan, vp) in enumerate(keys):
        same_scan = order[scan]
        i = same_scan.index(vp)
        s = reader.sample(scan, vp, images=False)
        rel = [p.relative_to(reader.scans_root).as_posix() for p in reader.image_paths(scan, vp)]
        frames.append(Frame(
            sample=s, index=index, frame_idx=i,
            prev=token(scan, same_scan[i - 1]) if i > 0 else "",
            next=token(scan, same_scan[i + 1]) if i + 1 < len(same_scan) else "",
            img_paths=tuple(posixpath.join(prefix, r) if prefix else r for r in rel),
            sizes=reader.image_sizes(scan, vp),
            num_points=np.array([points.get((scan, int(o)), 1) for o in s.object_ids], dtype=np.int64),
        ))
    return frames


def _matrix(a: np.ndarray) -> list:
    return np.asarray(a, dtype=np.float64).tolist()


def _ego2global(position: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = position
    return T


def v2_sample(f: Frame) -> dict:
    """One ``data_list`` entry of the mmdetection3d v2 layout (see the module docstring)."""
    s = f.sample
    images = {}
    for k in range(NUM_CAMERAS):
        images[f"i1_{k}"] = {
            "img_path": f.img_paths[k], "height": int(f.sizes[k, 1]), "width": int(f.sizes[k, 0]),
            "cam2img": _matrix(s.K[k]), "lidar2cam": _matrix(invert_rigid(s.cam2ego[k])),
            "cam2ego": _matrix(s.cam2ego[k]), "lidar2img": _matrix(lidar2img(s.K[k], s.cam2ego[k])),
            "sample_data_token": f"{f.token}_i1_{k}", "timestamp": f.index * MICROSECONDS_PER_VIEWPOINT / 1e6,
        }
    boxes = mmdet3d_boxes(s.boxes, "mmdet3d-v1")
    instances = [
        {"bbox_3d": [float(v) for v in b], "bbox_label_3d": int(c), "bbox_3d_isvalid": True,
         "num_lidar_pts": int(n), "object_id": int(o), "visible_cams": int(m)}
        for b, c, n, o, m in zip(boxes, s.class_ids, f.num_points, s.object_ids, s.visible_cams)
    ]
    return {
        "sample_idx": f.index, "token": f.token, "scan": s.scan, "viewpoint": s.viewpoint, "split": s.split,
        "timestamp": f.index * MICROSECONDS_PER_VIEWPOINT / 1e6, "ego2global": _matrix(_ego2global(s.position)),
        "lidar_points": {"lidar2ego": _matrix(np.eye(4))},
        "images": images, "instances": instances,
    }


def legacy_info(f: Frame, names: list[str], convention: str) -> dict:
    """One ``infos`` entry of the nuScenes-style layout (see the module docstring)."""
    s = f.sample
    timestamp = f.index * MICROSECONDS_PER_VIEWPOINT
    cams = {}
    for k in range(NUM_CAMERAS):
        T = s.cam2ego[k]
        cams[f"i1_{k}"] = {
            "data_path": f.img_paths[k], "type": f"i1_{k}", "sample_data_token": f"{f.token}_i1_{k}",
            "timestamp": timestamp,
            "sensor2ego_translation": T[:3, 3].tolist(), "sensor2ego_rotation": quaternion_wxyz(T[:3, :3]),
            "ego2global_translation": s.position.tolist(), "ego2global_rotation": IDENTITY_QUATERNION,
            "sensor2lidar_rotation": T[:3, :3].copy(), "sensor2lidar_translation": T[:3, 3].copy(),
            "cam_intrinsic": s.K[k].copy(), "lidar2img": lidar2img(s.K[k], T),
            "width": int(f.sizes[k, 0]), "height": int(f.sizes[k, 1]),
        }
    n = len(s.boxes)
    return {
        "token": f.token, "scene_token": s.scan, "scan": s.scan, "viewpoint": s.viewpoint, "split": s.split,
        "prev": f.prev, "next": f.next, "frame_idx": f.frame_idx, "can_bus": np.zeros(CAN_BUS_SIZE),
        "timestamp": timestamp, "lidar_path": "", "sweeps": [],
        "lidar2ego_translation": [0.0, 0.0, 0.0], "lidar2ego_rotation": IDENTITY_QUATERNION,
        "ego2global_translation": s.position.tolist(), "ego2global_rotation": IDENTITY_QUATERNION,
        "cams": cams,
        "gt_boxes": mmdet3d_boxes(s.boxes, convention),
        "gt_names": np.array([names[c] for c in s.class_ids], dtype="<U32"),
        "gt_labels": s.class_ids.copy(),
        "gt_velocity": np.zeros((n, 2)),
        "num_lidar_pts": f.num_points.copy(),
        "valid_flag": np.ones(n, dtype=bool),
        "object_ids": s.object_ids.copy(),
        "visible_cams": s.visible_cams.copy(),
    }


def _conventions(split: str | None, data_root: str, convention: str) -> dict:
    return {
        "version": f"m3d2 {__version__}", "dataset": "Matterport3D^2", "split": split or "all",
        "box_type_3d": "LiDAR", "box_convention": convention, "box_origin": BOX_ORIGIN,
        "data_root": data_root, "image_paths": "<data_root>/<path of the JPEG under the build's --scans folder>",
        "lidar_frame": LIDAR_FRAME, "camera_frame": CAMERA_FRAME,
    }


def mmdet3d_infos(root: str | Path, split: str | None = None, data_root: str = "",
                  convention: str = "mmdet3d-v1") -> dict:
    """The v2 layout ``{"metainfo": {...}, "data_list": [...]}`` (mmdetection3d >= 1.1)."""
    if convention != "mmdet3d-v1":
        raise InputError(f"--box-convention {convention}: --format mmdet3d (mmdetection3d >= 1.1) reads mmdet3d-v1 "
                         "boxes only; use --format mmdet3d-legacy for the pre-1.0 convention")
    frames = export_frames(root, split, data_root)
    names = [c.name for c in load_classes()]
    metainfo = {"categories": {n: i for i, n in enumerate(names)}, "classes": names,
                "info_version": V2_INFO_VERSION, **_conventions(split, check_data_root(data_root), convention)}
    return {"metainfo": metainfo, "data_list": [v2_sample(f) for f in frames]}


def mmdet3d_legacy_infos(root: str | Path, split: str | None = None, data_root: str = "",
                         convention: str = "mmdet3d-v1") -> dict:
    """The nuScenes-style layout ``{"metadata": {...}, "infos": [...]}`` (mmdetection3d 0.17 / 1.0.0rc, BEVFormer)."""
    mmdet3d_boxes(np.zeros((0, 7)), convention)  # validates the convention before any work
    frames = export_frames(root, split, data_root)
    names = [c.name for c in load_classes()]
    metadata = {"classes": names, **_conventions(split, check_data_root(data_root), convention)}
    return {"metadata": metadata, "infos": [legacy_info(f, names, convention) for f in frames]}


EXPORTERS = {"mmdet3d": mmdet3d_infos, "mmdet3d-legacy": mmdet3d_legacy_infos}


def add_arguments(p) -> None:
    p.add_argument("root", metavar="DIR", help="build folder written by 'm3d2 build'")
    p.add_argument("--format", choices=FORMATS, default="mmdet3d",
                   help="mmdet3d: v2 infos of mmdetection3d >= 1.1 (default); mmdet3d-legacy: nuScenes-style infos "
                   "of mmdetection3d 0.17 / 1.0.0rc and BEVFormer")
    p.add_argument("-o", "--output", required=True, help="pickle file to write")
    p.add_argument("--split", help="export one split only (default: every viewpoint of the build)")
    p.add_argument("--data-root", default="", help="relative folder prefix of every image path (default: none, "
                   "paths relative to the build's --scans folder)")
    p.add_argument("--box-convention", choices=BOX_CONVENTIONS, default="mmdet3d-v1",
                   help="mmdet3d-v1: mmdetection3d >= 1.0 boxes (default); mmdet3d-v0: the pre-1.0 convention "
                   "(BEVFormer's mmdetection3d 0.17; --format mmdet3d-legacy only)")


def run(args) -> int:
    data = EXPORTERS[args.format](args.root, args.split, args.data_root, args.box_convention)
    write_bytes_atomic(args.output, pickle.dumps(data, protocol=4))
    samples = data.get("data_list", data.get("infos"))
    n = sum(len(s["instances"]) if "instances" in s else len(s["gt_boxes"]) for s in samples)
    print(f"wrote {args.output}: {args.format}, {len(samples)} viewpoints, {n} boxes ({args.box_convention}, "
          f"gravity centre)")
    return 0
