"""A build moves: the manifest stores its folders relative to the build folder, readers take ``--scans``."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from build_fixtures import build

from bsg.cli import main as bsg_main
from m3d2.cli import main as m3d2_main
from m3d2.errors import InputError
from m3d2.shards import ShardReader

ONE_STEP = ["--config", "det_tiny", "--no-progress", "--set", "train.max_steps=1", "--set", "train.eval_every=1000",
            "--set", "train.ckpt_every=1000", "--set", "train.log_every=1"]


def _strings(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v)
    elif isinstance(value, str):
        yield value


@pytest.fixture(scope="module")
def moved(build_world, tmp_path_factory):
    """A world and its build made in one folder, then the folder renamed: ``(new folder, old folder)``."""
    base = tmp_path_factory.mktemp("move")
    old, new = base / "machine_a", base / "machine_b"
    shutil.copytree(build_world, old / "world")
    build(old / "world", old / "m3d2")
    shutil.move(old, new)
    return new, old


def test_manifest_holds_no_absolute_path(moved):
    new, old = moved
    manifest = json.loads((new / "m3d2" / "manifest.json").read_text())
    assert manifest["config"]["scans"] == "../world/v1/scans"
    assert manifest["config"]["connectivity"] == "../world/connectivity"
    assert not [s for s in _strings(manifest) if s.startswith("/") or str(old) in s]


def test_a_world_moved_with_its_build_reads_trains_and_resumes(moved, built, tmp_path):
    new, old = moved
    assert not old.exists()
    reader = ShardReader(new / "m3d2")
    key = reader.keys("train", min_boxes=1)[0]
    np.testing.assert_array_equal(reader.sample(*key).images, ShardReader(built).sample(*key).images)
    assert bsg_main(["train-det", "--shards", str(new / "m3d2"), "--out", str(tmp_path / "run"), *ONE_STEP]) == 0
    assert (tmp_path / "run" / "last.pt").is_file()
    # the builder sees the same (moved) config: every scan is up to date
    result = build(new / "world", new / "m3d2")
    assert not result["run"]["built"] and len(result["run"]["reused"]) == 3
    assert m3d2_main(["validate", str(new / "m3d2"), "--inputs"]) == 0


def test_a_build_moved_alone_needs_scans(moved, tmp_path, capsys):
    new, _ = moved
    shards = tmp_path / "elsewhere" / "m3d2"
    shutil.copytree(new / "m3d2", shards)
    scans = new / "world" / "v1" / "scans"
    key = ShardReader(shards).keys("train", min_boxes=1)[0]
    with pytest.raises(InputError, match="--scans DIR"):
        ShardReader(shards).sample(*key)
    assert ShardReader(shards, scans_root=scans).sample(*key).images.shape[0] == 6
    assert bsg_main(["train-det", "--shards", str(shards), "--out", str(tmp_path / "no"), *ONE_STEP]) == 2
    assert "not found" in capsys.readouterr().err.splitlines()[-1]
    run = tmp_path / "run"
    assert bsg_main(["train-det", "--shards", str(shards), "--scans", str(scans), "--out", str(run), *ONE_STEP]) == 0
    assert (run / "last.pt").is_file()
    assert bsg_main(["predict", "--ckpt", str(run / "last.pt"), "--shards", str(shards), "--scans", str(scans),
                     "--split", "train", "--workers", "0", "-o", str(tmp_path / "p.parquet")]) == 0
