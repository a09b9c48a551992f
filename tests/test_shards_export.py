"""``m3d2 export``: the v2 file loads through mmengine's ``BaseDataset``, the legacy file through BEVFormer's key
accesses, and every exported box, rebuilt the way each target builds it, has the project's own corners."""

from __future__ import annotations

import os.path as osp
import pickle

import numpy as np
import pytest
from mmengine.dataset import BaseDataset
from scipy.spatial.transform import Rotation

from m3d2.cli import main
from m3d2.geometry import box_corners, inside_image, invert_rigid
from m3d2.shards import ShardReader
from m3d2.shards.export import CAN_BUS_SIZE, lidar2img, mmdet3d_boxes, mmdet3d_infos, mmdet3d_legacy_infos

CAMS = [f"i1_{k}" for k in range(6)]


def target_corners(boxes: np.ndarray, origin: tuple[float, float, float], clockwise: bool) -> np.ndarray:
    """(N, 8, 3) corners of (N, 7) boxes as mmdetection3d's box classes compute them, replayed in numpy.

    Source (read, not copied): ``BaseInstance3DBoxes.__init__`` moves a box given with ``origin`` to the bottom
    centre (0.5, 0.5, 0) by ``xyz += dims * ((0.5, 0.5, 0) - origin)``; ``LiDARInstance3DBoxes.corners`` and
    ``DepthInstance3DBoxes.corners`` (the same code in both classes) take the unit-cube corners of
    ``np.unravel_index(range(8), (2, 2, 2))`` reordered [0, 1, 3, 2, 4, 5, 7, 6], subtract (0.5, 0.5, 0), scale by
    ``(x_size, y_size, z_size)``, rotate about z by the yaw with ``rotation_3d_in_axis(..., axis=2)`` and add the
    bottom centre. That rotation is counter-clockwise in mmdetection3d >= 1.0 (v1.0.0rc0 .. v1.4.0,
    ``clockwise=False``) and clockwise in 0.17 (v0.17.1 ``mmdet3d/core/bbox/structures/utils.py``: points times
    ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]``).
    """
    t = np.asarray(boxes, dtype=np.float64).reshape(-1, 7).copy()
    t[:, :3] += t[:, 3:6] * (np.array([0.5, 0.5, 0.0]) - np.asarray(origin))
    unit = np.stack(np.unravel_index(np.arange(8), (2, 2, 2)), axis=1)[[0, 1, 3, 2, 4, 5, 7, 6]]
    local = t[:, None, 3:6] * (unit - np.array([0.5, 0.5, 0.0]))[None]  # (N, 8, 3)
    c, s = np.cos(t[:, 6])[:, None], np.sin(t[:, 6])[:, None]
    if clockwise:
        s = -s
    x, y = local[..., 0], local[..., 1]
    return np.stack([x * c - y * s, x * s + y * c, local[..., 2]], axis=-1) + t[:, None, :3]


def assert_same_corners(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    """Every box of ``a`` has the same 8 corners as the same box of ``b`` (in any order)."""
    assert a.shape == b.shape
    d = np.linalg.norm(a[:, :, None] - b[:, None], axis=-1)  # (N, 8, 8)
    assert d.min(-1).max(initial=0.0) < atol
    nearest = np.sort(d.argmin(-1), axis=-1)
    assert (nearest == np.arange(8)).all(), "corners must match one to one"


# The convention each target reads: (clockwise rotation, the box dims permutation is in the data).
V1 = dict(origin=(0.5, 0.5, 0.5), clockwise=False)  # mmdetection3d >= 1.0, LiDAR and Depth boxes alike
V0 = dict(origin=(0.5, 0.5, 0.5), clockwise=True)  # mmdetection3d 0.17 (BEVFormer), LiDAR and Depth boxes alike


def test_box_conventions_by_hand():
    box = np.array([[1.0, 2.0, 0.5, 3.0, 1.0, 1.2, 0.3]])
    np.testing.assert_allclose(mmdet3d_boxes(box), box)  # gravity centre: the loaders move it down themselves
    # mmdet3d < 1.0: sizes (w, l, h) = (dy, dx, dz), yaw -> -yaw - pi/2 (in [-pi, pi))
    np.testing.assert_allclose(mmdet3d_boxes(box, "mmdet3d-v0"), [[1.0, 2.0, 0.5, 1.0, 3.0, 1.2, -0.3 - np.pi / 2]])
    zero = mmdet3d_boxes(np.array([[0, 0, 0, 2, 1, 1, -np.pi / 2]]), "mmdet3d-v0")
    assert -np.pi <= zero[0, 6] < np.pi and np.isclose(zero[0, 6], 0.0)
    # the replay itself, by hand: a 2 x 1 x 1 box at the origin turned by +90 degrees spans x in [-0.5, 0.5],
    # y in [-1, 1] in >= 1.0; a box given at its bottom centre stays; the double shift of the old export is caught
    c = target_corners(np.array([[0, 0, 0.5, 2, 1, 1, np.pi / 2]]), **V1)[0]
    np.testing.assert_allclose(c.min(0), [-0.5, -1, 0], atol=1e-12)
    np.testing.assert_allclose(c.max(0), [0.5, 1, 1], atol=1e-12)
    assert_same_corners(target_corners(box, **V1), box_corners(box), 1e-12)
    assert_same_corners(target_corners(mmdet3d_boxes(box, "mmdet3d-v0"), **V0), box_corners(box), 1e-12)
    with pytest.raises(AssertionError):
        shifted = box.copy()
        shifted[:, 2] -= shifted[:, 5] / 2
        assert_same_corners(target_corners(shifted, **V1), box_corners(box), 1e-3)
    with pytest.raises(AssertionError):  # the v0 numbers read with the >= 1.0 rotation are other boxes
        assert_same_corners(target_corners(mmdet3d_boxes(box, "mmdet3d-v0"), **V1), box_corners(box), 1e-3)


class Det3DReplay(BaseDataset):
    """mmengine's ``BaseDataset`` (its real file loading and metainfo merge) with the part of mmdetection3d 1.4's
    ``Det3DDataset.parse_data_info`` / ``parse_ann_info`` that reads the file for a camera-only dataset: each
    ``images[cam]['img_path']`` joined to ``data_prefix['img']``, the ``instances`` stacked into arrays
    (``bbox_3d`` -> ``gt_bboxes_3d`` float32, ``bbox_label_3d`` -> ``gt_labels_3d`` int64, others as they are)."""

    def parse_data_info(self, raw: dict) -> dict:
        for cam in raw["images"].values():
            cam["img_path"] = osp.join(self.data_prefix.get("img", ""), cam["img_path"])
        names = {"bbox_3d": "gt_bboxes_3d", "bbox_label_3d": "gt_labels_3d"}
        ann = {}
        for key in raw["instances"][0] if raw["instances"] else []:
            values = [inst[key] for inst in raw["instances"]]
            ann[names.get(key, key)] = (np.array(values).astype(np.int64) if "label" in key else
                                        np.array(values).astype(np.float32) if key in names else np.array(values))
        raw["ann_info"] = ann
        return raw


def _is_matrix(m, shape) -> bool:
    return (isinstance(m, list) and np.asarray(m).shape == shape
            and all(isinstance(v, float) for v in np.asarray(m, dtype=object).ravel()))


def test_v2_file_loads_with_mmengine_and_boxes_have_the_project_corners(built, tmp_path):
    reader = ShardReader(built)
    root = tmp_path / "data" / "m3d2"
    root.mkdir(parents=True)
    (root / "scans").symlink_to(reader.scans_root, target_is_directory=True)
    assert main(["export", str(built), "-o", str(root / "infos.pkl")]) == 0  # default format, no --data-root

    dataset = Det3DReplay(ann_file="infos.pkl", data_root=str(root), data_prefix=dict(img="scans/"))
    meta = dataset.metainfo
    assert meta["dataset"] == "Matterport3D^2" and meta["info_version"] == "1.1"
    assert meta["categories"] == {n: i for i, n in enumerate(meta["classes"])} and meta["classes"][0] == "chair"
    assert meta["box_origin"] == (0.5, 0.5, 0.5) and meta["box_convention"] == "mmdet3d-v1"
    assert len(dataset) == len(reader)
    checked = 0
    for idx in range(len(dataset)):
        info = dataset.get_data_info(idx)
        s = reader.sample(info["scan"], info["viewpoint"], images=False)
        assert info["sample_idx"] == idx and isinstance(info["token"], str)
        assert _is_matrix(info["ego2global"], (4, 4)) and _is_matrix(info["lidar_points"]["lidar2ego"], (4, 4))
        np.testing.assert_allclose(np.asarray(info["ego2global"])[:3, 3], s.position)
        assert list(info["images"]) == CAMS
        for k, cam in enumerate(info["images"].values()):
            assert osp.isfile(cam["img_path"]) and cam["img_path"].startswith(str(root / "scans"))
            assert isinstance(cam["width"], int) and isinstance(cam["height"], int)
            assert _is_matrix(cam["cam2img"], (3, 3)) and _is_matrix(cam["lidar2img"], (4, 4))
            assert _is_matrix(cam["lidar2cam"], (4, 4)) and _is_matrix(cam["cam2ego"], (4, 4))
            np.testing.assert_allclose(cam["cam2img"], s.K[k])
            np.testing.assert_allclose(cam["cam2ego"], s.cam2ego[k])
            np.testing.assert_allclose(cam["lidar2cam"], invert_rigid(s.cam2ego[k]), atol=1e-12)
            viewpad = np.eye(4)
            viewpad[:3, :3] = cam["cam2img"]
            np.testing.assert_allclose(cam["lidar2img"], viewpad @ np.asarray(cam["lidar2cam"]), atol=1e-9)
        assert isinstance(info["instances"], list) and len(info["instances"]) == len(s.boxes)
        for inst in info["instances"]:
            assert len(inst["bbox_3d"]) == 7 and all(isinstance(v, float) for v in inst["bbox_3d"])
            assert isinstance(inst["bbox_label_3d"], int) and inst["bbox_3d_isvalid"] is True
        if not len(s.boxes):
            continue
        ann = info["ann_info"]
        assert ann["gt_bboxes_3d"].dtype == np.float32 and ann["gt_labels_3d"].dtype == np.int64
        np.testing.assert_array_equal(ann["gt_labels_3d"], s.class_ids)
        assert_same_corners(target_corners(ann["gt_bboxes_3d"], **V1), box_corners(s.boxes), atol=1e-4)
        # box centres project where the builder saw them, through the file's own lidar2img
        for k, cam in enumerate(info["images"].values()):
            homo = np.c_[ann["gt_bboxes_3d"][:, :3], np.ones(len(s.boxes))] @ np.asarray(cam["lidar2img"]).T
            seen = (s.visible_cams >> k & 1).astype(bool)
            assert inside_image(homo[seen, :2] / homo[seen, 2:3], homo[seen, 2], cam["width"], cam["height"]).all()
        checked += len(s.boxes)
    assert checked > 100


def bevformer_reads(data: dict, classes: list[str]) -> list[dict]:
    """Every key access of BEVFormer's ``CustomNuScenesDataset`` (``projects/mmdet3d_plugin/datasets/
    nuscenes_dataset.py``: ``get_data_info`` and the ``can_bus`` fill, ``union2one``'s temporal use) and of the
    mmdetection3d 0.17.1 ``NuScenesDataset`` it extends (``load_annotations``: sorted by timestamp, ``metadata
    ['version']``; ``get_ann_info`` with ``use_valid_flag=True``, ``with_velocity=True``), replayed on a loaded file."""
    infos = sorted(data["infos"], key=lambda e: e["timestamp"])
    assert isinstance(data["metadata"]["version"], str)
    out = []
    for info in infos:
        d = dict(sample_idx=info["token"], pts_filename=info["lidar_path"], sweeps=info["sweeps"],
                 ego2global_translation=info["ego2global_translation"],
                 ego2global_rotation=info["ego2global_rotation"], prev_idx=info["prev"], next_idx=info["next"],
                 scene_token=info["scene_token"], can_bus=info["can_bus"], frame_idx=info["frame_idx"],
                 timestamp=info["timestamp"] / 1e6)
        d["img_filename"], d["lidar2img"] = [], []
        for cam in info["cams"].values():
            d["img_filename"].append(cam["data_path"])
            r = np.linalg.inv(cam["sensor2lidar_rotation"])
            t = cam["sensor2lidar_translation"] @ r.T
            rt = np.eye(4)
            rt[:3, :3] = r.T
            rt[3, :3] = -t
            intrinsic = cam["cam_intrinsic"]
            viewpad = np.eye(4)
            viewpad[:intrinsic.shape[0], :intrinsic.shape[1]] = intrinsic
            d["lidar2img"].append(viewpad @ rt.T)
        mask = info["valid_flag"]
        boxes, names = info["gt_boxes"][mask], info["gt_names"][mask]
        labels = np.array([classes.index(n) if n in classes else -1 for n in names])
        velocity = info["gt_velocity"][mask]
        velocity[np.isnan(velocity[:, 0])] = [0.0, 0.0]
        d["gt_bboxes_3d"] = np.concatenate([boxes, velocity], axis=-1)[:, :7]
        d["gt_labels_3d"] = labels
        w, x, y, z = d["ego2global_rotation"]
        heading = Rotation.from_quat([x, y, z, w]).apply([1.0, 0.0, 0.0])
        angle = np.degrees(np.arctan2(heading[1], heading[0])) % 360
        can_bus = d["can_bus"]
        can_bus[:3] = d["ego2global_translation"]
        can_bus[3:7] = d["ego2global_rotation"]
        can_bus[-2], can_bus[-1] = np.radians(angle), angle
        out.append(d)
    return out


@pytest.mark.parametrize("convention", ["mmdet3d-v1", "mmdet3d-v0"])
def test_legacy_file_reads_the_way_bevformer_does(built, tmp_path, convention):
    reader = ShardReader(built)
    (tmp_path / "data" / "m3d2").mkdir(parents=True)
    (tmp_path / "data" / "m3d2" / "scans").symlink_to(reader.scans_root, target_is_directory=True)
    out = tmp_path / "legacy.pkl"
    assert main(["export", str(built), "--format", "mmdet3d-legacy", "--box-convention", convention,
                 "--data-root", "data/m3d2/scans", "-o", str(out)]) == 0
    data = pickle.loads(out.read_bytes())
    meta = data["metadata"]
    assert meta["box_convention"] == convention and meta["box_origin"] == (0.5, 0.5, 0.5)
    assert meta["data_root"] == "data/m3d2/scans" and meta["classes"][0] == "chair"
    samples = bevformer_reads(data, meta["classes"])
    assert [d["sample_idx"] for d in samples] == [i["token"] for i in data["infos"]]  # sorting keeps the order
    assert len(samples) == len(reader)
    replay = V1 if convention == "mmdet3d-v1" else V0
    checked, scenes = 0, set()
    for i, d in enumerate(samples):
        s = reader.sample(*d["sample_idx"].rsplit("_", 1), images=False)
        assert d["scene_token"] == s.scan and d["can_bus"].shape == (CAN_BUS_SIZE,)
        np.testing.assert_allclose(d["can_bus"][:3], s.position)
        first = i == 0 or samples[i - 1]["scene_token"] != d["scene_token"]
        if first:
            assert d["scene_token"] not in scenes, "a scan's viewpoints are consecutive"
            scenes.add(d["scene_token"])
            assert d["prev_idx"] == "" and d["frame_idx"] == 0
        else:
            before = samples[i - 1]
            assert d["prev_idx"] == before["sample_idx"] and before["next_idx"] == d["sample_idx"]
            assert d["frame_idx"] == before["frame_idx"] + 1 and d["timestamp"] > before["timestamp"]
            # union2one's ego motion: the can_bus position delta is the move between the two panoramas
            np.testing.assert_allclose(d["can_bus"][:3] - before["can_bus"][:3],
                                       s.position - reader.sample(*before["sample_idx"].rsplit("_", 1),
                                                                  images=False).position)
        last = i + 1 == len(samples) or samples[i + 1]["scene_token"] != d["scene_token"]
        assert (d["next_idx"] == "") == last
        for k, path in enumerate(d["img_filename"]):
            assert not osp.isabs(path) and (tmp_path / path).is_file()
            np.testing.assert_allclose(d["lidar2img"][k], lidar2img(s.K[k], s.cam2ego[k]), atol=1e-9)
        np.testing.assert_array_equal(d["gt_labels_3d"], s.class_ids)
        if len(s.boxes):
            assert_same_corners(target_corners(d["gt_bboxes_3d"], **replay), box_corners(s.boxes), atol=1e-9)
        checked += len(s.boxes)
    assert checked > 100 and scenes == {s for s, _ in reader.keys()}


def test_legacy_boxes_agree_with_v2_boxes(built):
    v2 = mmdet3d_infos(built, "train")
    legacy = mmdet3d_legacy_infos(built, "train")
    assert [s["token"] for s in v2["data_list"]] == [i["token"] for i in legacy["infos"]]
    for s, i in zip(v2["data_list"], legacy["infos"]):
        np.testing.assert_array_equal(np.array([b["bbox_3d"] for b in s["instances"]]).reshape(-1, 7), i["gt_boxes"])
        assert [b["bbox_label_3d"] for b in s["instances"]] == i["gt_labels"].tolist()
        assert [c["img_path"] for c in s["images"].values()] == [c["data_path"] for c in i["cams"].values()]


def test_cli_splits_prefixes_determinism_and_errors(built, tmp_path, capsys):
    out = tmp_path / "val.pkl"
    args = ["export", str(built), "--format", "mmdet3d-legacy", "--split", "val_unseen", "--data-root", "data/m3d2"]
    assert main([*args, "-o", str(out)]) == 0
    data = pickle.loads(out.read_bytes())
    assert {i["split"] for i in data["infos"]} == {"val_unseen"} and data["metadata"]["split"] == "val_unseen"
    assert data["infos"][0]["cams"]["i1_0"]["data_path"].startswith("data/m3d2/")
    assert main([*args, "-o", str(tmp_path / "again.pkl")]) == 0
    assert (tmp_path / "again.pkl").read_bytes() == out.read_bytes()  # same inputs, same bytes
    v2 = tmp_path / "v2.pkl"
    assert main(["export", str(built), "--split", "test", "-o", str(v2)]) == 0
    loaded = pickle.loads(v2.read_bytes())
    assert set(loaded) == {"metainfo", "data_list"} and {s["split"] for s in loaded["data_list"]} == {"test"}
    assert not any(osp.isabs(c["img_path"]) for s in loaded["data_list"] for c in s["images"].values())
    capsys.readouterr()

    bad = tmp_path / "bad.pkl"
    for extra in (["--split", "nope"], ["--box-convention", "mmdet3d-v0"], ["--data-root", "/abs/data"]):
        assert main(["export", str(built), "-o", str(bad), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("m3d2 export: error: ") and "\n" not in err
        assert not bad.exists()
    assert main(["export", str(built), "--format", "mmdet3d-legacy", "--box-convention", "mmdet3d-v0",
                 "-o", str(bad)]) == 0
