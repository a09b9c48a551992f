"""Tests for m3d2.io.conf: exact round trips, per-block intrinsics and malformed camera files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from m3d2.errors import FormatError, InputError
from m3d2.geometry import opengl_to_opencv
from m3d2.io.conf import CameraConf, ConfScan, format_conf, read_conf, write_conf
from m3d2.io.images import color_image_name, depth_image_name

DATA = Path(__file__).parent / "data" / "malformed"


def make_conf() -> CameraConf:
    """Two panoramas x 3 cameras x 2 yaws; each camera its own K, scans ordered camera-major per panorama
    (like real files), so K changes every 2 scans."""
    rng = np.random.default_rng(0)
    Ks = [np.array([[1076.0 + c + 0.1, 0.0, 629.5 + c / 3], [0.0, 1077.0 - c, 513.25], [0.0, 0.0, 1.0]])
          for c in range(3)]
    scans = []
    for pano in ("pano0", "pano1"):
        for cam in range(3):
            for yaw in range(2):
                pose = np.eye(4)
                q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
                pose[:3, :3], pose[:3, 3] = q, rng.normal(size=3)
                scans.append(ConfScan(depth_image_name(pano, cam, yaw), color_image_name(pano, cam, yaw), Ks[cam],
                                      pose))
    return CameraConf(scans)


def test_round_trip_is_exact(tmp_path):
    conf = make_conf()
    write_conf(tmp_path / "s.conf", conf)
    back = read_conf(tmp_path / "s.conf")
    assert back == conf
    assert back.dataset == "matterport" and back.color_directory == "undistorted_color_images"
    write_conf(tmp_path / "t.conf", back)
    assert (tmp_path / "s.conf").read_bytes() == (tmp_path / "t.conf").read_bytes()


def test_intrinsics_written_before_each_block(tmp_path):
    text = format_conf(make_conf())
    lines = [line for line in text.split("\n") if line]
    assert lines[:4] == ["dataset matterport", "n_images 12", "depth_directory undistorted_depth_images",
                         "color_directory undistorted_color_images"]
    kinds = [line.split()[0] for line in lines[4:]]
    assert kinds == (["intrinsics_matrix", "scan", "scan"] * 6)
    first = lines[4].split()[1:]
    assert [float(t) for t in first] == [1076.1, 0.0, 629.5, 0.0, 1077.0, 513.25, 0.0, 0.0, 1.0]


def test_one_intrinsics_line_for_a_shared_k():
    conf = make_conf()
    K = conf.scans[0].K
    shared = CameraConf([ConfScan(s.depth_name, s.color_name, K, s.cam_to_world) for s in conf.scans])
    assert format_conf(shared).count("intrinsics_matrix") == 1


def test_each_intrinsics_applies_to_the_scans_after_it(tmp_path):
    text = ("dataset matterport\nn_images 3\ndepth_directory d\ncolor_directory c\n"
            "intrinsics_matrix 100 0 50  0 200 40  0 0 1\n"
            "scan a_d1_0.png a_i1_0.jpg 1 0 0 1  0 1 0 2  0 0 1 3  0 0 0 1\n"
            "scan a_d1_1.png a_i1_1.jpg 1 0 0 0  0 1 0 0  0 0 1 0  0 0 0 1\n"
            "\n"
            "intrinsics_matrix 300 0 60  0 300 70  0 0 1\n"
            "scan a_d2_0.png a_i2_0.jpg 0 -1 0 0  1 0 0 0  0 0 1 0  0 0 0 1\n")
    (tmp_path / "s.conf").write_text(text)
    conf = read_conf(tmp_path / "s.conf")
    assert [s.K[0, 0] for s in conf.scans] == [100.0, 100.0, 300.0]
    assert conf.scans[0].cam_to_world[:3, 3].tolist() == [1.0, 2.0, 3.0]
    assert conf.depth_directory == "d" and conf.color_directory == "c"
    by_name = conf.by_color_name()
    assert list(by_name) == ["a_i1_0.jpg", "a_i1_1.jpg", "a_i2_0.jpg"]
    assert by_name["a_i2_0.jpg"].depth_name == "a_d2_0.png"
    # stored exactly as in the file (OpenGL); geometry converts: the camera's forward axis is -z_gl = +z_cv
    cv = opengl_to_opencv(by_name["a_i1_0.jpg"].cam_to_world)
    np.testing.assert_array_equal(cv[:3, 2], [0.0, 0.0, -1.0])


def test_scan_constructor_validates():
    with pytest.raises(InputError):
        ConfScan("a b.png", "a.jpg", np.eye(3), np.eye(4))
    with pytest.raises(InputError):
        ConfScan("a.png", "a.jpg", np.eye(4), np.eye(4))
    with pytest.raises(InputError):
        ConfScan("a.png", "a.jpg", np.eye(3), np.full((4, 4), np.nan))
    with pytest.raises(InputError):
        CameraConf(["not a scan"])


GOOD = ("dataset matterport\nn_images 1\ndepth_directory d\ncolor_directory c\n"
        "intrinsics_matrix 100 0 50 0 200 40 0 0 1\n"
        "scan a_d1_0.png a_i1_0.jpg 1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1\n")


@pytest.mark.parametrize("old, new, line, field", [
    ("intrinsics_matrix 100 0 50 0 200 40 0 0 1", "intrinsics_matrix 100 0 50 0 200 40 0 0", 5,
     "intrinsics_matrix"),
    ("intrinsics_matrix 100 0 50", "intrinsics_matrix 100 zero 50", 5, "intrinsics_matrix"),
    ("intrinsics_matrix 100 0 50", "intrinsics_matrix nan 0 50", 5, "intrinsics_matrix"),
    ("40 0 0 1\n", "40 0 1 1\n", 5, "intrinsics_matrix"),
    ("0 0 1 3 0 0 0 1", "0 0 1 3 0 0 0", 6, "scan"),
    ("0 0 1 3 0 0 0 1", "0 0 1 inf 0 0 0 1", 6, "scan cam_to_world"),
    ("0 0 1 3 0 0 0 1", "0 0 1 3 0 0 1 1", 6, "scan cam_to_world"),
    ("n_images 1", "n_images 2", 2, "n_images"),
    ("n_images 1", "n_images one", 2, "n_images"),
    ("dataset matterport\n", "dataset matterport\nbogus 1\n", 2, "keyword"),
    ("dataset matterport", "dataset", 1, "dataset"),
    ("color_directory c\n", "color_directory c\ncolor_directory c\n", 5, "color_directory"),
    ("color_directory c\n", "", None, "color_directory"),
])
def test_malformed(tmp_path, old, new, line, field):
    assert old in GOOD
    (tmp_path / "s.conf").write_text(GOOD.replace(old, new))
    with pytest.raises(FormatError) as e:
        read_conf(tmp_path / "s.conf")
    assert (e.value.line, e.value.field) == (line, field)


def test_scan_before_intrinsics_message_is_one_line():
    with pytest.raises(FormatError) as e:
        read_conf(DATA / "scan_before_intrinsics.conf")
    msg = str(e.value)
    assert "\n" not in msg
    assert "scan_before_intrinsics.conf:6:" in msg and "'scan'" in msg and "intrinsics_matrix" in msg


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="missing"):
        read_conf(tmp_path / "none.conf")
