"""The object store (REVERIE candidates): bsg extract-objects on the tiny build, the pooling geometry, the layout."""

import os

import numpy as np
import pyarrow.dataset as ds
import pytest
import torch

from bsg.cli import main
from bsg.det.config import load_config, to_dict
from bsg.det.model import build_model
from bsg.features import ObjectStore, PanoStore, ViewpointObjects, write_object_store, write_pano_store
from bsg.runtime.checkpoint import save_checkpoint
from bsg.writers.objects import choose_camera, extract_objects, pool_rect, projected_rect
from bsg.writers.pano import build_image_encoder
from m3d2.errors import InputError
from m3d2.io.house import read_house
from m3d2.io.layout import ScanPaths
from m3d2.io.tasks import read_bboxes
from m3d2.shards import ShardReader


@pytest.fixture(scope="module")
def objects(built, tmp_path_factory):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = load_config("det_tiny")
    ckpt = tmp_path_factory.mktemp("det") / "best.pt"
    save_checkpoint(ckpt, kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    reader = ShardReader(built)
    keys = reader.keys("val_unseen") + reader.keys("test")[:4]
    encoder, size, backbone = build_image_encoder(str(ckpt), None)
    out = tmp_path_factory.mktemp("objects") / "store"
    extract_objects(encoder, reader, keys, out, image_size=size, float16=False, batch_size=3, workers=0,
                    device="cpu", meta={"backbone": backbone}, progress=False)
    return reader, keys, ckpt, out


def test_objects_are_the_builds_visible_boxes(built, objects):
    reader, keys, _, out = objects
    store = ObjectStore(out)
    assert store.keys() == keys and store.feature_shape == (32,)
    table = ds.dataset(built / "objects", format="parquet", partitioning="hive").to_table().to_pydict()
    centre = {(s, o): np.array([x, y, z]) for s, o, x, y, z in
              zip(table["scan"], table["object_id"], table["cx"], table["cy"], table["cz"])}
    total = 0
    for scan, vp in keys:
        s = reader.sample(scan, vp, images=False)
        ids, angles, classes = store.objects(scan, vp)
        assert ids.dtype == np.int64 and classes.dtype == np.int64 and angles.dtype == np.float32
        np.testing.assert_array_equal(ids, s.object_ids)
        np.testing.assert_array_equal(classes, s.class_ids)
        f = store.get(scan, vp)
        assert f.shape == (len(ids), 32) and np.isfinite(f).all()
        # angles: the world box centre seen from the panorama centre, heading = atan2(dx, dy) (simulator)
        for i, o in enumerate(ids):
            d = centre[(scan, int(o))] - s.position
            np.testing.assert_allclose(angles[i], [np.arctan2(d[0], d[1]), np.arctan2(d[2], np.hypot(d[0], d[1]))],
                                       atol=1e-5)
        total += len(ids)
    assert total == store.meta["objects"] > 0 and store.meta["bytes_per_object"] == 32 * 4 + 28


def test_object_ids_are_reverie_objids(tiny_world, objects):
    """objId in BBoxes.json and REVERIE is the .house object index: for every stored object that BBoxes.json
    lists at the same viewpoint, its name is the .house category of that O line."""
    reader, keys, _, out = objects
    store, bboxes = ObjectStore(out), read_bboxes(tiny_world / "tasks" / "BBoxes.json")
    houses, listed, checked = {}, 0, 0
    for scan, vp in keys:
        if scan not in houses:
            houses[scan] = read_house(ScanPaths(reader.scans_root, scan).house)
        house = houses[scan]
        ids = store.objects(scan, vp)[0]
        seen = bboxes.get((scan, vp), {})
        for o in ids.tolist():
            listed += 1
            if o in seen:
                checked += 1
                assert seen[o].name == house.object_category(house.objects[o]).mapping_name, (scan, vp, o)
    assert checked >= 0.8 * listed > 0  # the centre-visible boxes are mostly the REVERIE-visible objects


def test_pooling_geometry():
    K = np.array([[10.0, 0, 32], [0, 10, 24], [0, 0, 1]])
    cam = np.eye(4)  # OpenCV camera at the origin looking along +z
    corners = np.array([[x, y, z] for z in (4.0, 6.0) for y in (-1.0, 1.0) for x in (-1.0, 1.0)])
    assert projected_rect(corners, K, cam, 64, 48) == pytest.approx((29.5, 21.5, 34.5, 26.5))
    # a box around the camera is clipped at the near plane: it covers the whole image
    around = corners - [0, 0, 5]
    assert projected_rect(around, K, cam, 64, 48) == pytest.approx((0, 0, 64, 48))
    assert projected_rect(corners - [0, 0, 10], K, cam, 64, 48) is None  # behind the camera
    fmap = torch.arange(8.0).view(1, 1, 8).expand(2, 6, 8)  # value = column index; 8 cells of 8 px
    assert pool_rect(fmap, (29.5, 21.5, 34.5, 26.5), 64, 48).tolist() == [3.5, 3.5]  # columns 3 and 4
    assert pool_rect(fmap, (0.0, 0.0, 7.9, 3.0), 64, 48).tolist() == [0.0, 0.0]
    assert pool_rect(fmap, None, 64, 48).tolist() == [3.5, 3.5]
    # two cameras, facing +x and +y; a box at +y: camera 1 when it sees it, camera 0 when only 0 does
    c0, c1 = np.eye(4), np.eye(4)
    c0[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # columns: right, down, forward = +x
    c1[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # forward = +y
    cams = np.stack([c0, c1])
    centres = np.array([[0.2, 3.0, 0.0], [0.2, 3.0, 0.0], [3.0, 0.1, 0.0]])
    assert choose_camera(centres, cams, np.array([3, 1, 0], np.uint8)).tolist() == [1, 0, 0]


def test_ragged_round_trip_and_errors(tmp_path):
    keys = [("s", "a"), ("s", "empty"), ("s", "c")]
    items = [ViewpointObjects(np.ones((2, 3)), np.array([4, 9]), np.zeros((2, 2)), np.array([1, 2])),
             ViewpointObjects(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2)), np.zeros(0)),
             ViewpointObjects(np.full((1, 3), 2.0), np.array([7]), np.ones((1, 2)), np.array([5]))]
    info = write_object_store(tmp_path / "o", keys, iter(items), "float16", {"checkpoint": "x.pt"})
    assert info["objects"] == 3 and info["shape"] == [3, 3]
    store = ObjectStore(tmp_path / "o")
    assert store.features.dtype == np.float16 and len(store) == 3 and ("s", "empty") in store
    assert store.get("s", "empty").shape == (0, 3)
    ids, angles, classes = store.objects("s", "empty")
    assert ids.shape == (0,) and angles.shape == (0, 2) and classes.shape == (0,)
    np.testing.assert_array_equal(store.get("s", "c"), [[2, 2, 2]])
    assert store.objects("s", "a")[0].tolist() == [4, 9] and store.objects("s", "c")[2].tolist() == [5]
    assert not list(tmp_path.joinpath("o").glob(".*"))  # no temporary left behind
    with pytest.raises(InputError, match="no object features for scan/viewpoint s/b"):
        store.get("s", "b")
    with pytest.raises(InputError, match="s/b"):
        store.objects("s", "b")
    with pytest.raises(InputError, match="kind objects, expected kind pano"):
        PanoStore(tmp_path / "o")
    write_pano_store(tmp_path / "p", keys[:1], [np.ones((1, 18, 3))], np.zeros((1, 18, 2)), "float32", {})
    with pytest.raises(InputError, match="missing offsets.npy"):
        ObjectStore(tmp_path / "p")
    (tmp_path / "p" / "meta.json").write_text('{"kind": "pano"}')
    for name in ("offsets", "object_ids", "class_ids"):
        np.save(tmp_path / "p" / f"{name}.npy", np.zeros(1))
    with pytest.raises(InputError, match="a pano store, expected an objects store"):
        ObjectStore(tmp_path / "p")
    with pytest.raises(ValueError, match="object angles"):
        write_object_store(tmp_path / "q", keys[:1], [ViewpointObjects(np.ones((2, 3)), np.zeros(2), np.zeros(2),
                                                                       np.zeros(2))], "float32", {})
    assert not (tmp_path / "q" / "meta.json").exists() and not (tmp_path / "q" / "features.npy").exists()


def test_cli(built, objects, tmp_path, capsys):
    _, _, ckpt, _ = objects
    out = tmp_path / "store"
    assert main(["extract-objects", "--ckpt", str(ckpt), "--shards", str(built), "--split", "test", "-o", str(out),
                 "--workers", "0", "--batch-size", "8", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "object features of" in captured.out and "extract-objects" not in captured.err  # no progress bar
    store = ObjectStore(out)
    assert len(store) == len(ShardReader(built).keys("test"))
    rel = store.meta["checkpoint"]  # relative to the store: no absolute path in an output
    assert not os.path.isabs(rel) and (out / rel).resolve() == ckpt.resolve()
    assert main(["extract-objects", "--ckpt", str(tmp_path / "none.pt"), "--shards", str(built), "-o", "y"]) == 2
    assert "checkpoint not found" in capsys.readouterr().err


def test_class_id_minus_one_is_none_of_the_17_classes(tmp_path):
    """-1 (NOT_A_CLASS): an object of another category (--candidates bboxes); any other negative id is an error,
    when writing and when reading."""
    from bsg.features.objects import NOT_A_CLASS
    from m3d2.errors import FormatError

    assert NOT_A_CLASS == -1
    keys = [("s", "a")]

    def item(classes):
        n = len(classes)
        return ViewpointObjects(np.ones((n, 3)), np.arange(n), np.zeros((n, 2)), np.asarray(classes))

    write_object_store(tmp_path / "o", keys, [item([-1, 0, 16])], "float32", {})
    assert ObjectStore(tmp_path / "o").objects("s", "a")[2].tolist() == [-1, 0, 16]
    with pytest.raises(ValueError, match="object class id -2: expected >= 0 or -1"):
        write_object_store(tmp_path / "q", keys, [item([3, -2])], "float32", {})
    assert not (tmp_path / "q" / "meta.json").exists()
    np.save(tmp_path / "o" / "class_ids.npy", np.array([-1, -3, 0], np.int64))
    with pytest.raises(FormatError, match="class_ids"):
        ObjectStore(tmp_path / "o")
