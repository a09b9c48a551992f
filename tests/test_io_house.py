"""Tests for m3d2.io.house: exact round trips, token counts, object boxes and malformed-file errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from m3d2.errors import FormatError, InputError
from m3d2.geometry import box_corners
from m3d2.io.house import (
    House,
    HouseCategory,
    HouseImage,
    HouseLevel,
    HouseObject,
    HousePanorama,
    HousePortal,
    HouseRegion,
    HouseSegment,
    HouseSurface,
    HouseVertex,
    format_house,
    read_house,
    write_house,
)

DATA = Path(__file__).parent / "data" / "malformed"
# Token counts checked on real files (formats.md 1.1), written out here rather than taken from the module.
TOKENS = {"H": 29, "L": 18, "R": 20, "portal": 15, "S": 22, "V": 13, "panorama": 13, "I": 41, "C": 11, "O": 24,
          "E": 19}
ORDER = ["H", "L", "R", "portal", "S", "V", "panorama", "I", "C", "O", "E"]


def make_house(with_surfaces: bool = True) -> House:
    """Two records of every kind, names with spaces, None labels, awkward floats, objects with the vertical
    axis at a0 and at a2."""
    c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
    w2c = [[1.0, 0.0, 0.0, -0.1], [0.0, 0.0, 1.0, -1.0 / 3.0], [0.0, -1.0, 0.0, 1.5], [0.0, 0.0, 0.0, 1.0]]
    K = [[1076.5, 0.0, 629.25], [0.0, 1077.125, 513.0], [0.0, 0.0, 1.0]]
    return House(
        name="test house", label=None, bbox_lo=(-1e-7, -2.5, 0.0), bbox_hi=(10.1, 1e20, 3.0),
        levels=[HouseLevel(0, 2, "ground floor", (1.0, 2.0, 0.0), (0.0, 0.0, 0.0), (5.0, 5.0, 3.0)),
                HouseLevel(1, 0, None, (1.0, 2.0, 3.0), (0.0, 0.0, 3.0), (5.0, 5.0, 6.0))],
        regions=[HouseRegion(0, 0, "b", (1.0, 1.0, 0.0), (0.0, 0.0, 0.0), (2.0, 2.0, 3.0), 2.75),
                 HouseRegion(1, 1, None, (3.0, 1.0, 3.0), (2.0, 0.0, 3.0), (4.0, 2.0, 6.0), 0.1 + 0.2)],
        portals=[HousePortal(0, 0, 1, "door", (2.0, 0.5, 0.0), (2.0, 1.5, 2.0)),
                 HousePortal(1, 1, -1, None, (4.0, 0.5, 3.0), (4.0, 1.5, 5.0))],
        surfaces=[HouseSurface(0, 0, "floor", (1.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (2.0, 2.0, 0.0)),
                  HouseSurface(1, 1, None, (3.0, 1.0, 3.0), (0.0, 0.0, 1.0), (2.0, 0.0, 3.0), (4.0, 2.0, 3.0))]
        if with_surfaces else [],
        vertices=[HouseVertex(0, 0, None, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                  HouseVertex(1, 1, "corner", (2.0, 0.0, 3.0), (0.0, 0.0, 1.0))] if with_surfaces else [],
        panoramas=[HousePanorama("pano a", 0, 0, (1.0, 1.0, 1.5)),
                   HousePanorama("0123456789abcdef", 1, -1, (3.0, 1.0, 4.5))],
        images=[HouseImage(0, 0, "pano a", 1, 0, w2c, K, 1280, 1024, (1.0, 1.0, 1.5)),
                HouseImage(1, 1, "0123456789abcdef", 0, 5, np.eye(4), K, 640, 512, (3.0, 1.0, 4.5))],
        categories=[HouseCategory(0, 3, "kitchen cabinet", 7, "cabinet"),
                    HouseCategory(1, 1, "wall", 1, "wall")],
        objects=[HouseObject(0, 0, 0, (1.0, 1.0, 0.5), (0.0, 0.0, 1.0), (c30, s30, 0.0), (0.5, 0.4, 0.3)),
                 HouseObject(1, 1, -1, (3.0, 1.0, 4.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.25, 0.125))],
        segments=[HouseSegment(0, 0, 7, 0.5, (1.0, 1.0, 0.5), (0.5, 0.5, 0.2), (1.5, 1.5, 0.8)),
                  HouseSegment(1, -1, 1000003, 1e-3, (3.0, 1.0, 4.0), (2.0, 0.5, 3.5), (4.0, 1.5, 4.5))],
    )


@pytest.fixture
def house_file(tmp_path) -> Path:
    path = tmp_path / "scan.house"
    write_house(path, make_house())
    return path


def line_kinds(house: House) -> list[str]:
    """The kind of each line after the header, in file order, from the list lengths."""
    kinds = ["H"]
    for kind, attr in zip(ORDER[1:], ["levels", "regions", "portals", "surfaces", "vertices", "panoramas",
                                      "images", "categories", "objects", "segments"]):
        kinds += [kind] * len(getattr(house, attr))
    return kinds


def first_line_of(kind: str) -> int:
    """1-based line number of the first ``kind`` line in the file of ``make_house()``."""
    return 2 + line_kinds(make_house()).index(kind)


# ---------------------------------------------------------------------------------------------------------------
# Round trips and layout


@pytest.mark.parametrize("with_surfaces", [True, False])
def test_round_trip_is_exact(tmp_path, with_surfaces):
    house = make_house(with_surfaces)
    write_house(tmp_path / "a.house", house)
    back = read_house(tmp_path / "a.house")
    assert back == house
    assert back.levels[0].label == "ground floor" and back.levels[1].label is None
    assert back.regions[1].height == 0.1 + 0.2
    assert back.bbox_hi[1] == 1e20 and back.bbox_lo[0] == -1e-7


def test_write_twice_gives_identical_bytes(tmp_path):
    write_house(tmp_path / "a.house", make_house())
    write_house(tmp_path / "b.house", read_house(tmp_path / "a.house"))
    assert (tmp_path / "a.house").read_bytes() == (tmp_path / "b.house").read_bytes()


def test_layout_header_order_and_token_counts(house_file):
    lines = house_file.read_text().splitlines()
    assert lines[0] == "ASCII 1.1"
    kinds = line_kinds(make_house())
    assert len(lines) == 1 + len(kinds)
    for line, kind in zip(lines[1:], kinds):
        tokens = line.split(" ")
        assert tokens[0] == {"portal": "P", "panorama": "P"}.get(kind, kind)
        assert len(tokens) == TOKENS[kind], line
    head = lines[1].split()
    # name, label, #images #panoramas #vertices #surfaces #segments #objects #categories #regions #portals #levels
    assert head[1:13] == ["test#house", "-", "2", "2", "2", "2", "2", "2", "2", "2", "2", "2"]
    assert lines[first_line_of("C") - 1].split()[:6] == ["C", "0", "3", "kitchen#cabinet", "7", "cabinet"]
    assert lines[first_line_of("panorama") - 1].split()[:4] == ["P", "pano#a", "0", "0"]


def test_reads_reference_writer_style(tmp_path):
    """The reference writer separates fields with double spaces and prints floats with %g."""
    text = (
        "ASCII 1.1\n"
        "H  17DRP5sb8fy  -  1 1 0 0 1 1 1 1 0  1  0 0 0 0 0 -1 -2 -0.5  8 9 3  0 0 0 0 0 \n"
        "L  0  1  -  1 2 0.5  -1 -2 -0.5  8 9 3  0 0 0 0 0 \n"
        "R  0 0  0 0  l  1 2 0.5  -1 -2 -0.5  8 9 3  2.6  0 0 0 0 \n"
        "P  0123abcd  0 0  0  1 2 1.55  0 0 0 0 0 \n"
        "I  0 0   0123abcd  1 3  1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1  1076.4 0 629.5 0 1077.3 513.8 0 0 1  1280 1024  "
        "1 2 1.55  0 0 0 0 0 \n"
        "C  0  3 kitchen#cabinet  7 cabinet  0 0 0 0 0 \n"
        "O  0 0 0  1 2 0.5  0 0 1  0.6 0.8 0  1 0.5 0.25  0 0 0 0 0 0 0 0 \n"
        "E  0 0 7  0.52  1 2 0.5  0.5 1.5 0  1.5 2.5 1  0 0 0 0 0 \n"
    )
    (tmp_path / "ref.house").write_text(text)
    house = read_house(tmp_path / "ref.house")
    assert house.name == "17DRP5sb8fy" and house.label is None
    assert house.regions[0].label == "l" and house.regions[0].height == 2.6
    assert house.images[0].K[0] == (1076.4, 0.0, 629.5)
    assert house.categories[0].mapping_name == "kitchen cabinet"
    assert house.objects[0].axis2 == pytest.approx((-0.8, 0.6, 0.0))
    assert house.object_category(house.objects[0]).mpcat40_name == "cabinet"


def test_constructors_convert_numpy_and_validate():
    obj = HouseObject(np.int64(3), 0, -1, np.array([1, 2, 3]), [1.0, 0.0, 0.0], (0, 1, 0), np.float32([1, 1, 1]))
    assert obj.index == 3 and type(obj.index) is int
    assert obj.center == (1.0, 2.0, 3.0) and all(type(x) is float for x in obj.center)
    img = make_house().images[1]
    assert img.world_to_camera == ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0),
                                   (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_array_equal(make_house().images[0].camera_to_world() @ np.asarray(
        make_house().images[0].world_to_camera), np.eye(4))
    bad = [
        lambda: HouseLevel(0, 0, "a#b", (0, 0, 0), (0, 0, 0), (0, 0, 0)),
        lambda: HouseLevel(0, 0, "-", (0, 0, 0), (0, 0, 0), (0, 0, 0)),
        lambda: HouseLevel(0, 0, "tab\there", (0, 0, 0), (0, 0, 0), (0, 0, 0)),
        lambda: HouseLevel(0, 0, None, (0, 0, math.nan), (0, 0, 0), (0, 0, 0)),
        lambda: HouseLevel(0, 0, None, (0, 0), (0, 0, 0), (0, 0, 0)),
        lambda: HouseLevel(0.5, 0, None, (0, 0, 0), (0, 0, 0), (0, 0, 0)),
        lambda: HousePanorama("", 0, 0, (0, 0, 0)),
        lambda: HouseRegion(0, 0, None, (0, 0, 0), (0, 0, 0), (0, 0, 0), math.inf),
    ]
    for make in bad:
        with pytest.raises(InputError):
            make()


def test_writer_rejects_index_not_equal_to_position(tmp_path):
    house = make_house()
    house.objects = house.objects[::-1]
    with pytest.raises(InputError, match="objects"):
        write_house(tmp_path / "a.house", house)
    assert not (tmp_path / "a.house").exists()


# ---------------------------------------------------------------------------------------------------------------
# HouseObject boxes

C30, S30 = math.cos(math.pi / 6), math.sin(math.pi / 6)


@pytest.mark.parametrize(
    "axis0, axis1, radii, box",
    [
        # vertical a2, axis-aligned: dx = 2 r0, dy = 2 r1, dz = 2 r2
        ((1, 0, 0), (0, 1, 0), (2, 1, 0.5), (4, 2, 1, 0)),
        # vertical a0: a1 at +30 degrees becomes the box x axis, a2 = a0 x a1 the y axis
        ((0, 0, 1), (C30, S30, 0), (1.5, 1, 0.25), (2, 0.5, 3, math.pi / 6)),
        # vertical a1 pointing down: a0 = +x, a2 = a0 x a1 = +y
        ((1, 0, 0), (0, 0, -1), (2, 1.5, 1), (4, 2, 3, 0)),
        # yaw sign: an axis at -40 degrees gives yaw -40 degrees
        ((math.cos(-0.7), math.sin(-0.7), 0), (-math.sin(-0.7), math.cos(-0.7), 0), (1, 0.5, 0.5), (2, 1, 1, -0.7)),
        # an axis at 120 degrees wraps to -60 degrees (a box is symmetric under a half turn)
        ((-0.5, math.sqrt(3) / 2, 0), (-math.sqrt(3) / 2, -0.5, 0), (1, 0.5, 0.5), (2, 1, 1, -math.pi / 3)),
        # canonical dx >= dy: the longer horizontal side is a1 (along -x), so dx = 2, dy = 1, yaw 0
        ((0, 1, 0), (-1, 0, 0), (0.5, 1, 0.3), (2, 1, 0.6, 0)),
    ],
)
def test_object_box_hand_computed(axis0, axis1, radii, box):
    obj = HouseObject(0, 0, 0, (1.0, -2.0, 0.5), axis0, axis1, radii)
    got = obj.box()
    assert got.shape == (7,)
    np.testing.assert_allclose(got, [1.0, -2.0, 0.5, *box], atol=1e-12)


def test_vertical_axis_detection():
    assert HouseObject(0, 0, 0, (0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 1, 1)).vertical_axis == 0
    assert HouseObject(0, 0, 0, (0, 0, 0), (1, 0, 0), (0, 0, -1), (1, 1, 1)).vertical_axis == 1
    assert HouseObject(0, 0, 0, (0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 1)).vertical_axis == 2


@pytest.mark.parametrize("vertical", [0, 1, 2])
def test_object_box_covers_the_oriented_box(vertical):
    """Invariance: the corners of box() are the 8 corners centre +- r0 a0 +- r1 a1 +- r2 a2, for random yaws
    and radii, whichever axis is vertical."""
    rng = np.random.default_rng(vertical)
    for _ in range(20):
        yaw = rng.uniform(-np.pi, np.pi)
        h0 = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        h1 = np.array([-h0[1], h0[0], 0.0])
        z = np.array([0.0, 0.0, 1.0])
        axes = {0: (z, h0), 1: (h0, z), 2: (h0, h1)}[vertical]
        radii = rng.uniform(0.1, 2.0, size=3)
        obj = HouseObject(0, 0, 0, rng.normal(size=3), axes[0], axes[1], radii)
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)
        want = np.asarray(obj.center) + (signs * radii) @ obj.axes
        got = box_corners(obj.box())[0]
        dist = np.linalg.norm(want[:, None] - got[None], axis=2)
        assert dist.min(axis=1).max() < 1e-9
        b = obj.box()
        assert b[3] >= b[4] and -np.pi / 2 <= b[6] < np.pi / 2


# ---------------------------------------------------------------------------------------------------------------
# Malformed files


def edit_line(path: Path, lineno: int, edit) -> None:
    lines = path.read_text().split("\n")
    lines[lineno - 1] = edit(lines[lineno - 1].split(" "))
    path.write_text("\n".join(lines))


# (kind, token position of a numeric field, field name in the error)
NUMERIC = [("H", 18, "H bbox_lo"), ("L", 4, "L position"), ("R", 6, "R position"), ("portal", 5, "P bbox_lo"),
           ("S", 5, "S position"), ("V", 4, "V position"), ("panorama", 5, "P position"),
           ("I", 6, "I world_to_camera"), ("C", 4, "C mpcat40_index"), ("O", 4, "O center"), ("E", 4, "E area")]


@pytest.mark.parametrize("kind", ORDER)
def test_wrong_token_count(house_file, kind):
    lineno = first_line_of(kind)
    edit_line(house_file, lineno, lambda t: " ".join(t + ["0"]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field, e.value.got) == (lineno, "token count", TOKENS[kind] + 1)


@pytest.mark.parametrize("bad", ["abc", "nan", "inf", "-Infinity", "1_0"])
@pytest.mark.parametrize("kind, position, field", NUMERIC)
def test_non_numeric_and_non_finite_fields(house_file, kind, position, field, bad):
    lineno = first_line_of(kind)
    edit_line(house_file, lineno, lambda t: " ".join(t[:position] + [bad] + t[position + 1:]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field, e.value.got) == (lineno, field, bad)


@pytest.mark.parametrize("kind", ORDER)
def test_trailing_zeros_must_be_numeric(house_file, kind):
    lineno = first_line_of(kind)
    edit_line(house_file, lineno, lambda t: " ".join(t[:-1] + ["zero"]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert e.value.line == lineno and e.value.field.endswith(" zero")


def test_integer_field_rejects_a_float(house_file):
    lineno = first_line_of("O")
    edit_line(house_file, lineno, lambda t: " ".join(t[:3] + ["0.0"] + t[4:]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field) == (lineno, "O category")


@pytest.mark.parametrize("cut", [0.3, 0.5, 0.77, 0.999])
def test_truncated_file(house_file, cut):
    data = house_file.read_bytes()
    house_file.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(FormatError):
        read_house(house_file)


def test_truncated_at_a_line_boundary_names_the_h_count(house_file):
    lines = house_file.read_text().splitlines(keepends=True)
    house_file.write_text("".join(lines[:-1]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field) == (2, "H num_segments")
    assert "end of file" in str(e.value)


def test_unknown_line_kind(house_file):
    lineno = first_line_of("C")
    edit_line(house_file, lineno, lambda t: "X 1 2 3\n" + " ".join(t))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field, e.value.got) == (lineno, "line kind", "X")


@pytest.mark.parametrize("first", ["", "ASCII 1.0", "H x - 0"])
def test_missing_or_wrong_header(house_file, first):
    lines = house_file.read_text().split("\n")
    text = "\n".join(lines[1:]) if first.startswith("H") else "\n".join([first] + lines[1:])
    house_file.write_text(text)
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert e.value.field == "header"


@pytest.mark.parametrize("token, field, value", [(12, "H num_levels", "3"), (12, "H num_levels", "1"),
                                                 (7, "H num_segments", "3"), (8, "H num_objects", "1"),
                                                 (11, "H num_portals", "1"), (4, "H num_panoramas", "3")])
def test_h_count_disagrees_with_lines(house_file, token, field, value):
    edit_line(house_file, 2, lambda t: " ".join(t[:token] + [value] + t[token + 1:]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field) == (2, field)


def test_extra_lines_after_the_segments(house_file):
    text = house_file.read_text()
    last = text.splitlines()[-1]
    house_file.write_text(text + last + "\n")
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert e.value.field in ("H num_segments", "line kind")


def test_index_must_equal_position(house_file):
    lineno = first_line_of("O") + 1
    edit_line(house_file, lineno, lambda t: " ".join(t[:1] + ["5"] + t[2:]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field, e.value.got) == (lineno, "O index", 5)


@pytest.mark.parametrize("kind, position, field", [("O", 3, "O category"), ("O", 2, "O region"),
                                                   ("E", 2, "E object"), ("I", 2, "I panorama"),
                                                   ("portal", 3, "P region1"), ("R", 2, "R level")])
def test_reference_out_of_range(house_file, kind, position, field):
    lineno = first_line_of(kind)
    edit_line(house_file, lineno, lambda t: " ".join(t[:position] + ["99"] + t[position + 1:]))
    with pytest.raises(FormatError) as e:
        read_house(house_file)
    assert (e.value.line, e.value.field, e.value.got) == (lineno, field, 99)


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="missing"):
        read_house(tmp_path / "none.house")


def test_malformed_file_message_is_one_line():
    path = DATA / "bad_object.house"
    with pytest.raises(FormatError) as e:
        read_house(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert "bad_object.house:4:" in msg and "'O center'" in msg and "finite number" in msg


def test_format_house_matches_written_file(house_file):
    assert format_house(make_house()) == house_file.read_text()
