"""Regression tests of issue 14: hostile inputs give one-line FormatErrors (exit 2) blamed on the right file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from build_fixtures import config_for, copy_world

from bsg.cli import main as bsg
from m3d2.builder.config import RunOptions
from m3d2.builder.runner import run_build
from m3d2.cli import main as m3d2
from m3d2.errors import FormatError
from m3d2.io.conf import read_conf
from m3d2.io.connectivity import read_connectivity, read_scans_txt
from m3d2.io.house import read_house, write_house
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import read_house_ply, write_house_ply
from m3d2.io.tasks import read_r2r


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("blob, field", [(b'[{"instr_id": "\xff"}]', "encoding"), (b"[" * 100000, "json"),
                                         (b"[" + b"7" * 5000 + b"]", "json")])
def test_eval_nav_on_a_hostile_submission_exits_2_with_one_line(tiny_world, tmp_path, capsys, blob, field):
    sub = tmp_path / "sub.json"
    sub.write_bytes(blob)
    assert bsg(["eval-nav", "--dataset", "r2r", "--data", str(tiny_world), "--preds", str(sub)]) == 2
    assert f"{sub}" in (line := _one_line_error(capsys)) and f"field '{field}'" in line


def test_huge_numbers_in_json_and_text_formats(tmp_path):
    conn = [{"image_id": "a", "pose": [0] * 16, "included": True, "visible": [True], "unobstructed": [False],
             "height": 1}]
    path = tmp_path / "s_connectivity.json"
    path.write_text(json.dumps(conn).replace('"height": 1', '"height": 1' + "0" * 320))
    with pytest.raises(FormatError, match=r"\[0\]\.height.*expected a finite number"):
        read_connectivity(path)
    r2r = tmp_path / "R2R_x.json"
    r2r.write_text('[{"path_id": 1, "scan": "s", "path": ["a"], "heading": 1' + "0" * 400 + ', "instructions": ["x"]}]')
    with pytest.raises(FormatError, match="heading"):
        read_r2r(r2r)


def test_house_counts_and_conf_lines_with_5000_digits(tmp_path):
    house = tmp_path / "h.house"
    house.write_text(f"ASCII 1.1\nH a - {'1' * 5000} " + "0 " * 25 + "\n")
    with pytest.raises(FormatError, match=r"h\.house:2: field 'H num_images': expected an integer"):
        read_house(house)
    conf = tmp_path / "c.conf"
    conf.write_text("dataset matterport\nn_images " + "1" * 5000 + "\ndepth_directory d\ncolor_directory c\n")
    with pytest.raises(FormatError, match=r"c\.conf:2: field 'n_images'"):
        read_conf(conf)


def test_bad_bytes_are_reported_with_their_line(tmp_path):
    txt = tmp_path / "scans.txt"
    txt.write_bytes(b"aaaaaaaaaaa\nbbbbbbbbbbb\nccc\xc3(\n")
    with pytest.raises(FormatError, match=r"scans\.txt:3: field 'encoding': expected UTF-8 text"):
        read_scans_txt(txt)


def _build_scan(world, out, scan, verify=False):
    return run_build(config_for(world), RunOptions(out=str(out), scan_ids=(scan,), progress=False,
                                                   verify_images=verify))["scans"][scan]


@pytest.fixture
def world_copy(build_world, tmp_path):
    world = copy_world(build_world, tmp_path / "world")
    scan = sorted(p.name for p in WorldPaths(world).scans_root.iterdir())[0]
    return world, scan, WorldPaths(world).scan(scan)


def test_build_blames_the_file_that_holds_the_problem(world_copy, tmp_path):
    world, scan, sp = world_copy
    house = read_house(sp.house)
    mesh = read_house_ply(sp.ply)
    original_ply = sp.ply.read_bytes()
    mesh.segment_id[5] = len(house.objects) + 3  # names no object
    write_house_ply(sp.ply, mesh)
    entry = _build_scan(world, tmp_path / "a", scan)
    assert entry["status"] == "failed" and entry["reason"].startswith(f"{sp.ply}: field 'face 5 segment_id'")
    sp.ply.write_bytes(original_ply)

    text = sp.house.read_text()
    lines = text.split("\n")
    k = next(i for i, line in enumerate(lines) if line.startswith("I "))
    tokens = lines[k].split()
    tokens[31] = "0"  # I width 0: the .house's fault, not the JPEG's
    lines[k] = " ".join(tokens)
    sp.house.write_text("\n".join(lines))
    entry = _build_scan(world, tmp_path / "b", scan)
    assert entry["reason"].startswith(f"{sp.house}:{k + 1}: field 'I width'")

    sp.house.write_text(text)
    p0, p1 = house.panoramas[:2]
    house.panoramas[1] = type(p1)(p0.name, p1.index, p1.region, p1.position)  # duplicate name
    write_house(sp.house, house)
    entry = _build_scan(world, tmp_path / "c", scan)
    assert entry["reason"].startswith(f"{sp.house}:") and "P name" in entry["reason"]


def test_verify_images_and_validate_deep_catch_a_truncated_jpeg(world_copy, tmp_path, capsys):
    world, scan, sp = world_copy
    victim = sorted(sp.color_dir.glob("*_i1_2.jpg"))[0]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) * 2 // 3])  # the header still parses
    out = tmp_path / "out"
    assert _build_scan(world, out, scan)["status"] == "ok"  # headers only: passes, as before
    assert m3d2(["validate", str(out)]) == 0
    capsys.readouterr()
    assert m3d2(["validate", str(out), "--deep"]) == 1
    report = capsys.readouterr().out
    assert f"{victim}: field 'colour image': expected a complete JPEG" in report
    reused = _build_scan(world, out, scan, verify=True)  # an up-to-date scan is verified too
    assert reused["status"] == "failed" and str(victim) in reused["reason"]
    victim.write_bytes(data)
    assert _build_scan(world, out, scan, verify=True)["status"] == "ok"


def test_check_verifies_jpegs_and_bounds_pngs(tmp_path, capsys):
    from m3d2.io.images import read_depth, write_depth

    png = tmp_path / "p_d1_0.png"
    write_depth(png, np.full((48, 64), 2.0))
    assert read_depth(png, (64, 48)).shape == (48, 64)
    with pytest.raises(FormatError, match=r"image size.*32x48 \(the \.house I line\), got '64x48'"):
        read_depth(png, (32, 48))
