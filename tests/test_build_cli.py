"""``m3d2 build`` end to end: layout, readers, determinism, resume, failures, config checks, executors."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest
from build_fixtures import build, config_for, copy_world, run_scan_or_die

import m3d2.builder.scan as scan_module
from m3d2.builder.config import RunOptions
from m3d2.builder.runner import run_build
from m3d2.cli import main
from m3d2.errors import InputError
from m3d2.io.house import read_house
from m3d2.io.layout import WorldPaths
from m3d2.shards.schema import SCHEMAS, TABLES


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def scans_of(world: Path) -> list[str]:
    return sorted(p.name for p in WorldPaths(world).scans_root.iterdir())


def test_layout_and_readers(built, build_world):
    manifest = json.loads((built / "manifest.json").read_text())
    assert manifest["complete"] and manifest["totals"]["scans_ok"] == 3
    splits = {e["split"] for e in manifest["scans"].values()}
    assert splits == {"train", "val_unseen", "test"}
    for table in TABLES:
        dataset = ds.dataset(built / table, format="parquet", partitioning="hive")
        for field in SCHEMAS[table]:
            assert dataset.schema.field(field.name).type == field.type
        assert dataset.schema.field("split").type == "string"
        assert sorted(Path(f).name for f in dataset.files) == sorted(f"{s}.parquet" for s in scans_of(build_world))
    boxes = pd.read_parquet(built / "boxes")
    assert set(boxes["split"].astype(str)) == splits and len(boxes) == manifest["totals"]["boxes"]
    n = duckdb.sql(f"select count(*) from read_parquet('{built}/boxes/*/*.parquet', hive_partitioning = true) "
                   "where split = 'train'").fetchall()[0][0]
    assert n == (boxes["split"] == "train").sum()
    vps = pd.read_parquet(built / "viewpoints")
    assert (vps["num_boxes"] == 0).sum() >= 0 and vps["num_boxes"].sum() == len(boxes)
    assert set(vps["viewpoint"]) >= set(boxes["viewpoint"])
    for scan in scans_of(build_world):
        assert (built / "mcap" / f"{scan}.mcap").stat().st_size > 0


def test_viewpoints_are_the_included_connectivity_nodes(built, build_world):
    from m3d2.io.connectivity import read_connectivity

    vps = pd.read_parquet(built / "viewpoints")
    paths = WorldPaths(build_world)
    for scan in scans_of(build_world):
        nodes = read_connectivity(paths.connectivity(scan))
        got = vps.loc[vps["scan"] == scan].sort_values("index")
        assert got["viewpoint"].tolist() == sorted(n.image_id for n in nodes if n.included)
        house = {p.name: p.position for p in read_house(paths.scan(scan).house).panoramas}
        np.testing.assert_array_equal(got[["x", "y", "z"]].to_numpy(), [house[v] for v in got["viewpoint"]])
        height = {n.image_id: n.height for n in nodes}
        np.testing.assert_array_equal(got["height"], [height[v] for v in got["viewpoint"]])


def test_without_connectivity_all_panoramas(build_world, tmp_path):
    out = tmp_path / "out"
    cfg = dataclasses.replace(config_for(build_world), connectivity=None)
    scan = scans_of(build_world)[0]
    run_build(cfg, RunOptions(out=str(out), scan_ids=(scan,), progress=False))
    vps = pd.read_parquet(out / "viewpoints")
    house = read_house(WorldPaths(build_world).scan(scan).house)
    assert sorted(vps["viewpoint"]) == sorted(p.name for p in house.panoramas)
    assert vps["height"].isna().all()


def test_same_inputs_same_bytes_any_worker_count(built, build_world, tmp_path):
    """A second build in another folder, with 2 worker processes, gives byte-identical files."""
    build(build_world, tmp_path / "two", workers=2)
    assert tree_bytes(tmp_path / "two") == tree_bytes(built)


def test_rerun_reuses_and_a_killed_build_resumes_to_the_same_bytes(built, build_world, tmp_path, monkeypatch):
    out = tmp_path / "out"
    calls = []
    real = scan_module.annotate

    def dies_on_the_second_scan(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # a kill: not a data problem, nothing is caught
        return real(*args, **kwargs)

    monkeypatch.setattr(scan_module, "annotate", dies_on_the_second_scan)
    with pytest.raises(KeyboardInterrupt):
        build(build_world, out)
    partial = json.loads((out / "manifest.json").read_text())
    assert len(partial["scans"]) == 1
    assert not list(out.rglob(".*.tmp")), "no temporary files are left behind"
    monkeypatch.setattr(scan_module, "annotate", real)
    result = build(build_world, out)
    assert len(result["run"]["reused"]) == 1 and len(result["run"]["built"]) == 2
    assert tree_bytes(out) == tree_bytes(built)
    again = build(build_world, out)
    assert len(again["run"]["reused"]) == 3 and not again["run"]["built"]


def test_changed_input_or_output_rebuilds_that_scan(built, build_world, tmp_path):
    world = copy_world(build_world, tmp_path / "world")
    out = tmp_path / "out"
    shutil.copytree(built, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"] = config_for(world).to_dict()  # the copy lives elsewhere
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    scans = scans_of(world)
    conn = WorldPaths(world).connectivity(scans[0])
    conn.write_text(conn.read_text() + "\n")  # same content, different bytes
    (out / "mcap" / f"{scans[1]}.mcap").write_bytes(b"garbage")
    result = build(world, out)
    assert sorted(result["run"]["built"]) == sorted(scans[:2]) and result["run"]["reused"] == [scans[2]]
    assert (out / "mcap" / f"{scans[1]}.mcap").read_bytes() == (built / "mcap" / f"{scans[1]}.mcap").read_bytes()


@pytest.mark.timeout(120)  # a safety net: the pool's shutdown is bounded (m3d2.builder.lifeline.stop_pool)
def test_a_dead_worker_fails_its_scan_and_the_build_goes_on(build_world, tmp_path, monkeypatch):
    import m3d2.builder.runner as runner

    monkeypatch.setattr(runner, "run_scan", run_scan_or_die)
    result = build(build_world, tmp_path / "out", workers=2)
    failed = {s: e["reason"] for s, e in result["scans"].items() if e["status"] != "ok"}
    dead = next(s for s, e in result["scans"].items() if e["split"] == "val_unseen")
    assert "worker process died" in failed[dead] and not result["complete"]
    monkeypatch.undo()
    again = build(build_world, tmp_path / "out")
    assert again["complete"] and dead in again["run"]["built"]


def test_failing_scans_are_reported_and_the_others_finish(build_world, tmp_path, capsys):
    world = copy_world(build_world, tmp_path / "world")
    paths = WorldPaths(world)
    bad_image, bad_house, good = scans_of(world)
    sp = paths.scan(bad_image)
    victim = sorted(sp.color_dir.glob("*_i1_3.jpg"))[0]
    victim.unlink()
    house = paths.scan(bad_house).house
    lines = house.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("O "))
    lines[k] = lines[k].replace("O ", "O x", 1)
    house.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    code = main(["build", "--scans", str(paths.scans_root), "--out", str(out), "--quiet", "--workers", "1"])
    assert code == 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scans"][good]["status"] == "ok" and not manifest["complete"]
    reason = manifest["scans"][bad_image]["reason"]
    assert victim.name in reason and "missing" in reason
    assert f"{house}:{k + 1}" in manifest["scans"][bad_house]["reason"]
    assert not list(out.glob(f"*/split=*/{bad_image}.parquet")) and not (out / "mcap" / f"{bad_image}.mcap").exists()
    text = capsys.readouterr().out
    assert f"failed scan {bad_image}" in text and victim.name in text
    # fixing the input and rerunning builds only the failed scans
    shutil.copy(build_world / victim.relative_to(world), victim)
    result = build(world, out)
    assert result["run"]["built"] == [bad_image] and result["run"]["reused"] == [good]


def test_a_jpeg_of_the_wrong_size_fails_the_scan(build_world, tmp_path):
    import cv2

    world = copy_world(build_world, tmp_path / "world")
    scan = scans_of(world)[0]
    victim = sorted(WorldPaths(world).scan(scan).color_dir.glob("*_i1_0.jpg"))[0]
    cv2.imwrite(str(victim), np.zeros((10, 12, 3), np.uint8))
    result = build(world, tmp_path / "out")
    assert "image size" in result["scans"][scan]["reason"] and "12x10" in result["scans"][scan]["reason"]


def test_config_checks(built, build_world, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(built, out)
    with pytest.raises(InputError, match="another config.*box_source"):
        build(build_world, out, box_source="house")
    result = run_build(config_for(build_world, box_source="house"),
                       RunOptions(out=str(out), overwrite=True, progress=False))
    assert result["complete"] and len(result["run"]["built"]) == 3
    assert json.loads((out / "manifest.json").read_text())["config"]["box_source"] == "house"
    with pytest.raises(InputError, match="max-distance"):
        config_for(build_world, max_distance=-1.0)


def test_scan_selection_and_splits(build_world, tmp_path):
    world = copy_world(build_world, tmp_path / "world")
    scans = scans_of(world)
    split_file = next(p for p in (world / "splits").glob("*.txt") if scans[0] in p.read_text())
    split_file.write_text(split_file.read_text().replace(scans[0] + "\n", ""))
    with pytest.raises(InputError, match=f"scan {scans[0]} is in no split"):
        build(world, tmp_path / "out")
    cfg = config_for(world)
    result = run_build(cfg, RunOptions(out=str(tmp_path / "out"), scan_ids=(scans[1],), progress=False))
    assert list(result["scans"]) == [scans[1]]
    with pytest.raises(InputError, match="not a folder"):
        run_build(cfg, RunOptions(out=str(tmp_path / "o2"), scan_ids=("nosuchscan00",), progress=False))


def test_max_distance_drops_far_boxes(build_world, built, tmp_path):
    scan = scans_of(build_world)[0]
    out = tmp_path / "out"
    run_build(config_for(build_world, max_distance=3.0), RunOptions(out=str(out), scan_ids=(scan,), progress=False))
    near = pd.read_parquet(out / "boxes")
    full = pd.read_parquet(built / "boxes")
    full = full[full["scan"] == scan]
    assert near["distance"].max() <= 3.0 and len(near) == (full["distance"] <= 3.0).sum() < len(full)


def test_cli_errors_and_missing_ray(build_world, tmp_path, monkeypatch, capsys):
    assert main(["build", "--scans", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "not a folder" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    code = main(["build", "--scans", str(WorldPaths(build_world).scans_root), "--out", str(tmp_path / "o"),
                 "--executor", "ray", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "pip install ray" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_ray_local_mode_gives_the_same_bytes(built, build_world, tmp_path):
    ray = pytest.importorskip("ray")
    try:
        result = run_build(config_for(build_world), RunOptions(out=str(tmp_path / "ray"), workers=2, executor="ray",
                                                               progress=False))
    finally:
        ray.shutdown()
    assert result["complete"]
    assert tree_bytes(tmp_path / "ray") == tree_bytes(built)


def test_a_folder_named_m3d2_where_the_build_runs_does_not_shadow_the_package(build_world, tmp_path):
    """``m3d2 build --out m3d2 --workers 2`` in the folder that holds the output: the workers import the package,
    not the output folder (Python 3.11's fork server puts its working directory first on its path)."""
    script = Path(sys.executable).with_name("m3d2")
    if not script.exists():
        pytest.skip("no m3d2 console script next to this interpreter")
    (tmp_path / "m3d2").mkdir()
    scans = str(WorldPaths(build_world).scans_root)
    done = subprocess.run([str(script), "build", "--scans", scans, "--out", "m3d2", "--workers", "2", "--quiet"],
                          cwd=tmp_path, capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    manifest = json.loads((tmp_path / "m3d2" / "manifest.json").read_text())
    assert manifest["complete"] and manifest["totals"]["scans_ok"] == 3
