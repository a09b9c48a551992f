"""The panoramic feature store: bsg extract-pano on the tiny build, its angles, nearest_view, DUET HDF5 reading."""

import importlib.util
import os
import pickle

import numpy as np
import pytest
import torch

from bsg.cli import main
from bsg.det.config import load_config, to_dict
from bsg.det.model import build_model
from bsg.features import BevStore, DuetPanoStore, PanoStore, nearest_view, open_pano_store, write_pano_store
from bsg.features.pano import duet_angles
from bsg.runtime.checkpoint import save_checkpoint
from bsg.writers.pano import build_image_encoder, extract_pano, resize_image
from m3d2.errors import InputError
from m3d2.io.conf import read_conf
from m3d2.io.images import color_image_name, read_color
from m3d2.io.layout import ScanPaths
from m3d2.shards import ShardReader


@pytest.fixture(scope="module")
def det_ckpt(tmp_path_factory):
    """An (untrained, seeded) det_tiny checkpoint: extraction only needs its backbone and data.image_size."""
    torch.manual_seed(0)
    cfg = load_config("det_tiny")
    path = tmp_path_factory.mktemp("det") / "best.pt"
    save_checkpoint(path, kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    return path


@pytest.fixture(scope="module")
def pano(built, det_ckpt, tmp_path_factory):
    torch.set_num_threads(1)
    reader = ShardReader(built)
    keys = reader.keys("val_unseen")
    encoder, size, backbone = build_image_encoder(str(det_ckpt), None)
    out = tmp_path_factory.mktemp("pano") / "store"
    extract_pano(encoder, reader.scans_root, keys, out, image_size=size, float16=False, batch_size=3, workers=0,
                 device="cpu", meta={"checkpoint": "det/best.pt", "backbone": backbone}, progress=False)
    return reader, keys, encoder, size, out


def test_pano_store_round_trip(pano):
    reader, keys, encoder, size, out = pano
    store = open_pano_store(out)
    assert isinstance(store, PanoStore) and len(store) == len(keys) and store.keys() == keys
    assert store.feature_shape == (18, 32) and isinstance(store.features, np.memmap)
    assert store.meta["bytes_per_viewpoint"] == 18 * 32 * 4 and store.meta["views"] == 18
    assert store.meta["checkpoint"] == "det/best.pt" and store.meta["backbone"] == "detector:cnn"
    assert store.meta["image_size"] == [48, 64]
    # the stored row is the global average of the backbone's map of each raw JPEG, in view order camera * 6 + yaw
    scan, vp = keys[1]
    images = [read_color(ScanPaths(reader.scans_root, scan).color_dir / color_image_name(vp, c, y))
              for c in range(3) for y in range(6)]
    x = torch.from_numpy(np.stack([resize_image(im, size) for im in images]).transpose(0, 3, 1, 2).copy())
    with torch.no_grad():
        expected = encoder(x).mean(dim=(2, 3)).numpy()
    np.testing.assert_allclose(store.get(scan, vp), expected, rtol=1e-5, atol=1e-6)
    assert (scan, vp) in store and ("nope", vp) not in store


def test_angles_follow_the_camera_poses(pano):
    reader, keys, _, _, out = pano
    store = PanoStore(out)
    for scan, vp in keys:
        a = np.rad2deg(store.angles(scan, vp).astype(np.float64))  # (18, 2)
        heading, elevation = a[:, 0].reshape(3, 6), a[:, 1].reshape(3, 6)
        steps = (np.diff(heading[1]) + 180) % 360 - 180
        np.testing.assert_allclose(np.abs(steps), 60, atol=1e-3)  # the horizontal views are 60 degrees apart
        assert len(set(np.sign(steps))) == 1
        np.testing.assert_allclose(heading, heading[[1, 1, 1]], atol=1e-3)  # the three pitches share a yaw
        np.testing.assert_allclose(elevation[1], 0, atol=1.0)  # horizontal (the rig may tilt slightly)
        assert (elevation[0] > 30).all() and (elevation[2] < -30).all()  # camera 0 looks up, camera 2 down
    # independent of the module: an OpenGL camera looks down its -z; heading = atan2(dx, dy) (simulator)
    scan, vp = keys[0]
    line = read_conf(ScanPaths(reader.scans_root, scan).conf).by_color_name()[color_image_name(vp, 2, 4)]
    d = -line.cam_to_world[:3, 2]
    expected = [np.arctan2(d[0], d[1]), np.arctan2(d[2], np.hypot(d[0], d[1]))]
    np.testing.assert_allclose(store.angles(scan, vp)[2 * 6 + 4], expected, atol=1e-6)


def test_same_inputs_same_bytes(pano, det_ckpt, tmp_path):
    reader, keys, _, _, _ = pano
    for name in ("a", "b"):
        encoder, size, _ = build_image_encoder(str(det_ckpt), None)
        extract_pano(encoder, reader.scans_root, keys[:2], tmp_path / name, image_size=size, float16=True,
                     batch_size=2, workers=0, device="cpu", meta={}, progress=False)
    for f in ("features.npy", "angles.npy", "index.parquet", "meta.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    assert PanoStore(tmp_path / "a").features.dtype == np.float16


def test_nearest_view_hand_made():
    d = np.deg2rad
    views = d(np.array([[0, 0], [90, 0], [180, 0], [270, 0], [0, 90]], dtype=float))
    dirs = d(np.array([[10, 0], [100, 5], [-170, 0], [350, -10], [45, 80], [-95, 20]], dtype=float))
    assert nearest_view(views, dirs).tolist() == [0, 1, 2, 0, 4, 3]
    # DUET table: (31, -29) is view 1 (30, -30); (185, 2) is view 12 + 6; (-1, 44) is view 24 (0, 30)
    assert nearest_view(duet_angles(), d(np.array([[31, -29], [185, 2], [-1, 44]]))).tolist() == [1, 18, 24]
    assert nearest_view(views, np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError, match="nearest_view"):
        nearest_view(views[:, :1], dirs)


def test_duet_table():
    a = np.rad2deg(duet_angles().astype(np.float64))
    assert a.shape == (36, 2)
    np.testing.assert_allclose(a[[0, 1, 13, 35]], [[0, -30], [30, -30], [30, 0], [330, 30]], atol=1e-4)


def test_duet_hdf5(tmp_path):
    h5py = pytest.importorskip("h5py", reason="h5py is not installed (pip install '.[h5]')")
    rng = np.random.default_rng(0)
    data = {"0kkJ3NM9qJC_vp1": rng.normal(size=(36, 10)).astype(np.float32),
            "0kkJ3NM9qJC_vp2": rng.normal(size=(36, 10)).astype(np.float32)}
    path = tmp_path / "feats.hdf5"
    with h5py.File(path, "w") as f:
        for k, v in data.items():
            f.create_dataset(k, data=v)
    store = open_pano_store(path)
    assert isinstance(store, DuetPanoStore) and len(store) == 2 and store.feature_shape == (36, 10)
    assert set(store.keys()) == {("0kkJ3NM9qJC", "vp1"), ("0kkJ3NM9qJC", "vp2")}
    assert ("0kkJ3NM9qJC", "vp2") in store and ("0kkJ3NM9qJC", "vp3") not in store
    np.testing.assert_array_equal(store.get("0kkJ3NM9qJC", "vp2"), data["0kkJ3NM9qJC_vp2"])
    np.testing.assert_array_equal(store.angles("0kkJ3NM9qJC", "vp1"), duet_angles())
    with pytest.raises(InputError, match="no DUET features for scan/viewpoint 0kkJ3NM9qJC/vp3"):
        store.get("0kkJ3NM9qJC", "vp3")
    with pytest.raises(InputError, match="vp3"):
        store.angles("0kkJ3NM9qJC", "vp3")
    clone = pickle.loads(pickle.dumps(store))  # DataLoader workers: the open file does not travel
    np.testing.assert_array_equal(clone.get("0kkJ3NM9qJC", "vp1"), data["0kkJ3NM9qJC_vp1"])
    narrow = DuetPanoStore(path, dim=4)
    assert narrow.feature_shape == (36, 4)
    np.testing.assert_array_equal(narrow.get("0kkJ3NM9qJC", "vp1"), data["0kkJ3NM9qJC_vp1"][:, :4])
    store.close()
    with h5py.File(tmp_path / "bad.h5", "w") as f:
        f.create_dataset("0kkJ3NM9qJC_vp1", data=np.zeros((18, 4)))
    with pytest.raises(Exception, match=r"0kkJ3NM9qJC_vp1.*expected shape \(36, D\)"):
        DuetPanoStore(tmp_path / "bad.h5")


def test_store_errors(tmp_path):
    keys = [("s", "a"), ("s", "b")]
    write_pano_store(tmp_path / "p", keys, [np.ones((2, 18, 4))], np.zeros((2, 18, 2)), "float16", {})
    store = PanoStore(tmp_path / "p")
    np.testing.assert_array_equal(store.get("s", "b"), np.ones((18, 4), np.float16))
    with pytest.raises(InputError, match="no panoramic features for scan/viewpoint s/c"):
        store.get("s", "c")
    with pytest.raises(InputError, match="s/c"):
        store.angles("s", "c")
    with pytest.raises(InputError, match="not a BEV store"):  # the base store checks its files first
        BevStore(tmp_path / "p")
    from bsg.features import write_bev_store

    write_bev_store(tmp_path / "b", keys, [np.ones((2, 4, 3))], np.zeros((4, 2)), "float32", {})
    with pytest.raises(InputError, match="kind bev, expected kind pano"):
        PanoStore(tmp_path / "b")
    (tmp_path / "p" / "angles.npy").unlink()
    with pytest.raises(InputError, match="missing angles.npy"):
        PanoStore(tmp_path / "p")
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(InputError, match="not a panoramic store"):
        open_pano_store(tmp_path / "x.txt")
    with pytest.raises(ValueError, match=r"pano batch of shape \(2, 18, 4\), expected \(b, 6, D\)"):
        write_pano_store(tmp_path / "q", keys, [np.ones((2, 18, 4))], np.zeros((2, 6, 2)), "float32", {})


def test_cli(built, det_ckpt, tmp_path, capsys):
    out = tmp_path / "store"
    assert main(["extract-pano", "--ckpt", str(det_ckpt), "--shards", str(built), "--split", "test", "-o", str(out),
                 "--workers", "0", "--float16", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "extract-pano" not in captured.err  # no progress bar
    store = PanoStore(out)
    assert store.meta["split"] == "test"
    ckpt = store.meta["checkpoint"]  # relative to the store: no absolute path in an output
    assert not os.path.isabs(ckpt) and (out / ckpt).resolve() == det_ckpt.resolve()
    assert "(18 x 32, 1296 B each with the angles)" in captured.out  # float16: 18 * 32 * 2 + 144 B
    assert main(["extract-pano", "--ckpt", str(det_ckpt), "--shards", str(tmp_path / "none"), "-o", "x"]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["extract-pano", "--shards", str(built), "-o", "x"]) == 2
    assert "--ckpt" in capsys.readouterr().err
    if importlib.util.find_spec("timm") is None:
        assert main(["extract-pano", "--timm", "resnet18", "--shards", str(built), "-o", "x"]) == 2
        assert "pip install '.[timm]'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
