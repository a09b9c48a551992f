"""The Matterport3D house mesh ``<scan>.ply``: a triangle mesh with per-face material, segment and category ids.

Vertex properties ``x y z nx ny nz tx ty`` (float) and ``red green blue`` (uchar); face properties
``list uchar int vertex_indices``, ``int material_id`` (= .house E ``id``), ``int segment_id`` (= .house O index)
and ``int category_id`` (category mapping index, 1-based, -1 unlabelled). Reading takes binary (either byte order)
and ASCII files, matches properties by name (any order, any PLY scalar type, extra properties ignored) and reads
the body with one numpy structured dtype per element: no per-face Python work. Coordinates are world metres.
"""

from __future__ import annotations

import io
import mmap
import os
from dataclasses import dataclass

import numpy as np

from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import atomic_write

VERTEX_PROPERTIES = ("x", "y", "z", "nx", "ny", "nz", "tx", "ty", "red", "green", "blue")
FACE_PROPERTIES = ("vertex_indices", "material_id", "segment_id", "category_id")
# Some writers call the face list "vertex_index"; both names are accepted on read.
_FACE_LIST_NAMES = ("vertex_indices", "vertex_index")

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_FORMATS = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": "ascii"}
_MAX_HEADER = 1 << 20


@dataclass(eq=False)
class HouseMesh:
    """A triangle mesh with per-face labels. Arrays are converted to the dtypes below on construction.

    vertices float32 (V, 3) world metres; normals float32 (V, 3); uv float32 (V, 2); colors uint8 (V, 3) RGB;
    faces int32 (F, 3) vertex indices; material_id, segment_id, category_id int32 (F,).
    ``==`` compares every array exactly.
    """

    vertices: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    colors: np.ndarray
    faces: np.ndarray
    material_id: np.ndarray
    segment_id: np.ndarray
    category_id: np.ndarray

    def __post_init__(self):
        self.vertices = _as_array(self.vertices, np.float32, (-1, 3), "vertices")
        num_v = len(self.vertices)
        self.normals = _as_array(self.normals, np.float32, (num_v, 3), "normals")
        self.uv = _as_array(self.uv, np.float32, (num_v, 2), "uv")
        self.colors = _as_array(self.colors, np.uint8, (num_v, 3), "colors")
        self.faces = _as_array(self.faces, np.int32, (-1, 3), "faces")
        num_f = len(self.faces)
        for name in ("material_id", "segment_id", "category_id"):
            setattr(self, name, _as_array(getattr(self, name), np.int32, (num_f,), name))

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @property
    def num_faces(self) -> int:
        return len(self.faces)

    def __eq__(self, other) -> bool:
        if not isinstance(other, HouseMesh):
            return NotImplemented
        names = ("vertices", "normals", "uv", "colors", "faces", "material_id", "segment_id", "category_id")
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in names)

    __hash__ = None

    def object_faces(self, obj_index: int) -> np.ndarray:
        """(K, 3) int32 vertex indices of the faces whose ``segment_id`` is ``obj_index`` (one O(F) pass; use
        :func:`faces_by_segment` to get every object at once)."""
        return self.faces[self.segment_id == obj_index]


def _as_array(value, dtype, shape: tuple, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != len(shape) or any(want not in (-1, got) for want, got in zip(shape, arr.shape)):
        raise InputError(f"HouseMesh.{name}: expected shape {shape} (-1 = any), got {arr.shape}")
    if np.issubdtype(dtype, np.integer) and arr.size:
        if not np.issubdtype(arr.dtype, np.integer):
            raise InputError(f"HouseMesh.{name}: expected integers, got dtype {arr.dtype}")
        info = np.iinfo(dtype)
        if not np.can_cast(arr.dtype, dtype) and (arr.min() < info.min or arr.max() > info.max):
            raise InputError(f"HouseMesh.{name}: values must fit {np.dtype(dtype).name}, got range "
                             f"[{arr.min()}, {arr.max()}]")
    return np.ascontiguousarray(arr, dtype=dtype)


def faces_by_segment(mesh: HouseMesh) -> dict[int, np.ndarray]:
    """Group the faces by ``segment_id`` (the .house object index; -1 = no object).

    Returns ``{segment_id: (K, 3) int32 vertex indices}`` in increasing id order, faces in file order within
    each group. One stable argsort (a radix sort when the ids span fewer than 65536 values) and one gather;
    no per-face Python work.
    """
    seg = mesh.segment_id
    if not len(seg):
        return {}
    lo, hi = int(seg.min()), int(seg.max())
    keys = (seg - lo).astype(np.uint16) if hi - lo < 1 << 16 else seg
    order = np.argsort(keys, kind="stable")
    ordered = seg[order]
    starts = np.flatnonzero(ordered[1:] != ordered[:-1]) + 1
    groups = np.split(mesh.faces[order], starts)
    return dict(zip(ordered[np.r_[0, starts]].tolist(), groups))


# ----------------------------------------------------------------------------------------------------------------
# Header


@dataclass
class _Element:
    name: str
    count: int
    line: int
    properties: list  # (name, dtype str, list count dtype str or None)


def _parse_header(path, head: bytes) -> tuple[str, list[_Element], int, int]:
    """Parse the header at the start of ``head``; returns (format, elements, body offset, header line count)."""
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise FormatError(path, 1, "header", "a PLY header ('ply' ... 'end_header')", head[:20])
    nl = head.find(b"\n", end)
    if nl < 0:
        raise FormatError(path, None, "header", "a newline after 'end_header'", "end of file")
    try:
        lines = head[:nl].decode("ascii").replace("\r", "").split("\n")
    except UnicodeDecodeError as e:
        raise FormatError(path, None, "header", "ASCII header text", f"byte {e.start}") from e
    fmt, elements = None, []
    for lineno, line in enumerate(lines, start=1):
        tok = line.split()
        if lineno == 1:
            if tok != ["ply"]:
                raise FormatError(path, 1, "magic", "'ply'", line)
            continue
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) != 3 or tok[1] not in _FORMATS or tok[2] != "1.0":
                raise FormatError(path, lineno, "format", "'format ascii|binary_little_endian|binary_big_endian 1.0'",
                                  line)
            fmt = _FORMATS[tok[1]]
        elif tok[0] == "element":
            if tok[1:2] and any(e.name == tok[1] for e in elements):
                raise FormatError(path, lineno, "element", "each element once", line)
            if len(tok) != 3 or not tok[2].isdigit() or len(tok[2]) > 18:
                raise FormatError(path, lineno, "element", "'element <name> <count>' (count of at most 18 digits)",
                                  line)
            elements.append(_Element(tok[1], int(tok[2]), lineno, []))
        elif tok[0] == "property":
            if not elements:
                raise FormatError(path, lineno, "property", "an element line before it", line)
            taken = {n for name, _, count in elements[-1].properties for n in (name, name + "__count"
                                                                                  if count else name)}
            if {tok[-1], tok[-1] + "__count" if tok[1:2] == ["list"] else tok[-1]} & taken:
                raise FormatError(path, lineno, f"{elements[-1].name} {tok[-1]}", "each property name once in an "
                                  "element", "a repeat")
            if len(tok) == 3 and tok[1] in _PLY_TYPES:
                elements[-1].properties.append((tok[2], _PLY_TYPES[tok[1]], None))
            elif len(tok) == 5 and tok[1] == "list" and tok[2] in _PLY_TYPES and tok[3] in _PLY_TYPES:
                elements[-1].properties.append((tok[4], _PLY_TYPES[tok[3]], _PLY_TYPES[tok[2]]))
            else:
                raise FormatError(path, lineno, "property", "'property <type> <name>' or 'property list <t> <t> "
                                  "<name>' with PLY types", line)
        elif tok[0] != "end_header":
            raise FormatError(path, lineno, "header line", "format, element, property, comment or end_header", line)
    if fmt is None:
        raise FormatError(path, 2, "format", "a 'format' line", "none")
    names = sorted(e.name for e in elements)
    if names != ["face", "vertex"]:
        raise FormatError(path, None, "elements", "exactly the elements 'vertex' and 'face'", " ".join(names))
    for e in elements:
        _check_properties(path, e)
    return fmt, elements, nl + 1, len(lines)


def _check_properties(path, element: _Element) -> None:
    props = {name: (dtype, count_type) for name, dtype, count_type in element.properties}
    wanted = VERTEX_PROPERTIES if element.name == "vertex" else FACE_PROPERTIES
    for name in wanted:
        if name == "vertex_indices":
            found = [n for n in _FACE_LIST_NAMES if n in props]
            if not found or props[found[0]][1] is None:
                raise FormatError(path, element.line, "face vertex_indices", "a 'property list ... vertex_indices'",
                                  "missing")
            continue
        if name not in props:
            raise FormatError(path, element.line, f"{element.name} {name}", "a property of that name", "missing")
        if props[name][1] is not None:
            raise FormatError(path, element.line, f"{element.name} {name}", "a scalar property", "a list")
    for name, _, count_type in element.properties:
        if count_type is not None and name not in _FACE_LIST_NAMES:
            raise FormatError(path, element.line, f"{element.name} {name}", "no list properties besides "
                              "vertex_indices", "list")


def _element_dtype(element: _Element, order: str) -> np.dtype:
    """Packed structured dtype of one element; a list property is read as a count plus exactly 3 items."""
    fields = []
    for name, dtype, count_type in element.properties:
        if count_type is None:
            fields.append((name, order + dtype))
        else:
            fields.append((name + "__count", order + count_type))
            fields.append((name, order + dtype, (3,)))
    return np.dtype(fields)


# ----------------------------------------------------------------------------------------------------------------
# Reading


def read_house_ply(path: str | os.PathLike) -> HouseMesh:
    """Read a house mesh (binary or ASCII PLY) and validate it: triangles only, indices in range, finite
    vertex data. Any problem raises FormatError naming the file and the header line or element record."""
    try:
        f = open(path, "rb")
    except FileNotFoundError as e:
        raise FormatError(path, None, "file", "an existing .ply file", "missing") from e
    with f:
        head = f.read(_MAX_HEADER)
        fmt, elements, offset, header_lines = _parse_header(path, head)
        if fmt == "ascii":
            f.seek(offset)
            records = _read_ascii(path, f.read().decode("ascii", errors="replace"), elements, header_lines)
        else:
            records = _read_binary(path, f, fmt, elements, offset)
    return _mesh_from_records(path, records)


def _read_binary(path, f, order: str, elements: list[_Element], offset: int) -> dict[str, np.ndarray]:
    """Structured views of each element over a read-only memory map of the file (no copy of the body)."""
    size = os.fstat(f.fileno()).st_size
    body = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
    records = {}
    for e in elements:
        dtype = _element_dtype(e, order)
        available = max(size - offset, 0) // dtype.itemsize
        records[e.name] = np.frombuffer(body, dtype=dtype, count=min(e.count, available), offset=offset)
        _check_triangles(path, records[e.name], e)  # a non-triangle face also misaligns what follows
        if available < e.count:
            raise FormatError(path, None, f"{e.name} data", f"{e.count} {e.name} records of {dtype.itemsize} bytes",
                              f"{available} (file truncated)")
        offset += e.count * dtype.itemsize
    if offset != size:
        raise FormatError(path, None, "body", "end of file after the face records", f"{size - offset} more bytes")
    return records


def _read_ascii(path, text: str, elements: list[_Element], header_lines: int) -> dict[str, np.ndarray]:
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    records, start = {}, 0
    for e in elements:
        dtype = _element_dtype(e, "<")
        chunk = lines[start:start + e.count]
        if len(chunk) < e.count:
            raise FormatError(path, header_lines + len(lines) + 1, f"{e.name} data", f"{e.count} {e.name} lines",
                              f"{len(chunk)} (file truncated)")
        ncols = sum(int(np.prod(dtype[n].shape or (1,))) for n in dtype.names)
        try:
            table = np.loadtxt(chunk, dtype=np.float64, ndmin=2) if e.count else np.zeros((0, ncols))
        except ValueError as err:
            raise _ascii_error(path, chunk, ncols, header_lines + start, e) from err
        if table.shape != (e.count, ncols):  # loadtxt skips blank lines, so also compare the row count
            raise _ascii_error(path, chunk, ncols, header_lines + start, e)
        rec, col = np.zeros(e.count, dtype=dtype), 0
        for name in dtype.names:
            width = int(np.prod(dtype[name].shape or (1,)))
            values = table[:, col:col + width]
            kind = dtype[name].base
            if kind.kind in "iu" and values.size and (not np.array_equal(values, np.round(values)) or
                                                      values.min() < np.iinfo(kind).min or
                                                      values.max() > np.iinfo(kind).max):
                raise FormatError(path, None, f"{e.name} {name.removesuffix('__count')}",
                                  f"integers that fit {kind.name}", "fractional or out-of-range values")
            rec[name] = values.reshape(rec[name].shape)
            col += width
        _check_triangles(path, rec, e)
        records[e.name] = rec
        start += e.count
    if start < len(lines):
        raise FormatError(path, header_lines + start + 1, "body", "end of file after the face lines", lines[start])
    return records


def _ascii_error(path, chunk: list[str], ncols: int, first_line: int, element: _Element) -> FormatError:
    """Locate the first bad line of an ASCII element (runs only on the error path)."""
    for i, line in enumerate(chunk):
        tokens = line.split()
        if len(tokens) != ncols:
            if element.name == "face" and tokens and tokens[0] != "3":
                return FormatError(path, first_line + i + 1, "face vertex_indices", "a triangle (3 indices)",
                                   tokens[0])
            return FormatError(path, first_line + i + 1, f"{element.name} data", f"{ncols} numbers", len(tokens))
        for t in tokens:
            try:
                float(t)
            except ValueError:
                return FormatError(path, first_line + i + 1, f"{element.name} data", "numbers", t)
    return FormatError(path, first_line + 1, f"{element.name} data", f"{ncols} numbers per line", "unparsable")


def _check_triangles(path, records: np.ndarray, element: _Element) -> None:
    if element.name != "face":
        return
    name = next(n for n in _FACE_LIST_NAMES if n in records.dtype.names)
    counts = records[name + "__count"]
    if len(counts) and not counts.min() == counts.max() == 3:
        first = int(np.flatnonzero(counts != 3)[0])
        raise FormatError(path, None, f"face {first} vertex_indices", "a triangle (3 indices)", int(counts[first]))


def _columns(records: np.ndarray, names: tuple, dtype) -> np.ndarray:
    """(N, len(names)) contiguous array of the named fields of ``records``."""
    out = np.empty((len(records), len(names)), dtype=dtype)
    for j, name in enumerate(names):
        out[:, j] = records[name]
    return out


def _first_bad_row(bad: np.ndarray) -> int:
    return int(np.flatnonzero(bad.reshape(len(bad), -1).any(axis=1))[0])


def _mesh_from_records(path, records: dict) -> HouseMesh:
    """Validate and convert the element records. Checks use whole-array reductions (a float64 sum is finite iff
    every value is) and only locate the offending record when one fails."""
    v, fc = records["vertex"], records["face"]
    arrays = {}
    for key, names in (("vertices", ("x", "y", "z")), ("normals", ("nx", "ny", "nz")), ("uv", ("tx", "ty"))):
        arr = _columns(v, names, np.float32)
        if not np.isfinite(arr.sum(dtype=np.float64)):
            row = _first_bad_row(~np.isfinite(arr))
            raise FormatError(path, None, f"vertex {row} {' '.join(names)}", "finite numbers", arr[row].tolist())
        arrays[key] = arr
    rgb = ("red", "green", "blue")
    if any(v.dtype[n] != np.uint8 for n in rgb):
        wide = _columns(v, rgb, np.float64)
        if len(wide) and (wide.min() < 0 or wide.max() > 255 or not np.array_equal(wide, np.round(wide))):
            raise FormatError(path, None, "vertex red green blue", "integers in 0..255", "other values")
    arrays["colors"] = _columns(v, rgb, np.uint8)
    faces = np.array(fc[next(n for n in _FACE_LIST_NAMES if n in fc.dtype.names)], order="C")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(v)):
        row = _first_bad_row((faces < 0) | (faces >= len(v)))
        raise FormatError(path, None, f"face {row} vertex_indices", f"indices in [0, {len(v)})", faces[row].tolist())
    arrays["faces"] = faces.astype(np.int32, copy=False)
    for name in FACE_PROPERTIES[1:]:
        col = fc[name]
        if col.dtype.kind == "f" or col.dtype.itemsize > 4 or col.dtype.kind == "u" and col.dtype.itemsize == 4:
            info = np.iinfo(np.int32)
            if len(col) and (col.min() < info.min or col.max() > info.max or not np.array_equal(col, np.round(col))):
                raise FormatError(path, None, f"face {name}", "int32 integers", "fractional or out-of-range values")
        arrays[name] = np.array(col, dtype=np.int32, order="C")
    return HouseMesh(**arrays)


# ----------------------------------------------------------------------------------------------------------------
# Writing

_VERTEX_DTYPE = np.dtype([(n, "<f4") for n in VERTEX_PROPERTIES[:8]] + [(n, "u1") for n in VERTEX_PROPERTIES[8:]])
_FACE_DTYPE = np.dtype([("vertex_indices__count", "u1"), ("vertex_indices", "<i4", (3,)), ("material_id", "<i4"),
                        ("segment_id", "<i4"), ("category_id", "<i4")])


def _header(mesh: HouseMesh, fmt: str) -> bytes:
    lines = ["ply", f"format {fmt} 1.0", f"element vertex {mesh.num_vertices}"]
    lines += [f"property float {n}" for n in VERTEX_PROPERTIES[:8]]
    lines += [f"property uchar {n}" for n in VERTEX_PROPERTIES[8:]]
    lines += [f"element face {mesh.num_faces}", "property list uchar int vertex_indices"]
    lines += [f"property int {n}" for n in FACE_PROPERTIES[1:]]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")


def write_house_ply(path: str | os.PathLike, mesh: HouseMesh, binary: bool = True) -> None:
    """Write ``mesh`` atomically as a binary little-endian (default) or ASCII PLY with the Matterport
    properties. Both read back equal to ``mesh`` (ASCII floats are written with 9 significant digits, which
    round-trips float32)."""
    if mesh.num_faces and (mesh.faces.min() < 0 or mesh.faces.max() >= mesh.num_vertices):
        raise InputError(f"write_house_ply: face indices must lie in [0, {mesh.num_vertices})")
    v = np.empty(mesh.num_vertices, dtype=_VERTEX_DTYPE)
    for i, n in enumerate(("x", "y", "z")):
        v[n], v["n" + n] = mesh.vertices[:, i], mesh.normals[:, i]
    v["tx"], v["ty"] = mesh.uv[:, 0], mesh.uv[:, 1]
    v["red"], v["green"], v["blue"] = mesh.colors[:, 0], mesh.colors[:, 1], mesh.colors[:, 2]
    fc = np.empty(mesh.num_faces, dtype=_FACE_DTYPE)
    fc["vertex_indices__count"] = 3
    fc["vertex_indices"] = mesh.faces
    for n in FACE_PROPERTIES[1:]:
        fc[n] = getattr(mesh, n)
    with atomic_write(path, "wb") as f:
        f.write(_header(mesh, "binary_little_endian" if binary else "ascii"))
        if binary:
            f.write(memoryview(v.view(np.uint8)))
            f.write(memoryview(fc.view(np.uint8)))
        else:
            text = io.TextIOWrapper(f, encoding="ascii", newline="\n")
            table = np.column_stack([mesh.vertices, mesh.normals, mesh.uv, mesh.colors]).astype(np.float64)
            np.savetxt(text, table, fmt=["%.9g"] * 8 + ["%d"] * 3)
            ids = [getattr(mesh, n) for n in FACE_PROPERTIES[1:]]
            np.savetxt(text, np.column_stack([np.full(mesh.num_faces, 3), mesh.faces, *ids]), fmt="%d")
            text.flush()
            text.detach()
