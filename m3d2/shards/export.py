"""``m3d2 export DIR --format mmdet3d -o infos.pkl``: info files for mmdetection3d / BEVFormer-style detectors.

Conventions of the exported infos (one dict per viewpoint, nuScenes-info layout as read by BEVFormer/DETR3D):

- the 'lidar' frame is the viewpoint's ego frame (origin at the panorama centre, world-aligned axes, z up), so
  ``lidar2ego`` is the identity and ``ego2global`` the translation to the panorama position;
- ``cams[<i1_k>]``: ``data_path`` (the JPEG, under ``--data-root``), ``cam_intrinsic`` (3, 3),
  ``sensor2lidar_rotation`` (3, 3) and ``sensor2lidar_translation`` (3,) = the OpenCV cam2ego,
  ``lidar2img`` (4, 4) = ``[K 0; 0 1] @ inv(cam2ego)`` (a point ``p`` in the lidar frame projects to
  ``u = (lidar2img @ [p, 1])[0] / [2]``, ``v = [1] / [2]``, pixels from the top-left corner), ``width``, ``height``;
- ``gt_boxes`` (N, 7) LiDAR boxes with the bottom-centre origin (0.5, 0.5, 0): ``(x, y, z - dz / 2, dx, dy, dz,
  yaw)`` in the mmdetection3d >= 1.0 convention (``x_size`` along the heading, yaw counter-clockwise from +x).
  ``--box-convention mmdet3d-v0`` writes the pre-1.0 convention used by BEVFormer's mmdet3d 0.17 code instead:
  sizes ``(dy, dx, dz)`` (w, l, h) and yaw ``-yaw - pi/2``;
- ``gt_names`` the class names of ``annotations/classes.csv`` (``metadata["classes"]`` lists them in class-id
  order), ``gt_labels`` their ids, ``gt_velocity`` zeros, ``num_lidar_pts`` the object's mesh vertex count,
  ``valid_flag`` all true.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
from scipy.spatial.transform import Rotation

from m3d2 import __version__
from m3d2.annotations import load_classes
from m3d2.errors import InputError
from m3d2.geometry import invert_rigid
from m3d2.io.atomic import write_bytes_atomic
from m3d2.shards.reader import ShardReader
from m3d2.shards.schema import NUM_CAMERAS

FORMATS = ("mmdet3d",)
BOX_CONVENTIONS = ("mmdet3d-v1", "mmdet3d-v0")
IDENTITY_QUATERNION = [1.0, 0.0, 0.0, 0.0]  # w, x, y, z


def bottom_centre_boxes(boxes: np.ndarray, convention: str = "mmdet3d-v1") -> np.ndarray:
    """(N, 7) gravity-centre ego boxes -> mmdet3d LiDAR boxes with the bottom-centre origin."""
    b = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 7)
    b[:, 2] -= b[:, 5] / 2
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


def _num_points(root: Path) -> dict[tuple[str, int], int]:
    table = ds.dataset(root / "objects", format="parquet", partitioning="hive").to_table(
        columns=["scan", "object_id", "num_points"])
    return {(s, int(o)): int(n) for s, o, n in zip(table["scan"].to_pylist(), table["object_id"].to_pylist(),
                                                   table["num_points"].to_pylist())}


def mmdet3d_infos(root: str | Path, split: str | None = None, data_root: str | Path | None = None,
                  convention: str = "mmdet3d-v1") -> dict:
    """``{"metadata": {...}, "infos": [one dict per viewpoint]}`` (see the module docstring)."""
    root = Path(root)
    reader = ShardReader(root)
    data_root = Path(data_root) if data_root is not None else reader.scans_root
    names = [c.name for c in load_classes()]
    points = _num_points(root)
    keys = reader.keys(split)
    if split is not None and not keys:
        raise InputError(f"--split {split}: no viewpoints in {root} (splits: {', '.join(reader.splits())})")
    infos = []
    for index, (scan, vp) in enumerate(keys):
        s = reader.sample(scan, vp, images=False)
        sizes = reader.image_sizes(scan, vp)
        images = reader.image_paths(scan, vp)
        cams = {}
        for k in range(NUM_CAMERAS):
            T = s.cam2ego[k]
            rel = images[k].relative_to(reader.scans_root)
            cams[f"i1_{k}"] = {
                "data_path": str(data_root / rel), "type": f"i1_{k}", "sample_data_token": f"{scan}_{vp}_i1_{k}",
                "sensor2ego_translation": T[:3, 3].tolist(), "sensor2ego_rotation": quaternion_wxyz(T[:3, :3]),
                "ego2global_translation": s.position.tolist(), "ego2global_rotation": IDENTITY_QUATERNION,
                "sensor2lidar_rotation": T[:3, :3].copy(), "sensor2lidar_translation": T[:3, 3].copy(),
                "cam_intrinsic": s.K[k].copy(), "lidar2img": lidar2img(s.K[k], T),
                "width": int(sizes[k, 0]), "height": int(sizes[k, 1]),
            }
        n = len(s.boxes)
        infos.append({
            "token": f"{scan}_{vp}", "scene_token": scan, "scan": scan, "viewpoint": vp, "split": s.split,
            "timestamp": index, "lidar_path": "", "sweeps": [],
            "lidar2ego_translation": [0.0, 0.0, 0.0], "lidar2ego_rotation": IDENTITY_QUATERNION,
            "ego2global_translation": s.position.tolist(), "ego2global_rotation": IDENTITY_QUATERNION,
            "cams": cams,
            "gt_boxes": bottom_centre_boxes(s.boxes, convention),
            "gt_names": np.array([names[c] for c in s.class_ids], dtype="<U32"),
            "gt_labels": s.class_ids.copy(),
            "gt_velocity": np.zeros((n, 2)),
            "num_lidar_pts": np.array([points.get((scan, int(o)), 1) for o in s.object_ids], dtype=np.int64),
            "valid_flag": np.ones(n, dtype=bool),
            "object_ids": s.object_ids.copy(),
            "visible_cams": s.visible_cams.copy(),
        })
    metadata = {
        "version": f"m3d2 {__version__}", "dataset": "Matterport3D^2", "split": split or "all",
        "classes": names, "box_convention": convention, "box_origin": (0.5, 0.5, 0.0),
        "lidar_frame": "ego frame of the viewpoint: origin at the panorama centre, world-aligned axes, z up, metres",
        "camera_frame": "OpenCV: x right, y down, z forward; pixels from the top-left corner",
    }
    return {"metadata": metadata, "infos": infos}


def add_arguments(p) -> None:
    p.add_argument("root", metavar="DIR", help="build folder written by 'm3d2 build'")
    p.add_argument("--format", choices=FORMATS, default="mmdet3d", help="target toolkit (default mmdet3d)")
    p.add_argument("-o", "--output", required=True, help="pickle file to write")
    p.add_argument("--split", help="export one split only (default: every viewpoint of the build)")
    p.add_argument("--data-root", help="folder the image data_path values start with (default: the --scans "
                   "folder of the build)")
    p.add_argument("--box-convention", choices=BOX_CONVENTIONS, default="mmdet3d-v1",
                   help="mmdet3d-v1: mmdetection3d >= 1.0 LiDAR boxes; mmdet3d-v0: the pre-1.0 convention "
                   "(BEVFormer's mmdet3d 0.17)")


def run(args) -> int:
    data = mmdet3d_infos(args.root, args.split, args.data_root, args.box_convention)
    write_bytes_atomic(args.output, pickle.dumps(data, protocol=4))
    n = sum(len(i["gt_boxes"]) for i in data["infos"])
    print(f"wrote {args.output}: {len(data['infos'])} viewpoints, {n} boxes ({args.box_convention})")
    return 0
