"""The real-size benchmark generator (bench/realsize.py) at tiny parameters: a valid raw scan the builder accepts."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from m3d2.builder.boxes import object_boxes
from m3d2.cli import main
from m3d2.io.house import read_house
from m3d2.io.images import image_header
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import read_house_ply

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from realsize import RealSizeConfig, realsize_world, subdivide  # noqa: E402

TINY = RealSizeConfig(plan="small", render_width=32, render_height=26, width=96, height=80, min_faces=12_000)


@pytest.fixture(scope="module")
def tiny_realsize(tmp_path_factory) -> Path:
    return realsize_world(1, TINY, tmp_path_factory.mktemp("realsize"), progress=False)


def test_subdivide_keeps_surface_and_boxes(tiny_realsize):
    sp = WorldPaths(tiny_realsize).scan(next(WorldPaths(tiny_realsize).scans_root.iterdir()).name)
    house, mesh = read_house(sp.house), read_house_ply(sp.ply)
    assert mesh.num_faces >= TINY.min_faces
    finer = subdivide(mesh, 2 * mesh.num_faces)
    assert finer.num_faces >= 2 * mesh.num_faces
    tri = finer.vertices[finer.faces].astype(np.float64)
    tri0 = mesh.vertices[mesh.faces].astype(np.float64)

    def area(t):
        return np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()

    assert area(tri) == pytest.approx(area(tri0), rel=1e-5)
    a, b = object_boxes(house, mesh), object_boxes(house, finer)
    np.testing.assert_array_equal(a.object_ids, b.object_ids)
    np.testing.assert_allclose(a.boxes, b.boxes, atol=1e-4)


def test_tiny_realsize_scan_builds_and_validates(tiny_realsize, tmp_path, capsys):
    paths = WorldPaths(tiny_realsize)
    scan = next(paths.scans_root.iterdir()).name
    house = read_house(paths.scan(scan).house)
    assert {(im.width, im.height) for im in house.images} == {(TINY.width, TINY.height)}
    first = house.images[0]
    color = paths.scan(scan).color_dir / f"{first.name}_i{first.camera}_{first.yaw}.jpg"
    assert image_header(color, color.read_bytes()) == ("JPEG", (TINY.width, TINY.height))
    assert main(["check", str(paths.scans_root), "--quiet"]) == 0
    out = tmp_path / "out"
    assert main(["build", "--scans", str(paths.scans_root), "--out", str(out), "--quiet", "--with-depth"]) == 0
    assert main(["validate", str(out), "--inputs"]) == 0
    assert "ok:" in capsys.readouterr().out
    # a second call finds the cached world; a world that repeats the house under a second scan id builds too
    assert realsize_world(1, TINY, tiny_realsize.parent, progress=False) == tiny_realsize
    twice = WorldPaths(realsize_world(2, TINY, tiny_realsize.parent, progress=False, distinct=1))
    scans = sorted(p.name for p in twice.scans_root.iterdir())
    assert len(scans) == 2 and read_house(twice.scan(scans[1]).house).name == scans[1]
    out2 = tmp_path / "out2"
    assert main(["build", "--scans", str(twice.scans_root), "--out", str(out2), "--quiet", "--workers", "2"]) == 0
    assert main(["validate", str(out2)]) == 0
