"""ShardReader: keys, sample contents against the tables and sources, camera geometry, pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pandas as pd
import pytest

from m3d2.errors import InputError
from m3d2.geometry import inside_image, project_points
from m3d2.io.images import read_color
from m3d2.shards import ShardReader, ViewpointSample


def test_keys_and_splits(built):
    r = ShardReader(built)
    vps = pd.read_parquet(built / "viewpoints")
    assert len(r) == len(vps)
    assert r.keys() == sorted(zip(vps["scan"], vps["viewpoint"]))
    assert r.splits() == ["test", "train", "val_unseen"]
    for split in r.splits():
        expect = sorted(zip(*(vps.loc[vps["split"] == split, c] for c in ("scan", "viewpoint"))))
        assert r.keys(split) == expect
    with_boxes = r.keys(min_boxes=1)
    assert with_boxes == sorted(zip(*(vps.loc[vps["num_boxes"] >= 1, c] for c in ("scan", "viewpoint"))))
    assert r.keys("nosplit") == []


def test_sample_matches_the_tables_and_the_sources(built):
    r = ShardReader(built)
    boxes = pd.read_parquet(built / "boxes")
    scan, vp = r.keys(min_boxes=3)[0]
    s = r.sample(scan, vp)
    assert isinstance(s, ViewpointSample) and s.scan == scan and s.viewpoint == vp
    rows = boxes[(boxes["scan"] == scan) & (boxes["viewpoint"] == vp)].sort_values("object_id")
    np.testing.assert_array_equal(s.boxes, rows[["cx", "cy", "cz", "dx", "dy", "dz", "yaw"]].to_numpy())
    np.testing.assert_array_equal(s.object_ids, rows["object_id"])
    np.testing.assert_array_equal(s.class_ids, rows["class_id"])
    np.testing.assert_array_equal(s.visible_cams, rows["visible_cams"])
    assert s.boxes.dtype == np.float64 and s.class_ids.dtype == np.int64 and s.visible_cams.dtype == np.uint8
    assert s.images.shape == (6, 48, 64, 3) and s.images.dtype == np.uint8
    assert s.K.shape == (6, 3, 3) and s.cam2ego.shape == (6, 4, 4) and s.position.shape == (3,)
    for k, path in enumerate(r.image_paths(scan, vp)):
        assert path.name == f"{vp}_i1_{k}.jpg"
        np.testing.assert_array_equal(s.images[k], read_color(path))
    assert r.sample(scan, vp, images=False).images is None


def test_every_box_centre_projects_into_the_cameras_that_see_it(built):
    """cam2ego and K are consistent with visible_cams: bit k set => the centre is inside image k."""
    r = ShardReader(built)
    checked = 0
    for scan, vp in r.keys(min_boxes=1):
        s = r.sample(scan, vp, images=False)
        W, H = r.image_sizes(scan, vp)[0]
        for k in range(6):
            uv, z = project_points(s.K[k], s.cam2ego[k], s.boxes[:, :3])
            seen = (s.visible_cams >> k & 1).astype(bool)
            assert inside_image(uv[seen], z[seen], W, H).all()
            checked += seen.sum()
        # the six cameras sit within a few cm of the ego origin and look horizontally
        assert np.linalg.norm(s.cam2ego[:, :3, 3], axis=1).max() < 0.1
        assert np.abs(s.cam2ego[:, 2, 2]).max() < 0.02  # optical axes (third column) have ~no z component
    assert checked > 100


def test_pickles_and_scans_root_override(built, build_world, tmp_path):
    r = ShardReader(built)
    key = r.keys()[0]
    back = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(back.sample(*key).images, r.sample(*key).images)
    moved = ShardReader(built, scans_root=tmp_path)
    assert moved.image_paths(*key)[0].parent.parent.parent == tmp_path
    with pytest.raises(InputError, match="no viewpoint"):
        r.sample("nosuchscan", "vp")
