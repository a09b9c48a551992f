"""bsg extract-objects --candidates bboxes: every object BBoxes.json lists at a viewpoint, boxed from its .house."""

import json
import os

import numpy as np
import pytest
import torch
from build_fixtures import build

from bsg.cli import main
from bsg.det.config import load_config, to_dict
from bsg.det.model import build_model
from bsg.features import ObjectStore
from bsg.runtime.checkpoint import save_checkpoint
from bsg.writers.objects import ObjectViews, bboxes_candidates
from m3d2.annotations import class_by_mpcat40
from m3d2.errors import InputError
from m3d2.io.house import read_house
from m3d2.io.layout import ScanPaths
from m3d2.io.tasks import read_bboxes
from m3d2.shards import ShardReader

ARRAYS = ("features", "offsets", "object_ids", "angles", "class_ids")


@pytest.fixture(scope="module")
def house_built(tiny_world, tmp_path_factory):
    """The tiny world built with --box-source house: its boxes are the .house O-line boxes, as bboxes' are."""
    out = tmp_path_factory.mktemp("built_house") / "out"
    build(tiny_world, out, box_source="house")
    return out


@pytest.fixture(scope="module")
def stores(tiny_world, house_built, tmp_path_factory):
    """Object stores of every viewpoint of ``house_built``: ``build`` (the default), ``bboxes`` (from --data)."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("bboxes_stores")
    cfg = load_config("det_tiny")
    save_checkpoint(root / "best.pt", kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    common = [
        "extract-objects",
        "--ckpt",
        str(root / "best.pt"),
        "--shards",
        str(house_built),
        "--workers",
        "0",
        "--batch-size",
        "8",
    ]
    assert main([*common, "-o", str(root / "default")]) == 0
    assert main([*common, "-o", str(root / "build"), "--candidates", "build"]) == 0
    assert main([*common, "-o", str(root / "bboxes"), "--candidates", "bboxes", "--data", str(tiny_world)]) == 0
    return root, common


def _house_classes(reader, scan):
    """{objId: class id the builder gives it, -1 outside the 17 classes} of the scan's .house file."""
    house, classes = read_house(ScanPaths(reader.scans_root, scan).house), class_by_mpcat40()
    out = {}
    for obj in house.objects:
        cat = house.object_category(obj)
        info = classes.get(cat.mpcat40_index) if cat is not None else None
        out[obj.index] = -1 if info is None else info.class_id
    return out


def test_candidates_are_every_bboxes_object(tiny_world, house_built, stores):
    root, _ = stores
    store, reader = ObjectStore(root / "bboxes"), ShardReader(house_built)
    bboxes = read_bboxes(tiny_world / "tasks" / "BBoxes.json")
    assert store.keys() == reader.keys()
    assert store.meta["candidates"] == "bboxes" and not os.path.isabs(store.meta["bboxes"])  # relative to the store
    assert (root / "bboxes" / store.meta["bboxes"]).resolve() == (tiny_world / "tasks" / "BBoxes.json").resolve()
    total, per_scan = 0, {}
    for scan, vp in store.keys():
        ids, angles, classes = store.objects(scan, vp)
        assert ids.tolist() == sorted(bboxes.get((scan, vp), {}))  # objId ascending, nothing else
        if scan not in per_scan:
            per_scan[scan] = _house_classes(reader, scan)
        assert classes.tolist() == [per_scan[scan][o] for o in ids.tolist()]
        assert np.isfinite(store.get(scan, vp)).all() and angles.shape == (len(ids), 2)
        total += len(ids)
    assert total == store.meta["objects"] == sum(len(v) for k, v in bboxes.items() if k in store)
    classes = np.asarray(store.class_ids)
    assert (classes == -1).any() and (classes >= 0).any() and classes.min() == -1  # other categories kept
    # the build's candidates are a subset of the 17 classes only
    assert np.asarray(ObjectStore(root / "build").class_ids).min() >= 0


def test_boxes_are_the_builders_boxes_in_the_same_ego_frame(tiny_world, house_built, stores):
    """For the objects both have at a viewpoint: the same ego box (centre, size, yaw) as the build's boxes table,
    the same class id, and in the stores the same angles."""
    root, _ = stores
    reader = ShardReader(house_built)
    keys = reader.keys()
    cands = bboxes_candidates(read_bboxes(tiny_world / "tasks" / "BBoxes.json"), keys, reader.scans_root, "x")
    views = ObjectViews(reader, keys, (24, 32), cands)
    built, listed = ObjectStore(root / "build"), ObjectStore(root / "bboxes")
    checked = 0
    for i, key in enumerate(keys):
        item, s = views[i], reader.sample(*key, images=False)
        assert item["boxes"].shape == (len(item["object_ids"]), 7) and not item["visible_cams"].any()
        ours = {o: n for n, o in enumerate(item["object_ids"].tolist())}
        both = [(ours[o], n) for n, o in enumerate(s.object_ids.tolist()) if o in ours]
        if not both:
            continue
        a, b = np.array(both).T
        np.testing.assert_allclose(item["boxes"][a], s.boxes[b], atol=1e-6, rtol=0)
        np.testing.assert_array_equal(item["class_ids"][a], s.class_ids[b])
        np.testing.assert_allclose(listed.objects(*key)[1][a], built.objects(*key)[1][b], atol=1e-6, rtol=0)
        checked += len(both)
    assert checked >= 20


def test_default_is_build_and_unchanged(house_built, stores):
    """--candidates build (the default) writes the build's boxes, the same bytes with or without the option."""
    root, _ = stores
    for name in (*(f"{a}.npy" for a in ARRAYS), "index.parquet"):
        assert (root / "default" / name).read_bytes() == (root / "build" / name).read_bytes(), name
    meta = json.loads((root / "default" / "meta.json").read_text())
    assert meta["candidates"] == "build" and "bboxes" not in meta
    store, reader = ObjectStore(root / "default"), ShardReader(house_built)
    for key in reader.keys():
        s = reader.sample(*key, images=False)
        ids, _, classes = store.objects(*key)
        assert ids.tolist() == s.object_ids.tolist() and classes.tolist() == s.class_ids.tolist()


def test_missing_object_and_option_errors(tiny_world, house_built, stores, tmp_path, capsys):
    root, common = stores
    data = json.loads((tiny_world / "tasks" / "BBoxes.json").read_text())
    key = sorted(data)[0]
    data[key]["99999"] = {"name": "ghost", "visible_pos": [3], "bbox2d": [[0, 0, 1, 1]]}
    bad = tmp_path / "BBoxes.json"
    bad.write_text(json.dumps(data))
    scan = key[:11]
    assert main([*common, "-o", str(tmp_path / "o"), "--candidates", "bboxes", "--bboxes", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and "objId 99999" in err and f"scan {scan}" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o" / "meta.json").exists()
    with pytest.raises(InputError, match=f"objId 99999 listed at {key} is not an object of scan {scan}"):
        bboxes_candidates(read_bboxes(bad), [(scan, key[12:])], ShardReader(house_built).scans_root, bad)
    for extra, message in (
        (["--candidates", "bboxes"], "needs --data WORLD or --bboxes PATH"),
        (["--data", str(tiny_world)], "only with --candidates bboxes"),
        (["--candidates", "bboxes", "--data", str(tiny_world), "--bboxes", str(bad)], "not both"),
        (["--candidates", "bboxes", "--bboxes", str(tmp_path / "none.json")], "missing"),
    ):
        assert main([*common, "-o", str(tmp_path / "o"), *extra]) == 2
        assert message in capsys.readouterr().err
