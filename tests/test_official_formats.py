"""Files shaped like the official distributions: REVERIE test split without path_id, the BBox/ folder, SPL."""

from __future__ import annotations

import json
import shutil

import numpy as np

from bsg.cli import main as bsg
from bsg.nav.data import load_episodes
from bsg.nav.metrics import score_path
from bsg.nav.world import NavWorld
from m3d2.cli import main as m3d2
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import read_bbox_dir, read_bboxes, read_reverie, write_reverie


def test_reverie_test_split_has_id_but_no_path_id(tiny_world, tmp_path):
    path = WorldPaths(tiny_world).task("REVERIE", "test")
    entries = json.loads(path.read_text())
    assert entries and all("path_id" not in e and e["id"] for e in entries)  # synth writes the official shape
    items = read_reverie(path)
    assert all(it.path_id is None for it in items)
    assert items[0].instr_ids == [f"{entries[0]['id']}_{j}" for j in range(len(entries[0]["instructions"]))]
    write_reverie(tmp_path / "REVERIE_test.json", items)  # round trip: still no path_id
    assert json.loads((tmp_path / "REVERIE_test.json").read_text()) == entries
    sub = tmp_path / "sub.json"
    assert bsg(["baseline", "--agent", "random", "--dataset", "reverie", "--split", "test", "--data",
                str(tiny_world), "-o", str(sub)]) == 0
    ids = {e["instr_id"] for e in json.loads(sub.read_text())}
    assert ids == {i for it in items for i in it.instr_ids}
    assert m3d2(["check", str(path), "--quiet"]) == 0


def _with_bbox_folder(world, dest):
    """A copy of the world's nav files with BBoxes.json replaced by the official BBox/ folder."""
    shutil.copytree(world / "connectivity", dest / "connectivity")
    shutil.copytree(world / "tasks", dest / "tasks")
    paths = WorldPaths(dest)
    data = json.loads(paths.bboxes.read_text())
    paths.bbox_dir.mkdir()
    for key, objects in data.items():
        (paths.bbox_dir / f"{key}.json").write_text(json.dumps({key[12:]: objects}))
    paths.bboxes.unlink()
    return dest


def test_bbox_folder_is_accepted_wherever_bboxes_json_is(tiny_world, tmp_path):
    copy = _with_bbox_folder(tiny_world, tmp_path / "w")
    assert read_bbox_dir(WorldPaths(copy).bbox_dir) == read_bboxes(WorldPaths(tiny_world).bboxes)
    for split in ("train", "val_unseen"):
        ours, official = (load_episodes(NavWorld(w), "reverie", split) for w in (tiny_world, copy))
        assert ours == official and any(ep.goal_viewpoints for ep in ours)
    assert m3d2(["check", str(WorldPaths(copy).bbox_dir), "--quiet"]) == 0
    sub = tmp_path / "sub.json"
    assert bsg(["baseline", "--agent", "shortest", "--dataset", "reverie", "--data", str(copy), "-o", str(sub)]) == 0
    assert bsg(["eval-nav", "--dataset", "reverie", "--data", str(copy), "--preds", str(sub)]) == 0


def test_spl_is_zero_when_the_reference_starts_at_its_goal():
    dist = np.array([[0.0, 2.0], [2.0, 0.0]])
    s = score_path(dist, [0], [0])  # start == goal: success, but the official SPL is 0
    assert s["sr"] == 1.0 and s["spl"] == 0.0 and s["ndtw"] == 1.0
    s = score_path(dist, [0, 1, 0], [0, 1, 0])  # a loop back to the start: L = d(start, goal) = 0
    assert s["sr"] == 1.0 and s["spl"] == 0.0
    assert score_path(dist, [0, 1], [0, 1])["spl"] == 1.0
