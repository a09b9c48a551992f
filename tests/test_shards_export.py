"""``m3d2 export --format mmdet3d``: bottom-centre boxes, lidar2img projection, BEVFormer's own formula."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from m3d2.cli import main
from m3d2.geometry import inside_image
from m3d2.shards import ShardReader
from m3d2.shards.export import bottom_centre_boxes, lidar2img, mmdet3d_infos


def test_bottom_centre_conversion_by_hand():
    box = np.array([[1.0, 2.0, 0.5, 3.0, 1.0, 1.2, 0.3]])
    np.testing.assert_allclose(bottom_centre_boxes(box), [[1.0, 2.0, -0.1, 3.0, 1.0, 1.2, 0.3]])
    # mmdet3d < 1.0: sizes (w, l, h) = (dy, dx, dz), yaw -> -yaw - pi/2 (in [-pi, pi))
    np.testing.assert_allclose(bottom_centre_boxes(box, "mmdet3d-v0"), [[1.0, 2.0, -0.1, 1.0, 3.0, 1.2,
                                                                         -0.3 - np.pi / 2]])
    zero = bottom_centre_boxes(np.array([[0, 0, 0, 2, 1, 1, -np.pi / 2]]), "mmdet3d-v0")
    assert -np.pi <= zero[0, 6] < np.pi and np.isclose(zero[0, 6], 0.0)


def test_lidar2img_projects_box_centres_where_the_builder_sees_them(built):
    data = mmdet3d_infos(built)
    reader = ShardReader(built)
    assert len(data["infos"]) == len(reader) and data["metadata"]["classes"][0] == "chair"
    checked = 0
    for info in data["infos"]:
        s = reader.sample(info["scan"], info["viewpoint"], images=False)
        centres = info["gt_boxes"][:, :3] + np.c_[np.zeros((len(s.boxes), 2)), info["gt_boxes"][:, 5] / 2]
        np.testing.assert_allclose(centres, s.boxes[:, :3])
        for k in range(6):
            cam = info["cams"][f"i1_{k}"]
            assert Path(cam["data_path"]).is_file()
            # BEVFormer's construction from the info dict gives the same matrix
            r = np.linalg.inv(cam["sensor2lidar_rotation"])
            t = cam["sensor2lidar_translation"] @ r.T
            rt = np.eye(4)
            rt[:3, :3] = r.T
            rt[3, :3] = -t
            viewpad = np.eye(4)
            viewpad[:3, :3] = cam["cam_intrinsic"]
            np.testing.assert_allclose(viewpad @ rt.T, cam["lidar2img"], atol=1e-9)
            np.testing.assert_allclose(cam["lidar2img"], lidar2img(s.K[k], s.cam2ego[k]))
            homo = np.c_[centres, np.ones(len(centres))] @ cam["lidar2img"].T
            uv, depth = homo[:, :2] / homo[:, 2:3], homo[:, 2]
            seen = (info["visible_cams"] >> k & 1).astype(bool)
            assert inside_image(uv[seen], depth[seen], cam["width"], cam["height"]).all()
            checked += seen.sum()
        assert list(info["gt_names"]) == [data["metadata"]["classes"][c] for c in info["gt_labels"]]
    assert checked > 100


def test_cli_writes_a_pickle_per_split(built, tmp_path, capsys):
    out = tmp_path / "val.pkl"
    assert main(["export", str(built), "--format", "mmdet3d", "-o", str(out), "--split", "val_unseen",
                 "--data-root", "data/m3d2"]) == 0
    data = pickle.loads(out.read_bytes())
    assert {i["split"] for i in data["infos"]} == {"val_unseen"}
    assert data["infos"][0]["cams"]["i1_0"]["data_path"].startswith("data/m3d2/")
    assert main(["export", str(built), "-o", str(tmp_path / "x.pkl"), "--split", "nope"]) == 2
