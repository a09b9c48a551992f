"""Tests for m3d2.io.images: names, depth PNG round trips and colour JPEGs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from m3d2.errors import FormatError, InputError
from m3d2.io.images import (
    DEPTH_UNITS_PER_METRE,
    color_image_name,
    depth_image_name,
    depth_to_units,
    encode_jpeg,
    parse_image_name,
    read_color,
    read_depth,
    write_color,
    write_depth,
)


def test_names_format_and_parse_round_trip():
    assert color_image_name("0f37bd0737e349de9d536263a4bdd60d", 1, 5) == "0f37bd0737e349de9d536263a4bdd60d_i1_5.jpg"
    assert depth_image_name("abc", 2, 0) == "abc_d2_0.png"
    for pano in ("abc", "with_underscore_i1", "x"):
        for camera in range(3):
            for yaw in range(6):
                assert parse_image_name(color_image_name(pano, camera, yaw)) == (pano, "i", camera, yaw)
                assert parse_image_name(depth_image_name(pano, camera, yaw)) == (pano, "d", camera, yaw)
    assert parse_image_name("/some/folder/p_d1_3.png") == ("p", "d", 1, 3)


@pytest.mark.parametrize("name", ["p_i3_0.jpg", "p_i0_6.jpg", "p_i1_0.png", "p_d1_0.jpg", "_i1_0.jpg", "p_i10_0.jpg",
                                  "p_x1_0.jpg", "p_i1_0", "p i1_0.jpg", "p_i1_00.jpg"])
def test_bad_names(name):
    with pytest.raises(FormatError) as e:
        parse_image_name(name)
    assert e.value.field == "image name"


@pytest.mark.parametrize("args", [("p", 3, 0), ("p", 0, 6), ("p", -1, 0), ("", 0, 0), ("a b", 0, 0), ("p", 1.0, 0)])
def test_bad_name_arguments(args):
    with pytest.raises(InputError):
        color_image_name(*args)


def test_depth_round_trip_within_a_quarter_millimetre(tmp_path):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.1, 16.0, size=(48, 64))
    depth[0, :4] = [0.0, np.nan, -1.0, np.inf]
    depth[1, 0] = 20.0  # beyond 65535 units: clipped
    write_depth(tmp_path / "d.png", depth)
    back = read_depth(tmp_path / "d.png")
    assert back.dtype == np.float32 and back.shape == (48, 64)
    assert back[0, :4].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert back[1, 0] == pytest.approx(65535 / DEPTH_UNITS_PER_METRE)
    mask = np.ones_like(depth, bool)
    mask[0, :4] = mask[1, 0] = False
    assert np.abs(back[mask] - depth[mask]).max() <= 0.125e-3 + 1e-6
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.ndim == 2


def test_depth_units_rounding():
    units = depth_to_units(np.array([[0.25e-3, 0.2e-3, 0.1e-3, 1.0, 16.38375, 1e9]]))
    assert units.tolist() == [[1, 1, 0, 4000, 65535, 65535]]
    with pytest.raises(InputError):
        depth_to_units(np.zeros((2, 2, 1)))


def test_depth_rejects_wrong_png_kinds(tmp_path):
    cv2.imwrite(str(tmp_path / "rgb16.png"), np.zeros((4, 4, 3), np.uint16))
    cv2.imwrite(str(tmp_path / "gray8.png"), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(tmp_path / "d.jpg"), np.zeros((4, 4), np.uint8))
    for name in ("rgb16.png", "gray8.png", "d.jpg"):
        with pytest.raises(FormatError) as e:
            read_depth(tmp_path / name)
        assert name in str(e.value)


def test_corrupt_and_missing_images_name_the_file(tmp_path):
    write_depth(tmp_path / "d.png", np.ones((8, 8)))
    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[:40])
    (tmp_path / "junk.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    (tmp_path / "empty.jpg").write_bytes(b"")
    cases = [(read_depth, "cut.png"), (read_depth, "none.png"), (read_color, "junk.jpg"), (read_color, "empty.jpg"),
             (read_color, "none.jpg")]
    for reader, name in cases:
        with pytest.raises(FormatError) as e:
            reader(tmp_path / name)
        assert name in str(e.value) and "\n" not in str(e.value)


def test_color_round_trip_and_determinism(tmp_path):
    rgb = np.zeros((32, 48, 3), np.uint8)
    rgb[:, :16, 0] = 255  # red left third
    rgb[:, 16:32, 1] = 255  # green middle
    rgb[:, 32:, 2] = 255  # blue right
    write_color(tmp_path / "c.jpg", rgb, quality=95)
    back = read_color(tmp_path / "c.jpg")
    assert back.shape == (32, 48, 3) and back.dtype == np.uint8
    assert np.abs(back.astype(int) - rgb).mean() < 8
    assert back[16, 4].argmax() == 0 and back[16, 24].argmax() == 1 and back[16, 44].argmax() == 2
    assert encode_jpeg(rgb) == encode_jpeg(rgb.copy())
    assert (tmp_path / "c.jpg").read_bytes() == encode_jpeg(rgb, quality=95)
    assert encode_jpeg(rgb, quality=50) != encode_jpeg(rgb, quality=95)


def test_encode_jpeg_validates():
    with pytest.raises(InputError):
        encode_jpeg(np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError):
        encode_jpeg(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(InputError):
        encode_jpeg(np.zeros((4, 4, 3), np.uint8), quality=101)
