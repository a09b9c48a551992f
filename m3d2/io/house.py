"""The Matterport3D ``.house`` file: one frozen dataclass per line kind and a lossless reader and writer.

Representation (chosen so that ``read_house(p) == house`` after ``write_house(p, house)`` is plain ``==``):
integers are ``int``; scalars are Python ``float``; 3-vectors are ``tuple`` of 3 floats; matrices are row-major
``tuple`` of ``tuple`` rows (``np.asarray(image.K)`` gives the array). The constructors accept any array-like
(lists, numpy arrays, numpy scalars) and convert it, so generators can pass numpy values. Labels are ``str`` or
``None`` (written ``-``); spaces in names and labels are written as ``#`` and decoded on read, so text fields may
not contain ``#`` or whitespace other than a space. All floats must be finite. Each record's ``index`` equals its
position in its list (the reference reader ignores the written index and numbers records in file order).

The frames are those of :mod:`m3d2.geometry`: world right-handed, z up, metres. ``HouseImage.world_to_camera``
is the inverse of the ``.conf`` camera-to-world of the same image (an OpenGL camera: looks down -z, y up).
"""

from __future__ import annotations

import math
import numbers
import operator
import os
import re
from dataclasses import dataclass, fields

import numpy as np

from m3d2.errors import FormatError, InputError
from m3d2.geometry import canonical_boxes, invert_rigid
from m3d2.io.atomic import write_text_atomic
from m3d2.io.text import decode, read_bytes

HEADER = "ASCII 1.1"
NUM_CAMERAS, NUM_YAWS = 3, 6  # I-line camera 0..2 and yaw 0..5 (as the image names)
MPCAT40_COUNT = 42  # mpcat40 indices 0 (void) .. 40 (misc), 41 (unlabeled)
_MIN_AXIS = 1e-6  # an O-line axis (or the cross product of the two) shorter than this spans no box

# Field kinds: how many tokens each one takes in a line.
_WIDTH = {"int": 1, "float": 1, "name": 1, "label": 1, "vec3": 3, "mat33": 9, "mat44": 16, "zero": 1}
_SHAPE = {"vec3": (3,), "mat33": (3, 3), "mat44": (4, 4)}


def _zeros(n: int) -> tuple:
    return (("", "zero"),) * n


# The fields of each line kind after its letter, in file order (formats.md section 1.1).
_SPEC = {
    "L": (("index", "int"), ("num_regions", "int"), ("label", "label"), ("position", "vec3"),
          ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), *_zeros(5)),
    "R": (("index", "int"), ("level", "int"), *_zeros(2), ("label", "label"), ("position", "vec3"),
          ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), ("height", "float"), *_zeros(4)),
    "portal": (("index", "int"), ("region0", "int"), ("region1", "int"), ("label", "label"),
               ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), *_zeros(4)),
    "S": (("index", "int"), ("region", "int"), *_zeros(1), ("label", "label"), ("position", "vec3"),
          ("normal", "vec3"), ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), *_zeros(5)),
    "V": (("index", "int"), ("surface", "int"), ("label", "label"), ("position", "vec3"), ("normal", "vec3"),
          *_zeros(3)),
    "panorama": (("name", "name"), ("index", "int"), ("region", "int"), *_zeros(1), ("position", "vec3"),
                 *_zeros(5)),
    "I": (("index", "int"), ("panorama", "int"), ("name", "name"), ("camera", "int"), ("yaw", "int"),
          ("world_to_camera", "mat44"), ("K", "mat33"), ("width", "int"), ("height", "int"),
          ("position", "vec3"), *_zeros(5)),
    "C": (("index", "int"), ("mapping_index", "int"), ("mapping_name", "name"), ("mpcat40_index", "int"),
          ("mpcat40_name", "name"), *_zeros(5)),
    "O": (("index", "int"), ("region", "int"), ("category", "int"), ("center", "vec3"), ("axis0", "vec3"),
          ("axis1", "vec3"), ("radii", "vec3"), *_zeros(8)),
    "E": (("index", "int"), ("object", "int"), ("id", "int"), ("area", "float"), ("position", "vec3"),
          ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), *_zeros(5)),
    "H": (("name", "name"), ("label", "label"), ("num_images", "int"), ("num_panoramas", "int"),
          ("num_vertices", "int"), ("num_surfaces", "int"), ("num_segments", "int"), ("num_objects", "int"),
          ("num_categories", "int"), ("num_regions", "int"), ("num_portals", "int"), ("num_levels", "int"),
          *_zeros(5), ("bbox_lo", "vec3"), ("bbox_hi", "vec3"), *_zeros(5)),
}
# Tokens per line, the letter included: H 29, L 18, R 20, portal 15, S 22, V 13, panorama 13, I 41, C 11, O 24, E 19.
TOKEN_COUNTS = {kind: 1 + sum(_WIDTH[k] for _, k in spec) for kind, spec in _SPEC.items()}


# ----------------------------------------------------------------------------------------------------------------
# Constructor-side coercion (bad arguments raise InputError)


def _check_text(value, where: str, optional: bool):
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value or "#" in value or any(c.isspace() and c != " " for c in value):
        raise InputError(f"{where}: expected a non-empty str without '#' or whitespace other than ' ', got {value!r}")
    if optional and value == "-":
        raise InputError(f"{where}: the label '-' is written for None; pass None")
    return value


def _coerce(value, kind: str, where: str):
    if kind in ("name", "label"):
        return _check_text(value, where, optional=kind == "label")
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise InputError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise InputError(f"{where}: expected a finite real number, got {value!r}")
        return float(value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: expected a {_SHAPE[kind]} array of numbers, got {value!r}") from e
    if arr.shape != _SHAPE[kind] or not np.isfinite(arr).all():
        raise InputError(f"{where}: expected a finite {_SHAPE[kind]} array, got {value!r}")
    if arr.ndim == 1:
        return tuple(arr.tolist())
    return tuple(tuple(row) for row in arr.tolist())


class _Record:
    """Mixin: after ``__init__``, coerce every field by the kind declared in the line spec."""

    _kind: str

    def __post_init__(self):
        kinds = {name: kind for name, kind in _SPEC[self._kind] if name}
        for f in fields(self):
            value = _coerce(getattr(self, f.name), kinds[f.name], f"{type(self).__name__}.{f.name}")
            object.__setattr__(self, f.name, value)


# ----------------------------------------------------------------------------------------------------------------
# One dataclass per line kind


@dataclass(frozen=True)
class HouseLevel(_Record):
    """``L`` line: a floor of the house."""

    index: int
    num_regions: int
    label: str | None
    position: tuple
    bbox_lo: tuple
    bbox_hi: tuple
    _kind = "L"


@dataclass(frozen=True)
class HouseRegion(_Record):
    """``R`` line: a room. ``label`` is the one-letter room code ('b' bedroom, 'k' kitchen, ...) or None;
    ``height`` in metres."""

    index: int
    level: int
    label: str | None
    position: tuple
    bbox_lo: tuple
    bbox_hi: tuple
    height: float
    _kind = "R"


@dataclass(frozen=True)
class HousePortal(_Record):
    """``P`` line before the surfaces: an opening between ``region0`` and ``region1``."""

    index: int
    region0: int
    region1: int
    label: str | None
    bbox_lo: tuple
    bbox_hi: tuple
    _kind = "portal"


@dataclass(frozen=True)
class HouseSurface(_Record):
    """``S`` line: a floor/ceiling polygon of a region."""

    index: int
    region: int
    label: str | None
    position: tuple
    normal: tuple
    bbox_lo: tuple
    bbox_hi: tuple
    _kind = "S"


@dataclass(frozen=True)
class HouseVertex(_Record):
    """``V`` line: a vertex of a surface polygon."""

    index: int
    surface: int
    label: str | None
    position: tuple
    normal: tuple
    _kind = "V"


@dataclass(frozen=True)
class HousePanorama(_Record):
    """``P`` line after the vertices: a panorama (viewpoint) ``name`` at camera centre ``position``."""

    name: str
    index: int
    region: int
    position: tuple
    _kind = "panorama"


@dataclass(frozen=True)
class HouseImage(_Record):
    """``I`` line: one of the 18 images of a panorama. ``name`` is the panorama name; ``camera`` 0..2 (1 is the
    horizontal one), ``yaw`` 0..5. ``world_to_camera`` (4x4 rows) maps world points to the OpenGL camera."""

    index: int
    panorama: int
    name: str
    camera: int
    yaw: int
    world_to_camera: tuple
    K: tuple
    width: int
    height: int
    position: tuple
    _kind = "I"

    def camera_to_world(self) -> np.ndarray:
        """(4, 4) float64 OpenGL camera-to-world (the ``.conf`` pose of this image)."""
        return invert_rigid(np.asarray(self.world_to_camera))


@dataclass(frozen=True)
class HouseCategory(_Record):
    """``C`` line: a category; ``mapping_index`` is the 1-based category mapping index (the mesh
    ``category_id``), ``mpcat40_index`` the mpcat40 class."""

    index: int
    mapping_index: int
    mapping_name: str
    mpcat40_index: int
    mpcat40_name: str
    _kind = "C"


@dataclass(frozen=True)
class HouseObject(_Record):
    """``O`` line: an object with an oriented box. ``category`` indexes ``House.categories`` (-1: none).

    The box has centre ``center``, unit axes ``axis0``, ``axis1``, ``axis2 = axis0 x axis1`` and half-extents
    ``radii`` along them. Exactly one axis is vertical (it can be any of the three)."""

    index: int
    region: int
    category: int
    center: tuple
    axis0: tuple
    axis1: tuple
    radii: tuple
    _kind = "O"

    @property
    def axis2(self) -> tuple:
        return tuple(np.cross(self.axis0, self.axis1).tolist())

    @property
    def axes(self) -> np.ndarray:
        """(3, 3) float64, rows ``axis0, axis1, axis2``."""
        return np.array([self.axis0, self.axis1, self.axis2], dtype=np.float64)

    @property
    def vertical_axis(self) -> int:
        """0, 1 or 2: the axis with the largest ``|z|`` component."""
        return int(np.argmax(np.abs(self.axes[:, 2])))

    def box(self) -> np.ndarray:
        """(7,) float64 world box ``(cx, cy, cz, dx, dy, dz, yaw)`` in the canonical form of
        :func:`m3d2.geometry.canonical_boxes`: ``dz`` = full extent along the vertical axis, ``dx``/``dy`` along
        the two horizontal ones, ``yaw`` the heading of the horizontal axis that becomes the box x axis."""
        axes, radii = self.axes, np.asarray(self.radii)
        v = self.vertical_axis
        h0, h1 = (i for i in range(3) if i != v)
        yaw = math.atan2(axes[h0, 1], axes[h0, 0])
        box = [*self.center, 2 * radii[h0], 2 * radii[h1], 2 * radii[v], yaw]
        return canonical_boxes(np.array(box))[0]


@dataclass(frozen=True)
class HouseSegment(_Record):
    """``E`` line: a mesh segment of ``object``; ``id`` (region * 1e6 + local id) is the mesh face
    ``material_id``; ``area`` in square metres."""

    index: int
    object: int
    id: int
    area: float
    position: tuple
    bbox_lo: tuple
    bbox_hi: tuple
    _kind = "E"


# Sections in file order: (H count field, House list field, record class).
_SECTIONS = (
    ("num_levels", "levels", HouseLevel),
    ("num_regions", "regions", HouseRegion),
    ("num_portals", "portals", HousePortal),
    ("num_surfaces", "surfaces", HouseSurface),
    ("num_vertices", "vertices", HouseVertex),
    ("num_panoramas", "panoramas", HousePanorama),
    ("num_images", "images", HouseImage),
    ("num_categories", "categories", HouseCategory),
    ("num_objects", "objects", HouseObject),
    ("num_segments", "segments", HouseSegment),
)
_LETTER = {"portal": "P", "panorama": "P"}

# Reference fields that index another section (-1 = none), checked on read.
_REFERENCES = {
    "regions": (("level", "levels"),),
    "portals": (("region0", "regions"), ("region1", "regions")),
    "surfaces": (("region", "regions"),),
    "vertices": (("surface", "surfaces"),),
    "panoramas": (("region", "regions"),),
    "images": (("panorama", "panoramas"),),
    "objects": (("region", "regions"), ("category", "categories")),
    "segments": (("object", "objects"),),
}


@dataclass
class House:
    """A whole ``.house`` file. The H-line counts are the lengths of the lists (derived on write, checked
    on read); ``bbox_lo``/``bbox_hi`` bound the house in world metres."""

    name: str
    label: str | None
    bbox_lo: tuple
    bbox_hi: tuple
    levels: list
    regions: list
    portals: list
    surfaces: list
    vertices: list
    panoramas: list
    images: list
    categories: list
    objects: list
    segments: list

    def __post_init__(self):
        self.name = _coerce(self.name, "name", "House.name")
        self.label = _coerce(self.label, "label", "House.label")
        self.bbox_lo = _coerce(self.bbox_lo, "vec3", "House.bbox_lo")
        self.bbox_hi = _coerce(self.bbox_hi, "vec3", "House.bbox_hi")
        for _, attr, _cls in _SECTIONS:
            setattr(self, attr, list(getattr(self, attr)))

    def object_category(self, obj: HouseObject) -> HouseCategory | None:
        """The category of ``obj`` (None when its ``category`` is -1)."""
        return None if obj.category < 0 else self.categories[obj.category]


# ----------------------------------------------------------------------------------------------------------------
# Reading

_INT_RE = re.compile(r"[-+]?[0-9]{1,18}")  # beyond 18 digits no count or index is real (and int() has a limit)


def _layout(kind: str) -> tuple:
    """(field name, kind, first token, token count) of each field of a line kind."""
    out, pos = [], 1
    for name, fkind in _SPEC[kind]:
        out.append((name, fkind, pos, _WIDTH[fkind]))
        pos += _WIDTH[fkind]
    return tuple(out)


_LAYOUT = {kind: _layout(kind) for kind in _SPEC}


def _floats(tokens) -> tuple | None:
    """The tokens as finite floats, or None when one is not a plain finite number."""
    try:
        values = tuple(map(float, tokens))
    except ValueError:
        return None
    if not all(map(math.isfinite, values)) or "_" in "".join(tokens):
        return None
    return values


# Per line kind: the positions of every number-valued token (floats, vectors, matrices, trailing zeros).
_NUMERIC = {kind: operator.itemgetter(*[i for _, f, start, width in layout if f not in ("int", "name", "label")
                                        for i in range(start, start + width)])
            for kind, layout in _LAYOUT.items()}


def _parse_line(path, lineno: int, kind: str, tokens: list[str]) -> dict:
    """Fields of one line (letter included in ``tokens``) by the spec of ``kind``; FormatError on any problem."""
    if len(tokens) != TOKEN_COUNTS[kind]:
        what = {"portal": "portal P", "panorama": "panorama P"}.get(kind, kind)
        raise FormatError(path, lineno, "token count", f"{TOKEN_COUNTS[kind]} tokens in a {what} line", len(tokens))
    numbers = _floats(_NUMERIC[kind](tokens))  # all numeric tokens at once; locate a bad one only on failure
    out, k = {}, 0
    for name, fkind, start, width in _LAYOUT[kind]:
        if fkind == "int":
            if not _INT_RE.fullmatch(tokens[start]):
                raise FormatError(path, lineno, f"{_LETTER.get(kind, kind)} {name}", "an integer (at most 18 digits)",
                                  tokens[start])
            out[name] = int(tokens[start])
            continue
        if fkind == "name":
            out[name] = tokens[start].replace("#", " ")
            continue
        if fkind == "label":
            out[name] = None if tokens[start] == "-" else tokens[start].replace("#", " ")
            continue
        if numbers is None:
            bad = next((t for t in tokens[start:start + width] if _floats([t]) is None), None)
            if bad is not None:
                raise FormatError(path, lineno, f"{_LETTER.get(kind, kind)} {name or 'zero'}", "a finite number", bad)
        elif name:
            values = numbers[k:k + width]
            if fkind == "float":
                values = values[0]
            elif fkind != "vec3":
                rows, cols = _SHAPE[fkind]
                values = tuple(values[r * cols:(r + 1) * cols] for r in range(rows))
            out[name] = values
        k += width
    return out


def _from_parsed(cls, values: dict):
    """A record from parser output, whose values already have the constructor's types (skips coercion)."""
    record = object.__new__(cls)
    record.__dict__.update(values)
    return record


def _records(path) -> list[tuple[int, list[str]]]:
    """(1-based line number, tokens) of every non-blank line."""
    text = decode(path, read_bytes(path, ".house file"), "ascii").replace("\r\n", "\n").replace("\r", "\n")
    return [(i, line.split()) for i, line in enumerate(text.split("\n"), start=1) if line.strip()]


def read_house(path: str | os.PathLike) -> House:
    """Read a ``.house`` file; any malformed line raises FormatError naming line and field."""
    records = _records(path)
    if not records or records[0][1] != HEADER.split():
        got = " ".join(records[0][1]) if records else "an empty file"
        raise FormatError(path, records[0][0] if records else 1, "header", repr(HEADER), got)
    if len(records) < 2 or records[1][1][0] != "H":
        got = records[1][1][0] if len(records) > 1 else "end of file"
        raise FormatError(path, records[1][0] if len(records) > 1 else records[0][0] + 1, "line kind",
                          "an H line after the header", got)
    known = set(TOKEN_COUNTS) - {"portal", "panorama"} | {"P"}
    for lineno, tokens in records[1:]:
        if tokens[0] not in known:
            raise FormatError(path, lineno, "line kind", "one of H L R P S V I C O E", tokens[0])

    h_line = records[1][0]
    head = _parse_line(path, h_line, "H", records[1][1])
    lists, pos = {}, 2
    for count_field, attr, cls in _SECTIONS:
        count, letter = head[count_field], _LETTER.get(cls._kind, cls._kind)
        if count < 0:
            raise FormatError(path, h_line, f"H {count_field}", "a count >= 0", count)
        items = []
        for i in range(count):
            if pos >= len(records) or records[pos][1][0] != letter:
                got = "end of file" if pos >= len(records) else f"line {records[pos][0]} is {records[pos][1][0]}"
                raise FormatError(path, h_line, f"H {count_field}", f"{count} {letter} lines to follow",
                                  f"{i} ({got})")
            lineno, tokens = records[pos]
            values = _parse_line(path, lineno, cls._kind, tokens)
            if attr != "vertices" and values["index"] != i:
                raise FormatError(path, lineno, f"{letter} index", f"{i} (its position in the {attr})",
                                  values["index"])
            items.append((lineno, _from_parsed(cls, values)))
            pos += 1
        lists[attr] = items
        nxt = records[pos][1][0] if pos < len(records) else None
        if nxt == letter and not (cls is HousePortal and head["num_panoramas"] and not head["num_surfaces"]
                                  and not head["num_vertices"]):
            raise FormatError(path, h_line, f"H {count_field}", f"{count} {letter} lines to follow",
                              f"more (line {records[pos][0]})")
    if pos < len(records):
        raise FormatError(path, records[pos][0], "line kind", "end of file after the E lines counted in H",
                          records[pos][1][0])
    _check_references(path, lists)
    _check_values(path, lists)
    return House(name=head["name"], label=head["label"], bbox_lo=head["bbox_lo"], bbox_hi=head["bbox_hi"],
                 **{attr: [item for _, item in items] for attr, items in lists.items()})


def _check_references(path, lists: dict) -> None:
    for attr, refs in _REFERENCES.items():
        for lineno, item in lists[attr]:
            for field, target in refs:
                value, n = getattr(item, field), len(lists[target])
                if not -1 <= value < n:
                    letter = _LETTER.get(item._kind, item._kind)
                    raise FormatError(path, lineno, f"{letter} {field}", f"-1 or an index into the {n} {target}",
                                      value)


def _check_values(path, lists: dict) -> None:
    """Values the line grammar allows but no real house has: each is an error naming the .house line."""
    seen: dict[str, int] = {}
    for lineno, pano in lists["panoramas"]:
        if pano.name in seen:
            raise FormatError(path, lineno, "P name", f"a unique panorama name (also line {seen[pano.name]})",
                              pano.name)
        seen[pano.name] = lineno
    for lineno, im in lists["images"]:
        if not 0 <= im.camera < NUM_CAMERAS:
            raise FormatError(path, lineno, "I camera", f"a camera index in 0..{NUM_CAMERAS - 1}", im.camera)
        if not 0 <= im.yaw < NUM_YAWS:
            raise FormatError(path, lineno, "I yaw", f"a yaw index in 0..{NUM_YAWS - 1}", im.yaw)
        for name in ("width", "height"):
            if getattr(im, name) <= 0:
                raise FormatError(path, lineno, f"I {name}", "a positive number of pixels", getattr(im, name))
    for lineno, cat in lists["categories"]:
        if not 0 <= cat.mpcat40_index < MPCAT40_COUNT:
            raise FormatError(path, lineno, "C mpcat40_index", f"an mpcat40 index in 0..{MPCAT40_COUNT - 1}",
                              cat.mpcat40_index)
    for lineno, obj in lists["objects"]:
        a0, a1 = np.asarray(obj.axis0), np.asarray(obj.axis1)
        for name, axis in (("axis0", a0), ("axis1", a1)):
            if not np.linalg.norm(axis) > _MIN_AXIS:
                raise FormatError(path, lineno, f"O {name}", "a non-zero axis", " ".join(map(repr, obj.__dict__[name])))
        if not np.linalg.norm(np.cross(a0, a1)) > _MIN_AXIS * np.linalg.norm(a0) * np.linalg.norm(a1):
            raise FormatError(path, lineno, "O axis1", "an axis not parallel to axis0", " ".join(map(repr, obj.axis1)))


# ----------------------------------------------------------------------------------------------------------------
# Writing


def _format_line(kind: str, values: dict) -> str:
    tokens = [_LETTER.get(kind, kind)]
    for name, fkind in _SPEC[kind]:
        value = values.get(name)
        if fkind == "zero":
            tokens.append("0")
        elif fkind == "int":
            tokens.append(str(value))
        elif fkind == "float":
            tokens.append(repr(value))
        elif fkind in ("name", "label"):
            tokens.append("-" if value is None else value.replace(" ", "#"))
        elif fkind == "vec3":
            tokens.extend(map(repr, value))
        else:
            tokens.extend(repr(x) for row in value for x in row)
    return " ".join(tokens)


def format_house(house: House) -> str:
    """The text of ``house`` as a ``.house`` file (floats as the shortest repr that round-trips)."""
    head = {"name": house.name, "label": house.label, "bbox_lo": house.bbox_lo, "bbox_hi": house.bbox_hi}
    for count_field, attr, cls in _SECTIONS:
        items = getattr(house, attr)
        head[count_field] = len(items)
        for i, item in enumerate(items):
            if type(item) is not cls:
                raise InputError(f"House.{attr}[{i}]: expected a {cls.__name__}, got {type(item).__name__}")
            if attr != "vertices" and item.index != i:
                raise InputError(f"House.{attr}[{i}]: index must equal the position {i}, got {item.index}")
    lines = [HEADER, _format_line("H", head)]
    for _, attr, cls in _SECTIONS:
        lines.extend(_format_line(cls._kind, item.__dict__) for item in getattr(house, attr))
    return "\n".join(lines) + "\n"


def write_house(path: str | os.PathLike, house: House) -> None:
    """Write ``house`` atomically; the result reads back equal to ``house``."""
    write_text_atomic(path, format_house(house))
