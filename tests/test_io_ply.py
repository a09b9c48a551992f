"""Tests for m3d2.io.ply: round trips, header variations, per-segment grouping and malformed meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import plyfile
import pytest

from m3d2.errors import FormatError, InputError
from m3d2.io.ply import HouseMesh, faces_by_segment, read_house_ply, write_house_ply

DATA = Path(__file__).parent / "data" / "malformed"
HEADER = """ply
format binary_little_endian 1.0
element vertex {V}
property float x
property float y
property float z
property float nx
property float ny
property float nz
property float tx
property float ty
property uchar red
property uchar green
property uchar blue
element face {F}
property list uchar int vertex_indices
property int material_id
property int segment_id
property int category_id
end_header
"""


def random_mesh(num_vertices=40, num_faces=70, seed=0) -> HouseMesh:
    rng = np.random.default_rng(seed)
    return HouseMesh(
        vertices=rng.normal(scale=5.0, size=(num_vertices, 3)),
        normals=rng.normal(size=(num_vertices, 3)),
        uv=rng.random((num_vertices, 2)),
        colors=rng.integers(0, 256, (num_vertices, 3)),
        faces=rng.integers(0, num_vertices, (num_faces, 3)),
        material_id=rng.integers(-1, 3_000_010, num_faces),
        segment_id=rng.integers(-1, 6, num_faces),
        category_id=rng.integers(-1, 1660, num_faces),
    )


def write_custom(path: Path, header: str, *arrays: np.ndarray) -> None:
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        for a in arrays:
            f.write(a.tobytes())


def standard_records(mesh: HouseMesh, order="<"):
    """The vertex and face records of ``mesh`` in the standard property order (built independently of ply.py)."""
    vdt = np.dtype([(n, order + "f4") for n in ("x", "y", "z", "nx", "ny", "nz", "tx", "ty")]
                   + [(n, "u1") for n in ("red", "green", "blue")])
    v = np.zeros(mesh.num_vertices, vdt)
    for i, (a, b) in enumerate(zip("xyz", ("nx", "ny", "nz"))):
        v[a], v[b] = mesh.vertices[:, i], mesh.normals[:, i]
    v["tx"], v["ty"] = mesh.uv.T
    v["red"], v["green"], v["blue"] = mesh.colors.T
    fdt = np.dtype([("n", "u1"), ("idx", order + "i4", (3,)), ("m", order + "i4"), ("s", order + "i4"),
                    ("c", order + "i4")])
    fc = np.zeros(mesh.num_faces, fdt)
    fc["n"], fc["idx"], fc["m"], fc["s"], fc["c"] = 3, mesh.faces, mesh.material_id, mesh.segment_id, mesh.category_id
    return v, fc


@pytest.mark.parametrize("binary", [True, False])
def test_round_trip(tmp_path, binary):
    mesh = random_mesh()
    write_house_ply(tmp_path / "m.ply", mesh, binary=binary)
    back = read_house_ply(tmp_path / "m.ply")
    assert back == mesh
    assert back.vertices.dtype == np.float32 and back.faces.dtype == np.int32 and back.colors.dtype == np.uint8
    assert back.segment_id.dtype == np.int32 and back.uv.shape == (40, 2)


def test_empty_mesh_round_trip(tmp_path):
    mesh = random_mesh(0, 0)
    for binary in (True, False):
        write_house_ply(tmp_path / "e.ply", mesh, binary=binary)
        assert read_house_ply(tmp_path / "e.ply") == mesh


def test_binary_layout_is_the_matterport_one(tmp_path):
    mesh = random_mesh()
    write_house_ply(tmp_path / "m.ply", mesh)
    v, fc = standard_records(mesh)
    expected = HEADER.format(V=40, F=70).encode() + v.tobytes() + fc.tobytes()
    assert (tmp_path / "m.ply").read_bytes() == expected
    write_house_ply(tmp_path / "n.ply", read_house_ply(tmp_path / "m.ply"))
    assert (tmp_path / "n.ply").read_bytes() == expected


def test_plyfile_interoperability(tmp_path):
    mesh = random_mesh()
    write_house_ply(tmp_path / "m.ply", mesh)
    ply = plyfile.PlyData.read(str(tmp_path / "m.ply"))
    np.testing.assert_array_equal(np.stack(ply["face"]["vertex_indices"]), mesh.faces)
    np.testing.assert_array_equal(ply["face"]["segment_id"], mesh.segment_id)
    np.testing.assert_array_equal(ply["vertex"]["ty"], mesh.uv[:, 1])
    v, fc = standard_records(mesh)
    face = np.empty(mesh.num_faces, [("vertex_indices", "O"), ("material_id", "i4"), ("segment_id", "i4"),
                                     ("category_id", "i4")])
    face["vertex_indices"] = list(mesh.faces)
    face["material_id"], face["segment_id"], face["category_id"] = mesh.material_id, mesh.segment_id, mesh.category_id
    for text in (False, True):
        plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex"), plyfile.PlyElement.describe(face, "face")],
                        text=text).write(str(tmp_path / "p.ply"))
        assert read_house_ply(tmp_path / "p.ply") == mesh


def test_property_order_types_and_extras_are_tolerated(tmp_path):
    """Properties matched by name: shuffled order, double coordinates, an extra property, 'vertex_index',
    big-endian data, uint counts and faces written before vertices."""
    mesh = random_mesh(seed=3)
    names = ["red", "z", "nx", "x", "alpha", "tx", "ny", "y", "nz", "green", "ty", "blue"]
    types = {"x": ">f8", "y": ">f8", "z": ">f8", "red": "u1", "green": "u1", "blue": "u1", "alpha": "u1"}
    vdt = np.dtype([(n, types.get(n, ">f4")) for n in names])
    v = np.zeros(mesh.num_vertices, vdt)
    for i, a in enumerate("xyz"):
        v[a], v["n" + a] = mesh.vertices[:, i], mesh.normals[:, i]
    v["tx"], v["ty"] = mesh.uv.T
    v["red"], v["green"], v["blue"] = mesh.colors.T
    v["alpha"] = 7
    fdt = np.dtype([("s", ">i4"), ("n", ">u4"), ("idx", ">u4", (3,)), ("c", ">i2"), ("m", ">i4")])
    fc = np.zeros(mesh.num_faces, fdt)
    fc["s"], fc["n"], fc["idx"], fc["m"] = mesh.segment_id, 3, mesh.faces, mesh.material_id
    fc["c"] = mesh.category_id
    ply_types = {">f8": "double", ">f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_big_endian 1.0", "comment made by hand", "obj_info test",
              f"element face {mesh.num_faces}", "property int segment_id", "property list uint uint vertex_index",
              "property short category_id", "property int material_id", f"element vertex {mesh.num_vertices}"]
    header += [f"property {ply_types[types.get(n, '>f4')]} {n}" for n in names]
    header.append("end_header\n")
    write_custom(tmp_path / "c.ply", "\n".join(header), fc, v)
    assert read_house_ply(tmp_path / "c.ply") == mesh


def test_faces_by_segment_groups_every_face():
    faces = np.arange(18).reshape(6, 3)
    mesh = HouseMesh(np.zeros((18, 3)), np.zeros((18, 3)), np.zeros((18, 2)), np.zeros((18, 3), np.uint8),
                     faces, np.zeros(6, np.int32), np.array([2, -1, 0, 2, 0, 2]), np.zeros(6, np.int32))
    groups = faces_by_segment(mesh)
    assert list(groups) == [-1, 0, 2]
    np.testing.assert_array_equal(groups[2], faces[[0, 3, 5]])
    np.testing.assert_array_equal(groups[0], faces[[2, 4]])
    np.testing.assert_array_equal(groups[-1], faces[[1]])
    for key, group in groups.items():
        np.testing.assert_array_equal(mesh.object_faces(key), group)
    assert mesh.object_faces(7).shape == (0, 3)


def test_faces_by_segment_random_mesh_is_a_partition():
    mesh = random_mesh(num_faces=500, seed=5)
    groups = faces_by_segment(mesh)
    assert sum(len(g) for g in groups.values()) == mesh.num_faces
    for key, group in groups.items():
        np.testing.assert_array_equal(group, mesh.faces[mesh.segment_id == key])
    assert faces_by_segment(random_mesh(0, 0)) == {}


def test_mesh_constructor_validates_shapes():
    mesh = random_mesh()
    with pytest.raises(InputError, match="normals"):
        HouseMesh(mesh.vertices, mesh.normals[:-1], mesh.uv, mesh.colors, mesh.faces, mesh.material_id,
                  mesh.segment_id, mesh.category_id)
    with pytest.raises(InputError, match="faces"):
        HouseMesh(mesh.vertices, mesh.normals, mesh.uv, mesh.colors, mesh.faces + 0.5, mesh.material_id,
                  mesh.segment_id, mesh.category_id)
    with pytest.raises(InputError, match="material_id"):
        HouseMesh(mesh.vertices, mesh.normals, mesh.uv, mesh.colors, mesh.faces,
                  mesh.material_id.astype(np.int64) + 2**31, mesh.segment_id, mesh.category_id)
    with pytest.raises(InputError, match="colors"):
        HouseMesh(mesh.vertices, mesh.normals, mesh.uv, mesh.colors.astype(int) + 256, mesh.faces, mesh.material_id,
                  mesh.segment_id, mesh.category_id)
    with pytest.raises(InputError, match="segment_id"):
        HouseMesh(mesh.vertices, mesh.normals, mesh.uv, mesh.colors, mesh.faces, mesh.material_id,
                  mesh.segment_id[:3], mesh.category_id)


def test_writer_rejects_out_of_range_faces(tmp_path):
    mesh = random_mesh()
    mesh.faces[0, 0] = mesh.num_vertices
    with pytest.raises(InputError):
        write_house_ply(tmp_path / "m.ply", mesh)
    assert not (tmp_path / "m.ply").exists()


# ---------------------------------------------------------------------------------------------------------------
# Malformed meshes


@pytest.fixture
def mesh_file(tmp_path) -> Path:
    write_house_ply(tmp_path / "m.ply", random_mesh())
    return tmp_path / "m.ply"


def replace_header(path: Path, old: str, new: str) -> None:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    assert old in header
    path.write_bytes(header.replace(old, new).encode() + data[end:])


@pytest.mark.parametrize("old, new, field", [
    ("ply\n", "plx\n", "header"),
    ("end_header\n", "end_headr\n", "header"),
    ("binary_little_endian 1.0", "binary_little_endian 2.0", "format"),
    ("format binary_little_endian 1.0\n", "", "format"),
    ("property float ny\n", "", "vertex ny"),
    ("property int segment_id\n", "", "face segment_id"),
    ("property list uchar int vertex_indices", "property int vertex_indices", "face vertex_indices"),
    ("property uchar red", "property uchar8 red", "property"),
    ("element face 70", "element face seventy", "element"),
    ("element face 70", "element edge 70", "elements"),
    ("property float x\n", "property float x\nbogus line\n", "header line"),
])
def test_bad_header(mesh_file, old, new, field):
    replace_header(mesh_file, old, new)
    with pytest.raises(FormatError) as e:
        read_house_ply(mesh_file)
    assert e.value.field == field


@pytest.mark.parametrize("keep", [0.2, 0.6, 0.99])
def test_truncated_binary_body(mesh_file, keep):
    data = mesh_file.read_bytes()
    body = data.index(b"end_header\n") + 11
    mesh_file.write_bytes(data[: body + int((len(data) - body) * keep)])
    with pytest.raises(FormatError, match="truncated"):
        read_house_ply(mesh_file)


def test_extra_bytes_after_the_body(mesh_file):
    mesh_file.write_bytes(mesh_file.read_bytes() + b"\0" * 5)
    with pytest.raises(FormatError) as e:
        read_house_ply(mesh_file)
    assert e.value.field == "body"


@pytest.mark.parametrize("binary", [True, False])
@pytest.mark.parametrize("bad_index", [40, -1, 2**31 - 1])
def test_out_of_range_index(tmp_path, binary, bad_index):
    mesh = random_mesh()
    mesh.faces[9, 1] = bad_index
    v, fc = standard_records(mesh)
    if binary:
        write_custom(tmp_path / "m.ply", HEADER.format(V=40, F=70), v, fc)
    else:
        write_house_ply(tmp_path / "m.ply", random_mesh(), binary=False)
        lines = (tmp_path / "m.ply").read_text().split("\n")
        face_line = 20 + 40 + 9  # 20 header lines, 40 vertex lines, then face 9 (0-based)
        tokens = lines[face_line].split()
        lines[face_line] = " ".join(tokens[:2] + [str(bad_index)] + tokens[3:])
        (tmp_path / "m.ply").write_text("\n".join(lines))
    with pytest.raises(FormatError) as e:
        read_house_ply(tmp_path / "m.ply")
    assert e.value.field == "face 9 vertex_indices" and "[0, 40)" in e.value.expected


def test_non_triangle_binary_face(tmp_path):
    mesh = random_mesh()
    v, fc = standard_records(mesh)
    raw = bytearray(fc.tobytes())
    raw[fc.dtype.itemsize * 5] = 4  # face 5 claims four indices
    write_custom(tmp_path / "q.ply", HEADER.format(V=40, F=70), v, np.frombuffer(bytes(raw), np.uint8))
    with pytest.raises(FormatError) as e:
        read_house_ply(tmp_path / "q.ply")
    assert (e.value.field, e.value.got) == ("face 5 vertex_indices", 4)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_vertex(tmp_path, value):
    mesh = random_mesh()
    v, fc = standard_records(mesh)
    v["y"][12] = value
    write_custom(tmp_path / "n.ply", HEADER.format(V=40, F=70), v, fc)
    with pytest.raises(FormatError) as e:
        read_house_ply(tmp_path / "n.ply")
    assert e.value.field == "vertex 12 x y z"


def test_ascii_bad_number_names_the_line(tmp_path):
    write_house_ply(tmp_path / "a.ply", random_mesh(), binary=False)
    lines = (tmp_path / "a.ply").read_text().split("\n")
    lines[20 + 3] = lines[20 + 3].replace(" ", " x ", 1)  # vertex 3, file line 24
    (tmp_path / "a.ply").write_text("\n".join(lines))
    with pytest.raises(FormatError) as e:
        read_house_ply(tmp_path / "a.ply")
    assert (e.value.line, e.value.field) == (24, "vertex data")


def test_ascii_blank_line_inside_the_body(tmp_path):
    write_house_ply(tmp_path / "a.ply", random_mesh(), binary=False)
    lines = (tmp_path / "a.ply").read_text().split("\n")
    lines.insert(20 + 5, "")
    (tmp_path / "a.ply").write_text("\n".join(lines))
    with pytest.raises(FormatError) as e:
        read_house_ply(tmp_path / "a.ply")
    assert (e.value.line, e.value.field) == (26, "vertex data")


def test_ascii_truncated(tmp_path):
    write_house_ply(tmp_path / "a.ply", random_mesh(), binary=False)
    lines = (tmp_path / "a.ply").read_text().split("\n")
    (tmp_path / "a.ply").write_text("\n".join(lines[:-5]))
    with pytest.raises(FormatError, match="truncated"):
        read_house_ply(tmp_path / "a.ply")


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="missing"):
        read_house_ply(tmp_path / "none.ply")


def test_malformed_file_message_is_one_line():
    with pytest.raises(FormatError) as e:
        read_house_ply(DATA / "quad_face.ply")
    msg = str(e.value)
    assert "\n" not in msg
    assert "quad_face.ply:26:" in msg and "'face vertex_indices'" in msg and "triangle" in msg
